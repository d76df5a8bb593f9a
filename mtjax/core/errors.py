"""The errors mtjax raises for user input.

Each survives pickling (``__reduce__``), as a launcher that runs a job in another process
(joblib, submitit) sends the job's error back that way.
"""

from __future__ import annotations

import errno
import signal


class ConfigError(ValueError):
    """A user-supplied value outside what is allowed; names the key, the value and the rule."""

    def __init__(self, key: str, value, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"{key} = {value!r} is not allowed: {allowed}")

    def __reduce__(self):
        return type(self), (self.key, self.value, self.allowed)


class NumericalError(RuntimeError):
    """Runs whose Q-tables, teacher scores or returns went non-finite (inf or nan)."""


class ResourceError(ConfigError):
    """A study too large for this machine: the estimate, what is available and the ways out.

    A :class:`ConfigError` (the values asked for cannot run here), with a message of its own.
    """

    def __init__(self, key: str, value, message: str):
        self.key, self.value, self.allowed = key, value, message
        ValueError.__init__(self, message)


class StorageError(OSError):
    """Writing a file failed (no space left, quota, I/O error); the file is left as it was."""

    def __init__(self, path, cause: OSError):
        super().__init__(cause.errno, cause.strerror or str(cause), str(path))

    def __reduce__(self):
        return type(self), (self.filename, OSError(self.errno, self.strerror))

    def __str__(self) -> str:
        full = self.errno in (errno.ENOSPC, errno.EDQUOT)
        hint = " (free some space, then rerun the same command: it resumes)" if full else ""
        return f"cannot write {self.filename}: {self.strerror}{hint}"


class DirectoryInUse(RuntimeError):
    """Another live process holds the lock of a run, output or checkpoint directory."""


class Interrupted(KeyboardInterrupt):
    """SIGTERM or SIGINT stopped a grid between two chunks (or, at a second signal, in one).

    Every finished chunk is in the checkpoint; the same call or command resumes from it.
    """

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}")

    def __reduce__(self):
        return type(self), (self.signum,)

    @property
    def exit_code(self) -> int:
        """What a shell reports for a process the signal ended: 128 + its number."""
        return 128 + self.signum
