"""Reader for DADA-2000 as DRIVE users keep it (SPEC §1.1), and for drivex's synthetic benchmark.

``ROOT/<split>/<split>.txt`` lists one clip per line, ``"<acc>/<vid> <label> <start> <end> <toa>"``;
videos, attention maps and fixation coordinates sit beside it. Coordinate line k+1 belongs to frame
k (drivex does *not* copy DRIVE's off-by-one, which reads line ``fid`` for frame ``fid``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivex.data.clip import Clip, ClipSet, check_offset, phase_fits
from drivex.errors import DataError, VideoError
from drivex.io.video import VideoInfo, probe

SPLITS = ("training", "validation", "testing")


@dataclass(frozen=True)
class PhaseLine:
    """One parsed line of a phase file."""

    clip_id: str
    label: int
    start: int
    end: int
    toa: int
    line: int

    @property
    def acc(self) -> str:
        return self.clip_id.split("/")[0]

    @property
    def vid(self) -> str:
        return self.clip_id.split("/")[1]


def parse_phase_file(path: Path) -> list[PhaseLine]:
    """Parse and check every line of ``<split>.txt``; blank lines are skipped."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise DataError("phase file not found", path) from None
    except (OSError, UnicodeDecodeError) as e:
        raise DataError(f"cannot read phase file: {e}", path) from None
    lines = []
    for no, raw in enumerate(text.splitlines(), start=1):
        if raw.strip():
            lines.append(_parse_line(raw, path, no))
    return lines


def _parse_line(raw: str, path: Path, no: int) -> PhaseLine:
    fields = raw.split()
    expected = "expected '<acc>/<vid> <label> <start> <end> <toa>'"
    if len(fields) != 5:
        raise DataError(f"malformed line {raw.strip()!r}: {expected}", path, no)
    clip_id, *numbers = fields
    if clip_id.count("/") != 1 or not all(clip_id.split("/")):
        raise DataError(f"malformed clip id {clip_id!r}: {expected}", path, no)
    try:
        label, start, end, toa = (int(v) for v in numbers)
    except ValueError:
        raise DataError(f"malformed line {raw.strip()!r}: label, start, end and toa must be integers",
                        path, no) from None
    if label not in (0, 1):
        raise DataError(f"label must be 0 or 1, got {label}", path, no)
    if start < 0 or end < start:
        raise DataError(f"start/end {start}/{end} do not form a frame range", path, no)
    if label == 1 and not start <= toa <= end:
        raise DataError(f"accident frame (toa) {toa} is outside the clip's frames {start}..{end}", path, no)
    return PhaseLine(clip_id, label, start, end, toa if label == 1 else -1, no)


def deduplicate(lines: list[PhaseLine]) -> list[PhaseLine]:
    """DRIVE's rule without augmentation: keep the first line of each (video, label) pair."""
    seen: set[tuple[str, int]] = set()
    kept = []
    for line in lines:
        if (line.clip_id, line.label) not in seen:
            seen.add((line.clip_id, line.label))
            kept.append(line)
    return kept


def read_coordinates(path: Path, frame_count: int) -> np.ndarray:
    """``<vid>_coordinate.txt`` -> (frame_count, 2) float64 source pixels; line k+1 is frame k."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise DataError("fixation coordinate file not found", path) from None
    except (OSError, UnicodeDecodeError) as e:
        raise DataError(f"cannot read fixation coordinates: {e}", path) from None
    rows = [r for r in text.splitlines() if r.strip()]
    if len(rows) < frame_count:
        raise DataError(f"has {len(rows)} fixation lines but the video has {frame_count} frames", path)
    points = np.zeros((frame_count, 2))
    for k, row in enumerate(rows[:frame_count]):
        try:
            x, y = (float(v) for v in row.replace(",", " ").split())
        except ValueError:
            raise DataError(f"malformed fixation {row.strip()!r}: expected 'x,y'", path, k + 1) from None
        if not (np.isfinite(x) and np.isfinite(y)):
            raise DataError(f"fixation {row.strip()!r} is not finite", path, k + 1)
        points[k] = x, y
    return points


class DadaDataset(ClipSet):
    """The clips of one split of a DADA-layout dataset.

    Opening checks the phase file, every video (size, frame rate, frame count) and the frame range
    of every line, so errors surface before any training starts. Frames are decoded later, on demand.
    """

    name = "dada"

    def __init__(self, root: str | Path, split: str = "training", interval: int = 5, deduplicate_lines: bool = True,
                 need_fixations: bool = True, offset: int = 0):
        self.root = Path(root)
        self.split = split
        self.interval = interval
        self.offset = offset
        if interval < 1:
            raise DataError(f"frame interval must be >= 1, got {interval}")
        check_offset(offset, interval)
        split_dir = self.root / split
        if not self.root.is_dir():
            raise DataError("dataset root not found", self.root)
        if not split_dir.is_dir():
            raise DataError(f"split folder '{split}' not found (expected one of {', '.join(SPLITS)})", split_dir)
        phase = split_dir / f"{split}.txt"
        lines = parse_phase_file(phase)
        if deduplicate_lines:
            lines = deduplicate(lines)
        # an offset start can pass a short clip's end or an accident's first frame: those lines have no such phase
        self.clips = [self._clip(split_dir, phase, line, need_fixations) for line in lines
                      if phase_fits(line.start, line.end, line.toa if line.label == 1 else None, offset)]

    def _clip(self, split_dir: Path, phase: Path, line: PhaseLine, need_fixations: bool) -> Clip:
        video_path = split_dir / "rgb_videos" / line.acc / f"{line.vid}.avi"
        info = _probe_for_line(video_path, phase, line.line)
        if line.end >= info.frame_count:
            raise DataError(f"clip end frame {line.end} is beyond the video's last frame {info.frame_count - 1} "
                            f"({video_path})", phase, line.line)
        coord_path = split_dir / "coordinate" / line.acc / f"{line.vid}_coordinate.txt"
        start = line.start + self.offset
        fixations = None
        if coord_path.exists() or need_fixations:
            fixations = read_coordinates(coord_path, info.frame_count)[start:line.end + 1:self.interval]
        salmap = split_dir / "salmap_videos" / line.acc / f"{line.vid}.avi"
        return Clip(
            dataset=self.name, split=self.split, clip_id=line.clip_id, label=line.label, start=start,
            end=line.end, toa_frame=line.toa, interval=self.interval, video=info, fixations=fixations,
            salmap_path=salmap if salmap.exists() else None,
            annotation_path=split_dir / "annotations" / line.acc / f"{line.vid}.json",
            source_line=line.line,
        )


def _probe_for_line(video_path: Path, phase: Path, line: int) -> VideoInfo:
    if not video_path.exists():
        raise DataError(f"video not found: {video_path}", phase, line)
    try:
        return probe(video_path)
    except VideoError as e:
        raise DataError(str(e), phase, line) from None
