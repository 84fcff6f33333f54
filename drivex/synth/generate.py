"""Generate the whole benchmark: plan clips over splits and labels, simulate, render and write them.

Reproducibility: the plan comes from ``default_rng((seed, 0))`` and clip i from ``default_rng((seed, 1, i))``,
so equal configs give byte-identical files (the MJPG encoder is deterministic too).
"""

from __future__ import annotations

import json
import re
import shutil
import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from drivex.errors import DrivexError, some_of
from drivex.io.writable import require_output_folder
from drivex.synth.backdrop import (
    BACKDROP_JPEG_QUALITY,
    Backdrop,
    BackdropRenderer,
    backdrop_frames,
    footage_frames,
    footage_times,
    probe_backdrops,
)
from drivex.synth.camera import Camera, actor_boxes, draw_camera
from drivex.synth.config import LIGHT_MIX, SCENARIO_IDS, SPLITS, WEATHER_MIX, SynthConfig
from drivex.synth.gaze import AttentionPainter, simulate_scanpath
from drivex.synth.render import Renderer, camera_offsets
from drivex.synth.world import build_world, passing_traffic
from drivex.synth.writer import ClipPaths, boxes_to_json, open_video, write_annotation, write_coordinates


@dataclass(frozen=True)
class ClipPlan:
    """What clip ``index`` will be, decided before anything is simulated."""

    index: int
    """Global clip number (seeds the clip's generator)."""
    split: str
    """training, validation or testing."""
    label: int
    """1 = accident, 0 = none."""
    near_miss: bool
    """Label 0 with a hazard that aborts."""
    scenario: str
    """Scenario name."""
    vid: str
    """Zero-padded video number inside the scenario folder."""


@dataclass(frozen=True)
class ClipMeta:
    """What was written for one clip."""

    split: str
    """Split folder."""
    acc: str
    """Scenario-category folder (see :data:`drivex.synth.config.SCENARIOS`)."""
    vid: str
    """Video number."""
    scenario: str
    """Scenario name."""
    label: int
    """1 = accident."""
    near_miss: bool
    """A hazard that aborted (label 0)."""
    frames: int
    """Frames in the video."""
    onset: int | None
    """Hazard onset frame."""
    toa: int
    """Contact frame, -1 without accident."""
    weather: str
    """Weather of the clip."""
    light: str
    """Light of the clip."""

    @property
    def line(self) -> str:
        """The split-list line "<acc>/<vid> <label> <start> <end> <toa>"."""
        return f"{self.acc}/{self.vid} {self.label} 0 {self.frames - 1} {self.toa}"


def split_sizes(n: int, shares: tuple[float, float, float]) -> list[int]:
    """Largest-remainder split of n clips by the shares."""
    w = np.asarray(shares, float) / max(shares)  # first by the largest, so that huge shares cannot overflow the sum
    w = w / w.sum()
    sizes = np.floor(w * n).astype(int)
    for i in np.argsort(-(w * n - sizes), kind="stable")[: n - sizes.sum()]:
        sizes[i] += 1
    return sizes.tolist()


def plan_clips(cfg: SynthConfig) -> list[ClipPlan]:
    """Assign split, label, near miss and scenario to every clip; each split of >= 2 clips gets both labels
    when 0 < accident_ratio < 1. Scenarios are balanced per label by cycling a shuffled order."""
    rng = np.random.default_rng((cfg.seed, 0))
    names = list(cfg.scenarios)
    plans, counters, index = [], {n: 0 for n in names}, 0
    cycles = {label: list(rng.permutation(names)) for label in (0, 1)}
    for split, n in zip(SPLITS, split_sizes(cfg.clips, cfg.splits), strict=True):
        n_acc = int(round(n * cfg.accident_ratio))
        if n >= 2 and 0 < cfg.accident_ratio < 1:
            n_acc = min(max(n_acc, 1), n - 1)
        labels = rng.permutation([1] * n_acc + [0] * (n - n_acc))
        for label in labels.tolist():
            cycle = cycles[label]
            scenario = str(cycle.pop(0))
            cycle.append(scenario)
            near = label == 0 and bool(rng.random() < cfg.near_miss_ratio)
            counters[scenario] += 1
            plans.append(ClipPlan(index, split, label, near, scenario, f"{counters[scenario]:03d}"))
            index += 1
    return plans


def _draw_from(choice: str, mix: dict[str, float], rng: np.random.Generator) -> str:
    if choice != "mix":
        return choice
    names = list(mix)
    return names[rng.choice(len(names), p=np.asarray(list(mix.values())))]


def fix_camera(camera: Camera, cfg: SynthConfig, over_footage: bool) -> Camera:
    """The clip's drawn camera with the configured horizon and field of view; over real footage no bonnet
    (the footage shows its own) and the horizon 0.5 unless given."""
    horizon = cfg.horizon if cfg.horizon is not None else 0.5 if over_footage else camera.horizon
    camera = replace(camera, horizon=horizon, hfov_deg=cfg.hfov if cfg.hfov is not None else camera.hfov_deg)
    return replace(camera, hood=0.0) if over_footage else camera


def draw_stop(cfg: SynthConfig, plan: ClipPlan) -> tuple[float, float] | None:
    """(start s, deceleration m/s^2) of the ego car's braking in a plain drive, drawn with ``cfg.stops``
    from the clip's own stream (so every other clip, and the default world, stay what they were)."""
    if cfg.stops <= 0 or plan.label == 1 or plan.near_miss:
        return None
    rng = np.random.default_rng((cfg.seed, 6, plan.index))
    if rng.random() >= cfg.stops:
        return None
    return float(rng.uniform(0.5, max(0.6, cfg.seconds - 3.0))), float(rng.uniform(3.0, 6.0))


def make_clip(cfg: SynthConfig, plan: ClipPlan, root: Path, backdrops: list[Backdrop] | None = None) -> ClipMeta:
    """Simulate, render and write one clip under ``root``; with ``backdrops`` (:mod:`drivex.synth.backdrop`)
    only its hazard is drawn, over a window of backdrop ``plan.index % len(backdrops)``."""
    rng = np.random.default_rng((cfg.seed, 1, plan.index))
    weather, light = _draw_from(cfg.weather, WEATHER_MIX, rng), _draw_from(cfg.light, LIGHT_MIX, rng)
    stop = draw_stop(cfg, plan)
    world = build_world(plan.scenario, plan.label, plan.near_miss, cfg.frames, cfg.fps, weather, light,
                        cfg.density, cfg.shake, rng, cfg.scene, stop)
    if backdrops:  # the footage holds the road, the traffic and the scenery
        world = replace(world, actors=(world.actors[world.hazard],), hazard=0, props=())
    elif cfg.passing > 0:  # its own random stream: the rest of the clip is the one passing=0 gives
        actors = passing_traffic(world, cfg.passing, np.random.default_rng((cfg.seed, 2, plan.index)))
        world = replace(world, actors=actors)
    camera = fix_camera(draw_camera((cfg.width, cfg.height), rng, cfg.vary_camera), cfg, bool(backdrops))
    boxes = actor_boxes(world, camera)
    offsets = camera_offsets(world, camera)
    vanishing = np.array([camera.cx, camera.cy]) + offsets
    gaze = simulate_scanpath(world, boxes, vanishing, (cfg.width, cfg.height), rng)
    ground_rng = np.random.default_rng((cfg.seed, 3, plan.index)) if cfg.ground == "moving" else None
    shade = (cfg.shade, np.random.default_rng((cfg.seed, 4, plan.index))) if cfg.shade > 0 else None
    renderer = Renderer(world, camera, rng, cfg.sensor, ground_rng, shade)
    source, quality, extra = renderer, renderer.sensor.sensor.jpeg_quality, {}
    if stop is not None:
        extra["ego_stop"] = {"start_s": round(stop[0], 3), "decel_m_s2": round(stop[1], 3)}
    if backdrops:
        source, extra["background"] = _over_footage(cfg, plan, renderer, backdrops[plan.index % len(backdrops)])
        quality = BACKDROP_JPEG_QUALITY
    acc = str(SCENARIO_IDS[plan.scenario])
    paths = ClipPaths(root, plan.split, acc, plan.vid)
    write_videos(source, gaze.xy, paths, cfg, quality)
    recorded = np.ones(cfg.frames, bool) if cfg.full_fixations else gaze.recorded
    write_coordinates(paths.coordinate, gaze.xy, recorded)
    write_annotation(paths.annotation, {
        "scenario": plan.scenario, "label": plan.label, "hazard_onset_frame": world.onset,
        "toa_frame": world.toa, "hazard_boxes": boxes_to_json(boxes[world.hazard]),
        "near_miss": plan.near_miss, "reaction_frame": gaze.notice, "closest_frame": world.closest,
        "distinct_frame": world.distinct,
        "hazard_kind": world.actors[world.hazard].kind, "weather": weather, "light": light, "fps": cfg.fps,
        "scene": world.road.setting,
        "camera": {"hfov_deg": round(camera.hfov_deg, 2), "height_m": round(camera.height, 3),
                   "horizon": round(camera.horizon, 4)},
        **extra,
    })
    return ClipMeta(plan.split, acc, plan.vid, plan.scenario, plan.label, plan.near_miss, cfg.frames,
                    world.onset, world.toa, weather, light)


def _over_footage(cfg: SynthConfig, plan: ClipPlan, renderer: Renderer,
                  backdrop: Backdrop) -> tuple[BackdropRenderer, dict]:
    """The clip's frames over a window of ``backdrop`` (drawn from the clip's own stream) played at the pace
    its simulated car drives, and what its annotation says of them."""
    world = renderer.world
    times = footage_times(world.ego_s, world.ego_v)
    start_s = float(np.random.default_rng((cfg.seed, 5, plan.index)).uniform(0, backdrop.seconds - times[-1]))
    indices = footage_frames(backdrop, start_s + times)
    source = BackdropRenderer(renderer, backdrop_frames(backdrop, indices, (cfg.width, cfg.height)))
    return source, {"video": backdrop.path.name, "start_s": round(start_s, 3), "frames": indices}


def write_videos(renderer: Renderer | BackdropRenderer, xy: np.ndarray, paths: ClipPaths, cfg: SynthConfig,
                 quality: int) -> None:
    """Render and encode the dashcam video (JPEG ``quality``) and the attention video frame by frame."""
    size = (cfg.width, cfg.height)
    painter = AttentionPainter(size)
    rgb = open_video(paths.rgb, cfg.fps, size, colour=True, quality=quality)
    sal = open_video(paths.salmap, cfg.fps, size, colour=False)
    gaze_px = xy.astype(np.int64)  # the painter draws at integer pixels
    try:
        for t in range(cfg.frames):
            rgb.write(renderer.frame(t))
            if t > 0 and np.array_equal(gaze_px[t], gaze_px[t - 1]):
                sal.repeat()  # a fixation holds its point for 150-400 ms: same map, same bytes
            else:
                sal.write(painter.paint(xy[t]))
    finally:
        rgb.release()
        sal.release()


def write_split_lists(root: Path, metas: list[ClipMeta]) -> None:
    """{split}/{split}.txt for every split (an empty file for an empty split)."""
    for split in SPLITS:
        lines = [m.line for m in metas if m.split == split]
        (root / split).mkdir(parents=True, exist_ok=True)
        (root / split / f"{split}.txt").write_text("".join(f"{line}\n" for line in lines), encoding="utf-8")


def generate(out: Path, config: SynthConfig, progress: bool = True, force: bool = False) -> list[ClipMeta]:
    """Write the benchmark to ``out`` and return one :class:`ClipMeta` per clip.

    Everything is written into a temporary folder beside ``out`` and renamed at the end, so an
    interrupted run leaves nothing half-written. A non-empty ``out`` is refused unless ``force``, and even
    then unless it is a benchmark (a folder of other files is never deleted), and an ``out`` that is or
    holds one of the ``backgrounds`` is always refused (replacing it would delete the footage).
    """
    out = Path(out)
    if out.is_symlink():
        raise DrivexError(f"{out}: is a symbolic link; give the folder it points to")
    require_output_folder(out)
    _refuse_replacing_inputs(out, config.backgrounds)
    if out.is_dir() and any(out.iterdir()):
        if not is_benchmark(out):  # a dataset of the same layout (DADA-2000) or anyone's files: never replaced
            raise DrivexError(f"{out}: holds files but no drivex synth benchmark (split lists and synthetic "
                              "annotations); give an empty or new folder")
        if not force:
            raise DrivexError(f"{out} holds a benchmark (use --force to replace it)")
        others = foreign_files(out)
        if others:  # an evaluation written into it, the user's notes: --force replaces a benchmark, not those
            raise DrivexError(f"{out}: holds files drivex synth did not write ({some_of(others, 3)}), which "
                              "replacing the benchmark would delete; move them out or give another OUT")
    out.parent.mkdir(parents=True, exist_ok=True)
    plans = plan_clips(config)
    backdrops = probe_backdrops([Path(p) for p in config.backgrounds], config.seconds) if config.backgrounds else None
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    tmp.chmod(0o755)  # mkdtemp makes it private; the benchmark is an ordinary folder
    try:
        metas = _make_all(config, plans, tmp, progress, backdrops)
        write_split_lists(tmp, metas)
        _replace(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return metas


def _make_all(cfg: SynthConfig, plans: list[ClipPlan], root: Path, progress: bool,
              backdrops: list[Backdrop] | None) -> list[ClipMeta]:
    import click  # the progress bar; only needed here

    cv2.setNumThreads(1)  # clips are small; threads would only fight the other processes
    with click.progressbar(plans, label="generating clips", file=sys.stderr if progress else _Null()) as bar:
        return [make_clip(cfg, plan, root, backdrops) for plan in bar]


def is_benchmark(root: Path) -> bool:
    """Whether ``root`` is a benchmark `drivex synth` wrote (what its --force may replace): a split list, and the
    synthetic annotation (hazard boxes) of the first clip it lists, which DADA-2000 of the same layout lacks."""
    for split in SPLITS:
        listed = root / split / f"{split}.txt"
        if not listed.is_file():
            continue
        with open(listed, encoding="utf-8", errors="replace") as f:
            first = f.readline().split()
        if first:
            ann = root / split / "annotations" / f"{first[0]}.json"
            try:
                return "hazard_boxes" in json.loads(ann.read_text(encoding="utf-8"))
            except (OSError, ValueError, TypeError):
                return False
    return False


#: The files a benchmark holds (relative to its root): each split's list, and per clip its video, saliency
#: video, fixations and annotation, in DADA-2000's scenario folders.
_OWN_FILES = re.compile(r"(?P<split>training|validation|testing)/(?:(?P=split)\.txt|(?:rgb_videos|salmap_videos)/[^/]+/"
                        r"[^/]+\.avi|coordinate/[^/]+/[^/]+_coordinate\.txt|annotations/[^/]+/[^/]+\.json)")


#: What file browsers leave in any folder they show (not a user's work).
_BROWSER_FILES = (".DS_Store", "Thumbs.db", "desktop.ini")


def foreign_files(root: Path) -> list[Path]:
    """The files under the benchmark ``root`` that are not of the kinds `drivex synth` writes (relative to
    ``root``, sorted; what file browsers leave aside); what a --force that replaced the folder would delete
    besides the benchmark."""
    return sorted(p.relative_to(root) for p in root.rglob("*")
                  if not p.is_dir() and p.name not in _BROWSER_FILES
                  and not _OWN_FILES.fullmatch(p.relative_to(root).as_posix()))


def _refuse_replacing_inputs(out: Path, inputs: tuple[str, ...] | list[str]) -> None:
    """Refuse an ``out`` that is, or holds, one of ``inputs``: writing it would delete them."""
    if not out.exists():
        return
    home = out.resolve()
    for given in inputs:
        path = Path(given).resolve()
        if path == home or home in path.parents:
            raise DrivexError(f"{out}: holds the footage given to --backgrounds ({given}); give another OUT")


def _replace(tmp: Path, out: Path) -> None:
    """Move the finished tree into place (removing an old ``out``, which --force allowed)."""
    if out.is_dir():
        shutil.rmtree(out)
    elif out.exists():
        out.unlink()
    tmp.rename(out)


class _Null:
    """A file that swallows the progress bar."""

    def write(self, s: str) -> int:
        return len(s)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False
