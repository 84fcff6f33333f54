"""What `drivex train` uses when it is given nothing: the default recipe, benchmark and run folder.

    drivex train        # = --config <td3_lite, shipped in the package> --data ./drivex-bench --out ./runs/td3_lite

The benchmark is the README's (``drivex synth drivex-bench --clips 120 --seed 0``), generated on the
first call (about a minute on 2 cores) and reused after. A run folder that exists is never reused
for a fresh run: the next free ``./runs/td3_lite-N`` is taken instead.
"""

from __future__ import annotations

from pathlib import Path

import drivex
from drivex.errors import DrivexError

DEFAULT_RECIPE = drivex.ASSETS / "recipes" / "td3_lite.yaml"
"""The CPU default recipe (a copy of ``train/td3_lite.yaml`` that ships with the package)."""

DEFAULT_BENCH = Path("drivex-bench")
DEFAULT_BENCH_CLIPS = 120
DEFAULT_BENCH_SEED = 0
RUNS = Path("runs")


def run_name(config: Path | None) -> str:
    """The run folder's base name: the recipe's file name (``td3_lite`` for the default)."""
    return (config or DEFAULT_RECIPE).stem


def next_free_run(base: Path) -> Path:
    """``base`` if it does not exist (or is an empty folder), else the first free ``base-2``, ``base-3``, ..."""
    candidate, n = base, 1
    while candidate.exists() and (not candidate.is_dir() or any(candidate.iterdir())):
        n += 1
        candidate = base.with_name(f"{base.name}-{n}")
    return candidate


def latest_run(base: Path) -> Path | None:
    """The highest-numbered existing ``base``, ``base-N`` (what `drivex train --resume` continues)."""
    found = [(1, base)] if base.is_dir() else []
    for p in base.parent.glob(f"{base.name}-*"):
        suffix = p.name[len(base.name) + 1:]
        if p.is_dir() and suffix.isdigit():
            found.append((int(suffix), p))
    return max(found)[1] if found else None


def bench_present(path: Path) -> bool:
    """Whether something (a benchmark, or something in its way) is at ``path`` already."""
    return path.exists() and (not path.is_dir() or any(path.iterdir()))


def listed_clips(path: Path) -> int | None:
    """How many clips a DADA-layout benchmark's split lists name (None where it has no such lists)."""
    lists = [path / split / f"{split}.txt" for split in ("training", "validation", "testing")]
    try:
        counts = [sum(1 for line in f.read_text(encoding="utf-8").splitlines() if line.strip())
                  for f in lists if f.is_file()]
    except (OSError, UnicodeDecodeError):
        return None
    return sum(counts) if counts else None


def ensure_default_bench(path: Path, progress: bool) -> bool:
    """Generate the default benchmark at ``path`` unless it is there; True if it was generated now.

    The benchmark is written to a temporary folder and renamed (``drivex synth``'s way), so an
    interrupted generation leaves no half benchmark that a later call would reuse.
    """
    from drivex.data.datasets import detect_kind

    if bench_present(path):
        try:
            detect_kind(path)
        except DrivexError:
            raise DrivexError(f"{path}: exists but is not a benchmark; pass --data ROOT, or move it away so that "
                              "`drivex train` can generate the default one there") from None
        return False
    from drivex.synth import SynthConfig, generate

    generate(path, SynthConfig(clips=DEFAULT_BENCH_CLIPS, seed=DEFAULT_BENCH_SEED), progress=progress)
    return True


def next_steps(out: Path, data: Path) -> list[str]:
    """The commands to run after training: evaluate, explain an accident clip, open the recordings."""
    lines = [f"drivex eval {out} --data {data}"]
    try:
        example = example_clip(data)
    except DrivexError:
        example = None
    rrd = out / "explain.rrd"
    if example is not None:
        video, annotations = example
        lines.append(f"drivex explain {video} --run {out} --rrd {rrd} --annotations {annotations}")
        lines.append(f"rerun {rrd}")
    if (out / "train.rrd").exists():
        lines.append(f"rerun {out / 'train.rrd'}      # the training curves")
    return lines


def example_clip(data: str | Path) -> tuple[Path, Path] | None:
    """An accident clip of ``data``'s testing split (any clip if none) and what `drivex explain --annotations`
    reads its ground truth from (DADA: ROOT/testing/<clip>, DAD: the video itself); None when the split has no
    clips. A :class:`DrivexError` when the data cannot be read."""
    from drivex.data.datasets import detect_kind, open_dataset

    kind = detect_kind(data)
    clips = list(open_dataset(data, "testing", kind=kind))
    clip = next((c for c in clips if c.label == 1), clips[0] if clips else None)
    if clip is None:
        return None
    return clip.video.path, clip.video.path if kind == "dad" else Path(data) / "testing" / clip.clip_id
