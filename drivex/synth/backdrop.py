"""Synthetic hazards over real footage (``drivex synth --backgrounds``).

Every clip of such a benchmark is a window of a real video (cut to the benchmark's aspect, as
``drivex explain`` cuts footage, and resized) with only the clip's hazard drawn into it: the car that
cuts in, brakes ahead or comes across, on its simulated path, lit by the clip's light, with the
simulated jolt of a crash applied to the whole picture. Road, traffic, scenery, weather and sensor are
the real camera's. The annotations are the synthetic world's (labels, contact frame, hazard boxes,
gaze), so ``drivex eval`` scores a model on real backgrounds, and benign footage of one's own camera
becomes a test of whether a model still anticipates there, where real crash footage is not at hand.

The footage plays at the pace the simulated car drives (:func:`footage_times`): after a crash it halts
with it, so a collision shows as the closing object, the jolt and the stop. What it cannot show: the real
car's own speed (the footage is assumed to cruise steadily), the real traffic reacting (it freezes with
the stop), and the hazard is a synthetic body that ignores the real scene (it can pass through a real car).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from drivex.data.preprocess import crop_to_aspect
from drivex.errors import DrivexError, TruncatedVideoWarning, VideoError
from drivex.io.video import VIDEO_SUFFIXES, VideoReader, read_frames

BACKDROP_JPEG_QUALITY = 90
"""JPEG quality of a composite frame: the footage carries its own camera's compression already."""

LONG_BACKDROP_S = 600.0
"""Videos longer than this get a warning: inter-coded video is decoded from its start for every clip."""


@dataclass(frozen=True)
class Backdrop:
    """One real video a benchmark's clips are cut from."""

    path: Path
    fps: float
    frames: int
    """Frames that decode (a damaged file's header can promise more)."""

    @property
    def seconds(self) -> float:
        return self.frames / self.fps


def find_backdrops(source: Path) -> list[Path]:
    """A video file, or the videos directly inside a folder (sorted by name)."""
    source = Path(source)
    if source.is_file():
        return [source]
    if not source.is_dir():
        raise DrivexError(f"--backgrounds {source}: no such file or folder")
    paths = sorted(p for p in source.iterdir()  # not the ._name shadows that copying to a FAT card leaves
                   if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES and not p.name.startswith("."))
    if not paths:
        raise DrivexError(f"--backgrounds {source}: no videos in it ({', '.join(sorted(VIDEO_SUFFIXES))})")
    return paths


def probe_backdrops(paths: list[Path], seconds: float) -> list[Backdrop]:
    """The videos at least ``seconds`` long (decoded to the end, so a damaged file counts its good frames);
    one warning names those that are shorter, one those that do not decode, and none usable is an error."""
    usable, short, broken = [], [], []
    for path in paths:
        try:
            reader = VideoReader(path, partial_ok=True)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", TruncatedVideoWarning)
                decoded = sum(1 for _ in reader)
        except VideoError as err:
            broken.append(str(err))
            continue
        backdrop = Backdrop(reader.info.path, reader.info.fps, decoded)
        (usable if backdrop.seconds >= seconds else short).append(backdrop)
    if short:
        names = ", ".join(f"{b.path.name} ({b.seconds:.1f} s)" for b in short)
        warnings.warn(f"--backgrounds: skipping {len(short)} video{'s' * (len(short) != 1)} shorter than a clip "
                      f"({seconds:g} s): {names}", stacklevel=2)
    if broken and (usable or short):
        one = len(broken) == 1
        warnings.warn(f"--backgrounds: skipping {len(broken)} video{'' if one else 's'} that "
                      f"{'does' if one else 'do'} not decode: "
                      + "; ".join(broken), stacklevel=2)
    elif broken:
        raise DrivexError(f"--backgrounds: {broken[0]}" + (f" (and {len(broken) - 1} more)" if len(broken) > 1 else ""))
    long = [b for b in usable if b.seconds > LONG_BACKDROP_S]
    if long:
        warnings.warn(f"--backgrounds: {', '.join(b.path.name for b in long)} "
                      f"{'is' if len(long) == 1 else 'are'} longer than {LONG_BACKDROP_S / 60:g} minutes; each clip "
                      "decodes its video from the start, so cutting long drives into shorter files is much faster",
                      stacklevel=2)
    if not usable:
        raise DrivexError(f"--backgrounds: no video is at least a clip long ({seconds:g} s); use a shorter --seconds")
    return usable


def footage_times(ego_s: np.ndarray, ego_v: np.ndarray) -> np.ndarray:
    """(T,) seconds into the footage for each frame of a clip whose simulated car has travelled ``ego_s``
    (m) from a cruise at ``ego_v[0]`` (m/s): the footage as if its car drove at that cruise, so that it
    halts where the simulated car does (a crash's stop) instead of driving on through the hazard."""
    return np.asarray(ego_s, dtype=np.float64) / float(ego_v[0])


def footage_frames(backdrop: Backdrop, times_s: np.ndarray) -> list[int]:
    """The video's frame on screen at each time in ``times_s`` (seconds into it; a small slack, so 0.3 s at
    10 fps is frame 3, not 2), at most its last good frame."""
    last = backdrop.frames - 1
    return [min(last, int(np.floor(t * backdrop.fps + 1e-6))) for t in np.asarray(times_s, dtype=np.float64)]


def backdrop_frames(backdrop: Backdrop, indices: list[int], size: tuple[int, int]) -> list[np.ndarray]:
    """BGR pictures of ``size`` (W, H) of the video's frames ``indices`` (non-decreasing), cut to the size's
    aspect (centred, as ``drivex explain --fit crop`` cuts footage) and resized."""
    pictures = {f.index: _fit(cv2.cvtColor(f.rgb, cv2.COLOR_RGB2BGR), size)
                for f in read_frames(backdrop.path, sorted(set(indices)))}
    return [pictures[i] for i in indices]


def _fit(bgr: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    crop = crop_to_aspect(bgr.shape[0], bgr.shape[1], (size[1], size[0]))
    if crop is not None:
        bgr = crop.apply(bgr)
    return cv2.resize(bgr, size, interpolation=cv2.INTER_AREA)


class BackdropRenderer:
    """Frames of one composite clip: the backdrop shifted by the clip's shake and jolt, its actors (the
    hazard) drawn by ``renderer`` over it and softened at their edges, as the real lens would."""

    def __init__(self, renderer, pictures: list[np.ndarray]):
        self.renderer, self.pictures = renderer, pictures

    def frame(self, t: int) -> np.ndarray:
        ox, oy = (float(v) for v in self.renderer.offsets[t])
        picture = self.pictures[t]
        if ox or oy:
            shift = np.float32([[1, 0, ox], [0, 1, oy]])
            picture = cv2.warpAffine(picture, shift, picture.shape[1::-1], borderMode=cv2.BORDER_REPLICATE)
        layer = picture.copy()
        self.renderer.draw_actors(layer, t)
        drawn = np.any(layer != picture, axis=2)
        if drawn.any():
            alpha = cv2.GaussianBlur(drawn.astype(np.float32), (3, 3), 0)[..., None]
            soft = cv2.GaussianBlur(layer, (3, 3), 0).astype(np.float32)
            picture = (picture * (1 - alpha) + soft * alpha + 0.5).astype(np.uint8)
        return self.renderer.dip(picture, t)
