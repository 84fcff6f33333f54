"""Running a trained agent over any video, streaming, to produce explanation records.

Frames are read in chunks, decoded and letterboxed in a background thread while G runs on the
previous chunk (:func:`drivex.io.prefetch.prefetch`); each chunk goes to the device once, as uint8.
The bottom-up pass of a chunk runs as one batch ahead of the agent (it does not depend on actions),
then the agent steps through the chunk: top-down map at its last fixation, fusion, state, action.
Memory stays bounded by the chunk, whatever the video's length. Maps are cropped to the video's own
frame (the letterbox padding removed) before they go into a record.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

import drivex
from drivex.agents import LSTMState, zero_lstm_state
from drivex.data.preprocess import FrameCrop, Letterbox, crop_to_aspect, mirror_box, mirror_point
from drivex.env.observer import BottomUp, model_input, split_motion
from drivex.errors import DrivexError
from drivex.explain.domain import domain_features
from drivex.explain.ground_truth import ClipAnnotations, load_clip_annotations
from drivex.explain.records import ExplanationRecord, GroundTruth, require_fit
from drivex.io.prefetch import prefetch
from drivex.io.video import VideoReader, probe
from drivex.precision import check_device
from drivex.proc import process_age_s
from drivex.runs import LoadedRun, load_ensemble, load_run, shared_crop

#: The model that ships inside the package (trained on drivex's synthetic benchmark).
BUNDLED_RUN = drivex.ASSETS / "default_run"
CHUNK = 16


def refuse_bundled(folder: str | Path, doing: str, way: str) -> None:
    """Refuse to write into the bundled model's folder (part of the installation, shared by every user of
    it): ``doing`` says what would have been written, ``way`` what to do instead."""
    if Path(folder).resolve() == BUNDLED_RUN.resolve():
        raise DrivexError(f"{folder} is drivex's bundled model, part of the installation: {doing} would change "
                          f"it; {way}")


def resolve_run(run: str | Path | None, precision: str | None = "auto", device: str = "cpu") -> LoadedRun:
    """The given run, or the bundled default model, inference-only, G in ``precision`` (see drivex.precision)."""
    check_device(device)
    if run is not None:
        return load_run(run, precision=precision, device=device)
    if not (BUNDLED_RUN / "agent_best.pt").exists():
        raise DrivexError("this installation has no bundled model; pass --run RUN (from `drivex train`)")
    return load_run(BUNDLED_RUN, precision=precision, device=device)


def resolve_runs(runs: str | Path | Sequence[str | Path] | None, precision: str | None = "auto",
                 device: str = "cpu") -> list[LoadedRun]:
    """One run or several (an ensemble, :func:`drivex.runs.load_ensemble`); none: the bundled model."""
    if runs is None or isinstance(runs, (str, Path)):
        return [resolve_run(runs, precision, device)]
    runs = list(runs)
    if len(runs) <= 1:
        return [resolve_run(runs[0] if runs else None, precision, device)]
    check_device(device)
    return load_ensemble(runs, device=device, precision=precision)


def default_interval(loaded: LoadedRun, video_fps: float) -> int:
    """Frame interval that keeps the step rate the agent was trained at (6 steps/s for DADA)."""
    return max(1, int(round(video_fps / loaded.step_fps)))


STEP_RATE_TOLERANCE = 0.2
"""`drivex explain` warns when the default interval steps a video more than this share off the run's step rate
(DAD's 20 fps at 6.67 steps/s for a 6 steps/s run is within; a 1 fps timelapse or 15 fps at 7.5 is not)."""


def _count(n: int, thing: str) -> str:
    return f"{n} {thing}{'' if n == 1 else 's'}"


@dataclass
class StepContext:
    """What the what-if of the *next* step needs, kept by sessions (not by plain explanation)."""

    frame_input: np.ndarray
    """(H, W, 3) uint8 letterboxed frame of this step."""
    lstm_after: LSTMState
    """The accident LSTM state after this step's action (fed to the next step)."""
    score: float
    history: torch.Tensor
    """What the state carries to the next step (:attr:`drivex.env.observer.Observation.history`)."""


@dataclass
class VideoExplainer:
    """Iterate over :class:`ExplanationRecord`s of ``video`` under ``agent``."""

    agent: LoadedRun
    video: Path
    interval: int | None = None
    annotations: ClipAnnotations | None = None
    on_step: Callable[[int, StepContext], None] | None = None
    chunk: int = CHUNK
    fit: str = "crop"
    """How the frame is fitted to the run's training aspect (:data:`FITS`)."""
    mirror: bool = False
    """Flip every frame left-right before the agent sees it (after the crop): footage from left-hand traffic
    for a run trained on right-hand traffic. Records, and annotations with them, are of the flipped frame."""
    warn: bool = True
    """Warn about a step rate, a length or a crop that make the scores less trustworthy (an ensemble's first
    member only)."""
    info: object = field(init=False)
    first_frame_age_s: float | None = field(init=False, default=None)
    """Age of the process when the first frame was decoded (start-up: imports, loading the run)."""

    def __post_init__(self) -> None:
        self.info = probe(self.video)
        chosen = self.interval is not None  # the user's interval: its step rate is theirs to choose
        self.interval = self.interval or default_interval(self.agent, self.info.fps)
        require_fit(self.fit)
        self.frame_crop: FrameCrop | None = (crop_to_aspect(self.info.height, self.info.width, self.agent.image_hw)
                                             if self.fit == "crop" else None)
        """The part of each frame the agent sees (None: the whole frame); records hold that part."""
        c = self.frame_crop
        h, w = (c.h, c.w) if c is not None else (self.info.height, self.info.width)
        self.letterbox = Letterbox(h, w, *self.agent.input_shape)
        if self.warn:
            self._warn_about_the_fit(rate_chosen=chosen)

    def _warn_about_the_fit(self, rate_chosen: bool) -> None:
        """One warning each for a step rate far from the run's (unless the user chose the interval), under a second
        of steps, and a crop that keeps less than half the frame: the scores deserve less trust than they seem to.
        (stacklevel 4: the caller of the dataclass's __init__, which calls __post_init__, which calls this.)"""
        info, rate = self.info, self.info.fps / self.interval
        trained = self.agent.step_fps
        if not rate_chosen and abs(rate - trained) > STEP_RATE_TOLERANCE * trained:
            warnings.warn(f"{self.video}: {info.fps:g} fps video stepped every {_count(self.interval, 'frame')} is "
                          f"{rate:.3g} steps/s, and {self.agent.path.name} was trained at {trained:g}: its scores' "
                          "timing is not what it learnt", stacklevel=4)
        steps = len(range(0, info.frame_count, self.interval))
        if steps < trained:
            warnings.warn(f"{self.video}: only {_count(steps, 'step')} ({_count(info.frame_count, 'frame')} "
                          f"stepped every {_count(self.interval, 'frame')}): under a second of what the agent "
                          "reads, too few to score", stacklevel=4)
        c = self.frame_crop
        if c is not None and c.h * c.w < 0.5 * info.height * info.width:
            warnings.warn(f"{self.video}: cutting the {info.width}x{info.height} frame to the training shape keeps "
                          f"only its middle {c.w}x{c.h} ({c.h * c.w / (info.height * info.width):.0%}); "
                          "--fit pad shows the model the whole frame", stacklevel=4)

    @property
    def has_detector(self) -> bool:
        """Whether the records carry the hazard detector's map (:attr:`ExplanationRecord.detector`)."""
        return self.agent.observer.hazard_net is not None

    def crop(self, maps: torch.Tensor) -> np.ndarray:
        """(B, 1, h, w) maps over the model input -> (B, h', w') over the video frame, float32."""
        y0, y1, x0, x1 = self.letterbox.image_region(tuple(maps.shape[-2:]))
        return maps[:, 0, y0:y1, x0:x1].float().cpu().numpy()

    def _decoded_chunks(self) -> Iterator[tuple[list, np.ndarray]]:
        """(frames, letterboxed (n, H, W, 3) uint8) per chunk of ``self.chunk`` frames."""
        chunk = []
        # A damaged end (power cut at a crash) is explained up to its last good frame, with one warning.
        for frame in VideoReader(self.video, interval=self.interval, partial_ok=True):
            if self.first_frame_age_s is None:
                self.first_frame_age_s = process_age_s()
            if self.frame_crop is not None:
                frame = frame._replace(rgb=self.frame_crop.apply(frame.rgb))
            if self.mirror:
                frame = frame._replace(rgb=np.ascontiguousarray(frame.rgb[:, ::-1]))
            chunk.append(frame)
            if len(chunk) == self.chunk:
                yield chunk, np.stack([self.letterbox.pad_image(f.rgb) for f in chunk])
                chunk = []
        if chunk:
            yield chunk, np.stack([self.letterbox.pad_image(f.rgb) for f in chunk])

    def _chunks(self) -> Iterator[tuple[list, np.ndarray]]:
        """The decoded chunks, produced one ahead in a background thread (decode overlaps G)."""
        return prefetch(self._decoded_chunks(), depth=1)

    def __iter__(self) -> Iterator[ExplanationRecord]:
        for records in _play([self], self._chunks()):
            yield records[0]

    def shifts(self, bu: BottomUp, padded: np.ndarray) -> np.ndarray | None:
        """(n,) the domain shift of a chunk's steps from its bottom-up pass (None if the run has no domain)."""
        domain = self.agent.domain
        return None if domain is None else domain.score(
            domain_features(bu.volume, padded, self.letterbox.image_region(padded.shape[1:3]), domain.features))


class _Walk:
    """One agent's walk through a video's steps: its LSTM state, last fixation and score and what its state
    carries. :meth:`step` is given what depends on the frames alone (G's bottom-up pass, the flow, the domain
    shift), so that several agents with the same G can share them."""

    def __init__(self, explainer: VideoExplainer):
        self.explainer = explainer
        learner, observer = explainer.agent.learner, explainer.agent.observer
        self.device = observer.device
        self.lstm = zero_lstm_state(1, learner.config.network.hidden, self.device)
        self.prev_fix: torch.Tensor | None = None
        self.prev_score: torch.Tensor | None = None
        self.history: torch.Tensor | None = None
        self.count = 0

    def step(self, x: torch.Tensor, padded: np.ndarray, frame, bu: BottomUp, flow: torch.Tensor | None,
             shift: float | None) -> ExplanationRecord:
        """One step on ``frame``: ``x`` (1, 3, H, W) its model input, ``padded`` (H, W, 3) its letterboxed frame."""
        ex = self.explainer
        observer, learner, lb = ex.agent.observer, ex.agent.learner, ex.letterbox
        td = None if self.prev_fix is None else observer.top_down(x, self.prev_fix)
        obs = observer.observe(bu, td, self.prev_score, fixation_xy=self.prev_fix, flow=flow, history=self.history)
        self.history = obs.history
        action, self.lstm = learner.act(obs.state, self.lstm, explore=False)
        score = float(((action[0, 0] + 1) / 2).clamp(0, 1))
        fix_in = lb.action_to_point(action[0, 1:].cpu().numpy())
        fix_video = lb.to_source(fix_in)
        maps = ex.crop(torch.cat([obs.bottom_up, obs.top_down, obs.fused]))
        hazard = split_motion(flow)[1]  # the hazard part's map, for the record
        detector = None if hazard is None else ex.crop(hazard)[0]
        ann, c = ex.annotations, ex.frame_crop
        gt_fix = None if ann is None else ann.fixation_at(frame.index)
        box = None if ann is None else ann.box_at(frame.index)
        if c is not None:  # the annotations are in the whole frame's pixels, the record in the crop's
            gt_fix, box = c.to_crop(gt_fix), c.box_to_crop(box)
        if ex.mirror:  # ... and of the flipped frame
            width = frame.rgb.shape[1]
            gt_fix, box = mirror_point(gt_fix, width), mirror_box(box, width)
        record = ExplanationRecord(
            step=self.count, frame_index=frame.index, time_s=frame.time_s, frame=frame.rgb,
            bottom_up=maps[0], top_down=maps[1], fused=maps[2], fusion_weight=float(obs.fusion_weight[0]),
            fixation_input_xy=(float(fix_in[0]), float(fix_in[1])),
            fixation_video_xy=(float(fix_video[0]), float(fix_video[1])), score=score,
            gt_fixation_video_xy=gt_fix, hazard_box=box, domain_shift=shift,
            detector=detector)
        if ex.on_step is not None:
            ex.on_step(self.count, StepContext(padded, self.lstm, score, obs.history))
        self.prev_fix = torch.as_tensor(fix_in, dtype=torch.float32, device=self.device)[None]
        self.prev_score = torch.tensor([score], device=self.device)
        self.count += 1
        return record


def _g_key(observer) -> tuple:
    """What decides whether two observers' bottom-up passes are the same: G's weights, precision and device."""
    from drivex.attention.saliency.weights import weights_fingerprint

    return weights_fingerprint(observer.model), observer.precision, str(observer.device)


def _hazard_key(observer) -> int | None:
    """Which hazard detector's map travels with an observer's flow (None: none), for sharing the flow."""
    return None if observer.hazard_net is None else id(observer.hazard_net)


@torch.no_grad()
def _play(members: Sequence[VideoExplainer], chunks: Iterator[tuple[list, np.ndarray]]) -> Iterator[list]:
    """Every member's record of each step of ``chunks`` (the first member's decoded frames), in lockstep.

    What depends on the frames alone is computed once for the members that agree on it: G's bottom-up pass
    once per distinct G (its weights, precision and device), each step's flow once per kind of flow (and of
    hazard detector); each
    member then takes its own top-down pass, state and action."""
    walks = [_Walk(m) for m in members]
    groups: dict[tuple, list[int]] = {}
    for k, m in enumerate(members):
        groups.setdefault(_g_key(m.agent.observer) if len(members) > 1 else (), []).append(k)
    prev_frame = None
    for chunk, padded in chunks:
        passes: list = [None] * len(members)
        for ks in groups.values():
            observer = members[ks[0]].agent.observer
            x = model_input(padded, observer.device)  # one host-to-device copy per chunk and G, of uint8
            bu = observer.bottom_up(x)
            for k in ks:
                passes[k] = (x, bu, members[k].shifts(bu, padded))
        for j, frame in enumerate(chunk):
            flows: dict[tuple, torch.Tensor | None] = {}
            records = []
            for walk, m, (x, bu, shifts) in zip(walks, members, passes, strict=True):
                observer = m.agent.observer
                flow_key = (observer.needs_motion, observer.flow, observer.map_hw(), str(observer.device),
                            _hazard_key(observer))
                if flow_key not in flows:
                    flows[flow_key] = observer.motion(prev_frame, padded[j:j + 1])
                records.append(walk.step(x[j:j + 1], padded[j], frame, BottomUp(bu.saliency[j:j + 1],
                                                                                bu.volume[j:j + 1]),
                                         flows[flow_key], None if shifts is None else float(shifts[j])))
            prev_frame = padded[j:j + 1]
            yield records


def merge_records(records: Sequence[ExplanationRecord]) -> ExplanationRecord:
    """An ensemble's record of one step from its members' records of that step (the same frame).

    Its score, fixation, maps, fusion weight and domain shift are the mean of the members' (as ``drivex
    eval`` scores an ensemble: the mean of the scores and of the fixations); each member's own score is
    kept in ``member_scores``. One record is returned as it is."""
    first = records[0]
    if len(records) == 1:
        return first
    if any(r.frame_index != first.frame_index for r in records):
        raise ValueError("the ensemble's members stepped through different frames")

    def mean(name: str) -> np.ndarray:
        return np.mean([np.asarray(getattr(r, name), dtype=np.float64) for r in records], axis=0)

    shifts = [r.domain_shift for r in records if r.domain_shift is not None]
    detectors = [r.detector for r in records if r.detector is not None]  # the members with a hazard detector
    maps = {m: mean(m).astype(np.float32) for m in ("bottom_up", "top_down", "fused")}
    fix_in, fix_video = mean("fixation_input_xy"), mean("fixation_video_xy")
    return dataclasses.replace(
        first, **maps, fusion_weight=float(mean("fusion_weight")), score=float(mean("score")),
        fixation_input_xy=(float(fix_in[0]), float(fix_in[1])), fixation_video_xy=(float(fix_video[0]),
                                                                                   float(fix_video[1])),
        domain_shift=float(np.mean(shifts)) if shifts else None, member_scores=tuple(r.score for r in records),
        detector=np.mean(detectors, axis=0).astype(np.float32) if detectors else None)


class EnsembleExplainer:
    """:class:`ExplanationRecord`s of ``video`` under several agents played as one ensemble.

    Each member plays the video on its own (its own fixations, top-down maps and LSTM state), as in
    ``drivex eval RUN RUN2 ...``; each step's record is the mean of the members' (:func:`merge_records`).
    The video is decoded once and its flow computed once (per kind of flow), and members with the same G (a
    run's epochs, runs that share a G) share its bottom-up pass, so each such member beyond the first adds
    a top-down pass and its policy per step. ``on_step(member, step, context)`` sees every member's step.
    """

    def __init__(self, agents: Sequence[LoadedRun], video: Path, interval: int | None = None,
                 annotations: ClipAnnotations | None = None,
                 on_step: Callable[[int, int, StepContext], None] | None = None, chunk: int = CHUNK,
                 fit: str = "crop", mirror: bool = False):
        if not agents:
            raise DrivexError("an ensemble needs at least one run")

        def hook(k: int) -> Callable[[int, StepContext], None] | None:
            return None if on_step is None else lambda step, ctx: on_step(k, step, ctx)

        first = VideoExplainer(agents[0], video, interval, annotations, hook(0), chunk, fit, mirror)
        self.members = [first] + [VideoExplainer(a, video, first.interval, annotations, hook(k), chunk, fit, mirror,
                                                 warn=False)
                                  for k, a in enumerate(agents[1:], start=1)]
        if fit == "crop":  # the video is decoded (and cut) once, for all of them
            shared_crop(agents, first.info.height, first.info.width, video.name)
        self.info, self.interval, self.letterbox = first.info, first.interval, first.letterbox
        self.frame_crop, self.mirror = first.frame_crop, mirror
        self.crop = first.crop

    @property
    def has_detector(self) -> bool:
        """Whether the records carry a hazard detector's map (the mean of the members that have one)."""
        return any(m.has_detector for m in self.members)

    @property
    def first_frame_age_s(self) -> float | None:
        """Age of the process when the first member decoded its first frame."""
        return self.members[0].first_frame_age_s

    def __iter__(self) -> Iterator[ExplanationRecord]:
        for records in _play(self.members, self.members[0]._chunks()):
            yield merge_records(records)


def explain_video(video: str | Path, run: str | Path | Sequence[str | Path] | None = None,
                  interval: int | None = None, annotations: str | Path | None = None,
                  precision: str | None = "auto", device: str = "cpu",
                  fit: str = "crop", mirror: bool = False) -> VideoExplainer | EnsembleExplainer:
    """Records of every ``interval``-th frame of ``video`` under ``run`` (default: the bundled model).

    ``run`` may be several runs or checkpoints: an ensemble (:class:`EnsembleExplainer`). The explainer
    is returned (iterate over it once); after the first record its ``first_frame_age_s`` tells how long
    the process took to get to the first decoded frame. ``fit`` (:data:`FITS`) says how a video of another
    aspect ratio than the training footage is fitted, ``mirror`` whether its frames are flipped left-right."""
    ann = load_clip_annotations(annotations, video) if annotations is not None else None
    agents = resolve_runs(run, precision, device)
    if len(agents) == 1:
        return VideoExplainer(agents[0], Path(video), interval, ann, fit=fit, mirror=mirror)
    return EnsembleExplainer(agents, Path(video), interval, ann, fit=fit, mirror=mirror)


def load_ground_truth(video: str | Path, annotations: str | Path) -> GroundTruth:
    """Time of accident and label of the clip named by ``annotations`` (times in ``video``'s seconds)."""
    return load_clip_annotations(annotations, video).ground_truth(probe(video).fps)


@dataclass
class WhatIf:
    """The next step's top-down and fused maps and accident score had the agent looked at another point."""

    top_down: np.ndarray
    fused: np.ndarray
    score: float
    fusion_weight: float


class ExplainSession:
    """An explained video held in memory for the interactive app, with a what-if oracle.

    ``whatif(step, (x, y))`` replays step ``step + 1`` with the fixation chosen at ``step`` replaced by
    the video pixel (x, y): same frame, same LSTM state, same fusion weight; only where it looked differs.
    Given several agents (an ensemble, see :class:`EnsembleExplainer`) every member looks there, and the
    what-if is the mean of theirs.
    """

    def __init__(self, agent: LoadedRun | Sequence[LoadedRun], video: Path, interval: int | None = None,
                 annotations: ClipAnnotations | None = None, threshold: float = 0.5, fit: str = "crop",
                 mirror: bool = False):
        self.agents = [agent] if isinstance(agent, LoadedRun) else list(agent)
        self.threshold = threshold
        self.title = video.name
        self._contexts: list[list[StepContext]] = [[] for _ in self.agents]
        explainer = EnsembleExplainer(self.agents, video, interval, annotations,
                                      on_step=lambda k, step, ctx: self._contexts[k].append(ctx), fit=fit,
                                      mirror=mirror)
        self.letterbox = explainer.letterbox
        self._crop = explainer.crop
        self.records: list[ExplanationRecord] = list(explainer)
        gt = annotations.ground_truth(explainer.info.fps) if annotations is not None else None
        self.toa_s = None if gt is None else gt.toa_s

    @torch.no_grad()
    def whatif(self, step: int, fixation_video_xy: tuple[float, float]) -> WhatIf | None:
        """None when ``step`` is the last one (there is no next frame to look at)."""
        if not 0 <= step < len(self.records) - 1:
            return None
        point = self.letterbox.to_input(np.asarray(fixation_video_xy, dtype=np.float64))
        each = [self._member_whatif(agent, contexts[step], contexts[step + 1], point)
                for agent, contexts in zip(self.agents, self._contexts, strict=True)]
        if len(each) == 1:
            return each[0]
        return WhatIf(np.mean([w.top_down for w in each], axis=0).astype(np.float32),
                      np.mean([w.fused for w in each], axis=0).astype(np.float32),
                      float(np.mean([w.score for w in each])), float(np.mean([w.fusion_weight for w in each])))

    def _member_whatif(self, agent: LoadedRun, ctx: StepContext, nxt: StepContext, point: np.ndarray) -> WhatIf:
        observer, learner = agent.observer, agent.learner
        device = next(observer.model.parameters()).device
        x = model_input(nxt.frame_input[None], device)
        bu = observer.bottom_up(x)
        fixation = torch.as_tensor(point, dtype=torch.float32, device=device)[None]
        td = observer.top_down(x, fixation)
        flow = observer.motion(ctx.frame_input[None], nxt.frame_input[None])
        obs = observer.observe(bu, td, torch.tensor([ctx.score], device=device), fixation_xy=fixation, flow=flow,
                               history=ctx.history)
        action, _ = learner.act(obs.state, ctx.lstm_after, explore=False)
        maps = self._crop(torch.cat([obs.top_down, obs.fused]))
        return WhatIf(maps[0], maps[1], float(((action[0, 0] + 1) / 2).clamp(0, 1)), float(obs.fusion_weight[0]))


def _example_video(agent: LoadedRun) -> tuple[Path, ClipAnnotations | None]:
    """An accident clip of the data the run was trained on, for `drivex app RUN`."""
    from drivex.training.defaults import example_clip

    data = agent.meta.get("data")
    if not data:
        raise DrivexError(f"{agent.path}: the run does not say where its data is; pass a VIDEO to the app")
    if not Path(data).exists():
        raise DrivexError(f"{agent.path}: the run's data ({data}) is not on this machine; pass a VIDEO to the app")
    try:
        found = example_clip(data)
    except DrivexError as e:
        raise DrivexError(f"{agent.path}: no example clip in the run's data ({e}); pass a VIDEO to the app") from None
    if found is None:
        raise DrivexError(f"{agent.path}: the run's data ({data}) has no testing clips; pass a VIDEO to the app")
    video, annotations = found
    return video, load_clip_annotations(annotations, video)


def make_session(video_path: str | Path | None = None, run: str | Path | Sequence[str | Path] | None = None,
                 annotations: str | Path | None = None, interval: int | None = None,
                 precision: str | None = "auto", fit: str = "crop", mirror: bool = False) -> ExplainSession:
    """A session for the app: a video under a run or an ensemble of runs (default: bundled), or the
    (first) run's own example clip."""
    agents = resolve_runs(run, precision)
    ann = load_clip_annotations(annotations, video_path) if annotations is not None and video_path else None
    if video_path is None:
        video, ann = _example_video(agents[0])
    else:
        video = Path(video_path)
    return ExplainSession(agents, video, interval, ann, fit=fit, mirror=mirror)
