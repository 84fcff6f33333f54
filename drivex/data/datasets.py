"""Open a dataset by looking at its layout: DADA-2000 (or the synthetic benchmark) or DAD."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from drivex.data.clip import Clip
from drivex.data.dad import DadDataset
from drivex.data.dada import SPLITS, DadaDataset
from drivex.errors import DataError

Dataset = DadaDataset | DadDataset

#: Default frame interval per dataset kind: DRIVE samples DADA's 30 fps at 6 steps/s; DAD's 20 fps
#: clips are short (100 frames), so every frame is a step.
DEFAULT_INTERVAL = {"dada": 5, "dad": 1}


def detect_kind(root: str | Path) -> str:
    """Return "dada" or "dad" for a dataset root, or raise a DataError saying what was expected."""
    root = Path(root)
    if not root.exists():
        raise DataError("dataset root not found", root)
    if not root.is_dir():
        raise DataError("dataset root is not a folder", root)
    for split in SPLITS:
        if (root / split / f"{split}.txt").exists() or (root / split / "rgb_videos").is_dir():
            return "dada"
    for split in ("training", "testing"):
        if (root / split / "positive").is_dir() or (root / split / "negative").is_dir():
            return "dad"
    raise DataError("not a dataset: expected DADA layout (<split>/<split>.txt, rgb_videos/) or DAD layout "
                    "(<split>/positive/*.mp4)", root)


def available_splits(root: str | Path) -> list[str]:
    """Splits present under ``root`` in canonical order."""
    root = Path(root)
    return [s for s in SPLITS if (root / s).is_dir()]


def open_dataset(root: str | Path, split: str, interval: int | None = None, kind: str | None = None,
                 deduplicate_lines: bool = True, offset: int = 0) -> Dataset:
    """Open one split of the dataset at ``root``; ``kind`` and ``interval`` default from its layout.

    ``offset`` (0 to interval - 1) samples every clip that many frames later (the same stretch seen at
    another phase of the frame interval); clips too short for it, or whose accident it would pass, are left out.
    """
    if not split.strip() or split in (".", "..") or "/" in split or "\\" in split:
        raise DataError(f"split must be the name of a folder in the dataset, such as testing; got {split!r}", root)
    kind = kind or detect_kind(root)
    interval = DEFAULT_INTERVAL[kind] if interval is None else interval
    if kind == "dad":
        return DadDataset(root, split, interval=interval, offset=offset)
    return DadaDataset(root, split, interval=interval, deduplicate_lines=deduplicate_lines, offset=offset)


def phase_variants(root: str | Path, split: str, clips: Sequence[Clip],
                   interval: int | None = None) -> list[list[Clip]]:
    """For each of ``clips`` (read from ``root``'s ``split`` at offset 0): the clip itself, then the same
    stretch sampled 1, 2, ... interval - 1 frames later, where the clip allows it.

    These are different frames of the same annotated event (time of accident, fixations and labels
    move with them), which is what makes them a cheap augmentation: an interval of 5 gives up to five
    distinct sequences per clip.
    """
    kind = detect_kind(root)
    interval = DEFAULT_INTERVAL[kind] if interval is None else interval
    by_key: dict[tuple, list[Clip]] = {_variant_key(c): [c] for c in clips}
    for offset in range(1, interval):
        for clip in open_dataset(root, split, interval=interval, kind=kind, offset=offset):
            if (group := by_key.get(_variant_key(clip))) is not None:
                group.append(clip)
    return [by_key[_variant_key(c)] for c in clips]


def _variant_key(clip: Clip) -> tuple:
    return clip.clip_id, clip.source_line
