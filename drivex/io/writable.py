"""Checking up front that an output can be written, so that a long job does not fail at its end.

Permissions alone cannot tell (root may write anywhere, yet not under a regular file or in /proc), so
the check creates and removes an empty folder where the output would go. Nothing is left behind.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from drivex.errors import DrivexError


def require_writable(path: str | Path) -> None:
    """Raise :class:`DrivexError` (one line naming ``path``) unless the file or folder ``path`` can be written.

    ``path`` need not exist; its nearest existing ancestor must be a folder in which files can be created.
    """
    path = Path(path)
    where = path if path.is_dir() else path.parent
    while not where.exists() and where != where.parent:
        where = where.parent
    if not where.is_dir():
        raise DrivexError(f"{path}: cannot be written: {where} is a file, not a folder")
    try:
        probe = tempfile.mkdtemp(prefix=".drivex-write-check-", dir=where)
    except OSError as e:
        raise DrivexError(f"{path}: cannot be written ({where}: {e.strerror or e})") from None
    os.rmdir(probe)
