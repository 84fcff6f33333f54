"""Checking up front that an output can be written, so that a long job does not fail at its end.

Permissions alone cannot tell (root may write anywhere, yet not under a regular file or in /proc), so
the check creates and removes an empty folder where the output would go. Nothing is left behind.
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from drivex.errors import DrivexError


def require_writable(path: str | Path) -> None:
    """Raise :class:`DrivexError` (one line naming ``path``) unless the file or folder ``path`` can be written.

    ``path`` need not exist; its nearest existing ancestor must be a folder in which files can be created.
    """
    path = Path(path)
    refuse_package_files(path)
    where = path if path.is_dir() else path.parent
    while not where.exists() and where != where.parent:
        where = where.parent
    if not where.is_dir():
        raise DrivexError(f"{path}: cannot be written: {where} is a file, not a folder")
    try:
        probe = tempfile.mkdtemp(prefix=".drivex-write-check-", dir=where)
    except OSError as e:  # /proc and /sys answer "no such file" for a folder that exists
        why = "files cannot be created there" if e.errno == errno.ENOENT else e.strerror or e
        raise DrivexError(f"{path}: cannot be written ({where}: {why})") from None
    os.rmdir(probe)


def refuse_package_files(path: str | Path) -> None:
    """Refuse an output inside the package's own files (:data:`drivex.ASSETS`: part of the installation, shared by
    all its users)."""
    import drivex

    assets, resolved = drivex.ASSETS.resolve(), Path(path).resolve()
    if resolved == assets or assets in resolved.parents:
        raise DrivexError(f"{path}: lies in drivex's own files ({assets}: the bundled model and recipes, part of the "
                          "installation); write the output somewhere else")


def require_output_folder(path: str | Path) -> None:
    """:func:`require_writable`, and ``path`` is not an existing file (a folder is to be written there)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise DrivexError(f"{path}: is a file; give a folder to write into")
    require_writable(path)


def require_output_file(path: str | Path, inputs: tuple[str | Path, ...] = (), magic: bytes | None = None,
                        force: bool | None = None) -> None:
    """:func:`require_writable` for a file to be written at ``path``, checked before any work starts.

    Refused: an empty name, an existing folder, one of ``inputs`` itself (a recording written over the video
    it explains), and, when ``magic`` is given, an existing file that does not start with it (a file of
    another kind would be lost) unless ``force`` (None: the command has no --force). An existing file of the
    right kind is replaced.
    """
    if not str(path).strip():
        raise DrivexError("the output file name is empty")
    path = Path(path)
    if path.is_dir():
        raise DrivexError(f"{path}: is a folder; give a file name to write")
    if path.exists():
        for given in inputs:
            if Path(given).exists() and os.path.samefile(path, given):
                raise DrivexError(f"{path}: is also an input; give another output file")
        if magic is not None and not force:
            with open(path, "rb") as f:
                head = f.read(len(magic))
            if head != magic:
                how = "give another name" if force is None else "pass --force to replace it, or give another name"
                raise DrivexError(f"{path}: exists and is not what this command writes; {how}")
    require_writable(path)


def require_own_folder(path: str | Path, marker: str, kind: str, allowed: bool,
                       owns: Callable[[Path], bool] | None = None) -> None:
    """Refuse to write into an existing folder that holds files but is not a ``kind`` (no ``marker`` file in
    it, or one that ``owns`` says is not the kind's: a user's own file of that name), unless ``allowed``
    (``--force``, ``--resume``): its files could have the names the command writes."""
    path = Path(path)
    if allowed or not path.is_dir():
        return
    mark = path / marker
    if mark.exists() and (owns is None or owns(mark)):
        return
    if mark.exists():
        raise DrivexError(f"{path}: holds a {marker} that is not a {kind}'s; pass --force to write into it "
                          "anyway (files of the names it writes are replaced), or give an empty or new folder")
    if any(path.iterdir()):
        raise DrivexError(f"{path}: holds files but no {kind}; pass --force to write into it anyway "
                          "(files of the names it writes are replaced), or give an empty or new folder")


def require_no_foreign_files(path: str | Path, names: tuple[str, ...], marker: str, kind: str) -> None:
    """Refuse to write into a folder that holds files of the ``names`` the command writes but no ``marker``
    (so another's, not an earlier ``kind``): they would be replaced. Other files, and an earlier run's, are fine."""
    path = Path(path)
    theirs = [n for n in names if (path / n).exists()]
    if theirs and not (path / marker).exists():
        raise DrivexError(f"{path}: holds {' and '.join(theirs)} but no {marker}, so not {kind}'s; they would "
                          "be replaced: give another folder")
