"""The project's one error type for bad input.

Every reader, validator and stage raises :class:`DataError` for a problem with a file or a value a user
gave. The CLI turns it into one line, ``<path>: <problem>``, and exit code 2.
"""

from __future__ import annotations

import os
from typing import Optional


class DataError(Exception):
    """A problem with user input, carrying the offending path (or config key) when there is one."""

    def __init__(self, message: str, path: Optional[os.PathLike | str] = None):
        self.message = message
        self.path = None if path is None else os.fspath(path)
        super().__init__(self.__str__())

    def __str__(self) -> str:
        return f"{self.path}: {self.message}" if self.path else self.message


class ConfigError(DataError):
    """A bad configuration: unknown key, wrong type or out-of-range value; ``path`` is the key path."""
