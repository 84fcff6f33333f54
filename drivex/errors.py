"""User-facing errors.

A :class:`DrivexError` is something the *user* can fix (a missing file, a malformed line, a wrong
weight file). The CLI prints its message on one line and exits with status 2; anything else is a bug
and keeps its traceback.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path


def some_of(items: Sequence[object], most: int) -> str:
    """``items`` for a one-line message: the first ``most``, comma-separated, then how many more there are."""
    shown = ", ".join(str(x) for x in items[:most])
    return shown + (f" and {len(items) - most} more" if len(items) > most else "")


class DrivexError(Exception):
    """An error caused by the user's input, reported as one line without a traceback."""


class DataError(DrivexError):
    """A dataset file is missing or malformed. The message names the file (and line, if any)."""

    def __init__(self, message: str, path: str | Path | None = None, line: int | None = None):
        where = ""
        if path is not None:
            where = f"{path}" + (f":{line}" if line is not None else "") + ": "
        super().__init__(where + message)
        self.path = None if path is None else Path(path)
        self.line = line


class VideoError(DrivexError):
    """A video file is missing, unreadable, empty or truncated."""


class TruncatedVideoWarning(UserWarning):
    """A video stops decoding before the frame count its header promises; the frames before are used.

    ``decoded`` is how many frames do decode (None when not known)."""

    def __init__(self, message: str, decoded: int | None = None):
        super().__init__(message)
        self.decoded = decoded


class WeightsError(DrivexError):
    """A weight or checkpoint file does not fit the model it is loaded into."""
