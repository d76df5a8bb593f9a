"""A lock on a directory, so that two processes never write the same study.

A Slurm requeue that overlaps the first job, or the same command started twice, would otherwise
interleave two processes' chunks in one checkpoint. :class:`DirectoryLock` holds
``fcntl.flock`` on ``<dir>/.mtjax.lock`` for as long as a study runs and writes the holder's
host, pid and start time into it, for the message the second process stops with. The kernel
drops a flock when its holder dies, so the lock of a dead process (SIGKILL, a crash) is taken
over with a warning naming it. Where the file system has no flock, the file's contents decide:
a dead pid on this host is taken over; a live one, or one on another host, is refused.
"""

from __future__ import annotations

import errno
import fcntl
import json
import logging
import os
import socket
import time
from pathlib import Path

from mtjax.core.errors import DirectoryInUse

log = logging.getLogger(__name__)

LOCK_NAME = ".mtjax.lock"


def holder() -> dict:
    """This process as a lock file records it."""
    now = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return {"host": socket.gethostname(), "pid": os.getpid(), "since": now}


def describe(who: dict) -> str:
    """``pid 123 on host node7 since ...`` (what is known of a holder)."""
    since = f" since {who['since']}" if who.get("since") else ""
    return f"pid {who.get('pid', '?')} on host {who.get('host', '?')}{since}"


def alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this host."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


class DirectoryLock:
    """``with DirectoryLock(directory):`` holds the directory for this process.

    Raises:
      DirectoryInUse: another live process holds it (the message names the holder).
    """

    def __init__(self, directory: str | Path):
        self.dir = Path(directory)
        self.path = self.dir / LOCK_NAME
        self._fd: int | None = None

    def __enter__(self) -> DirectoryLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()

    def acquire(self) -> DirectoryLock:
        """Takes the lock, or raises :class:`DirectoryInUse`."""
        self.dir.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                if self._take(fd):
                    self._fd = fd
                    return self
            except BaseException:
                os.close(fd)
                raise
            os.close(fd)  # the holder removed the file as we opened it: open the new one

    def _take(self, fd: int) -> bool:
        before = _read(fd)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DirectoryInUse(self._refusal(before)) from None
        except OSError as err:
            if err.errno not in (errno.ENOLCK, errno.EINVAL, errno.ENOTSUP, errno.ENOSYS):
                raise
            self._check_contents(before)  # no flock on this file system
        else:
            if not _same_file(fd, self.path):
                return False
            stale = _read(fd)
            if stale.get("pid") is not None:
                log.warning("taking over %s from %s, no longer running", self.path, describe(stale))
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(holder()) + "\n").encode(), 0)
        os.fsync(fd)
        return True

    def _check_contents(self, who: dict) -> None:
        if not who.get("pid"):
            return  # empty or unreadable: nobody to ask
        if who.get("pid") == os.getpid() and who.get("host") == socket.gethostname():
            return
        if who.get("host") == socket.gethostname() and not alive(int(who.get("pid", 0))):
            log.warning("taking over the stale lock %s of %s", self.path, describe(who))
            return
        raise DirectoryInUse(self._refusal(who, checked=False))

    def _refusal(self, who: dict, checked: bool = True) -> str:
        hint = "wait for it to finish or stop it"
        if not checked:
            hint = f"this file system cannot tell if it still runs; if not, remove {self.path}"
        return f"{self.dir} is in use by another mtjax process, {describe(who)} ({hint})"

    def release(self) -> None:
        """Removes the lock file and drops the lock (nothing if it is not held)."""
        if self._fd is None:
            return
        self.path.unlink(missing_ok=True)
        os.close(self._fd)
        self._fd = None


def _read(fd: int) -> dict:
    try:
        data = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
    except ValueError:
        return {}
    return data if isinstance(data, dict) else {}


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.fstat(fd).st_ino == os.stat(path).st_ino
    except FileNotFoundError:
        return False
