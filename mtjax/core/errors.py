"""The errors mtjax raises for user input."""

from __future__ import annotations


class ConfigError(ValueError):
    """A user-supplied value outside what is allowed; names the key, the value and the rule."""

    def __init__(self, key: str, value, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"{key} = {value!r} is not allowed: {allowed}")


class NumericalError(RuntimeError):
    """Runs whose Q-tables, teacher scores or returns went non-finite (inf or nan)."""
