"""Open a dataset by looking at its layout: DADA-2000 (or the synthetic benchmark) or DAD."""

from __future__ import annotations

from pathlib import Path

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
                 deduplicate_lines: bool = True) -> Dataset:
    """Open one split of the dataset at ``root``; ``kind`` and ``interval`` default from its layout."""
    kind = kind or detect_kind(root)
    interval = DEFAULT_INTERVAL[kind] if interval is None else interval
    if kind == "dad":
        return DadDataset(root, split, interval=interval)
    return DadaDataset(root, split, interval=interval, deduplicate_lines=deduplicate_lines)
