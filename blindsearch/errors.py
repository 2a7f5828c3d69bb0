"""The one exception type for bad input.

Every reader raises :class:`BadInput` with the file and the place (line, frame, field)
so the CLI can print one line and exit 2, never a traceback.
"""

from __future__ import annotations

from pathlib import Path


class BadInput(ValueError):
    """Input that cannot be used: a malformed file, a missing field, a bad option.

    Parameters
    ----------
    message : str
        What is wrong, in a few words.
    path : str or Path, optional
        The file (or directory) at fault.
    where : str, optional
        The place inside it: ``"line 7"``, ``"frame 12"``, ``"field 'x'"``.
    """

    def __init__(self, message: str, path: str | Path | None = None, where: str | None = None):
        self.message = message
        self.path = None if path is None else str(path)
        self.where = where
        super().__init__(str(self))

    def __str__(self) -> str:
        head = ""
        if self.path is not None:
            head = self.path
            if self.where:
                head += f", {self.where}"
            head += ": "
        elif self.where:
            head = f"{self.where}: "
        # One line, always: a multi-line message would break the CLI contract.
        return (head + self.message).replace("\n", " ")
