"""How far perception limits anticipation: read-outs of what is seen at the hazard, at the driver's gaze
and at G's peak, scored like an agent (the perception-ceiling table in docs/experiments.md).

    python train/perception_ceiling.py BENCH --saliency RUN/saliency.pt [--test-bench OTHER] [--detector HAZARD.pt]
                                       [--cache FILE] [--json]

Needs drivex's synthetic benchmark (its annotations hold the hazard boxes and the frame from which an
accident's motion differs from every near miss's, ``distinct_frame``). For every step of every clip a
read-out (gradient-boosted trees) is trained on the training split to score the phase the oracle scores:
an accident clip's steps from ``distinct_frame`` on are positives, every other step a negative. Each
read-out sees one set of per-step features together with the same features of the previous three steps:

- ``hazard box (annotations)``: the hazard's box size, position, log growth and movement, as a perfect
  detector and tracker would give them;
- ``flow in the hazard box``: the mean Farneback divergence inside the annotated box and the box's
  movement (where the hazard is, but its growth only through the flow);
- ``glance at the driver's gaze``: the ``glance`` part of the state (motion in windows round a point)
  at the driver's fixation of the step, and the point; then with that point moved by Gaussian noise of
  5 % and 10 % of the frame width (an agent whose gaze is that far off);
- ``glance at G's peak``: the same at the bottom-up saliency maximum;
- ``glance at the course peak`` and ``glance at the salient looming peak``: the same at the maximum of
  motion-only locators, the collision-course map of the ``course`` part and the expansion times the
  saliency (smoothed over a ``course`` window); where they point needs no annotation;
- ``glance at the learnt locator's peak``: the same at the maximum of boosted trees fitted on the training
  split to tell the cells inside the hazard's box from the rest, from the maps the state already has
  (saliency, flow, divergence, the collision-course map, the cell's position; :func:`cell_features`);
  ``glance at the peak of a learnt head on G's features``: the same with a logistic regression on G's feature
  volume at the cell (a 1x1 head on G);
- ``glance at the image detector's peak`` (with ``--detector``): the same at the maximum of the hazard
  detector of ``train/hazard_detector.py`` (a CNN on the frame and its change, trained on the boxes);
- ``drivex state``: the whole ``state: drivex`` vector, observed as ``state_probe.py`` does (looking at
  the centre, previous score 0); with ``--detector``, also beside the detector's highest probability, beside
  ``glance`` at its peak, and beside both (what a ``hazard`` state part would add).

They are scored on the testing split with the drive protocol (AP, f-AUC) and the strict protocol
(recall and mTTA at the threshold where at most 10 % of the harmless clips alarm). A read-out is not the
agent: the numbers say what the features make available when a perfect learner reads them.

It also prints each locator's share of the steps from the hazard's onset on whose peak lies inside the
hazard's box, and the fixation distance at 480x640 (the ``drive`` protocol's) of looking where the
locators point: from the hazard's onset on (told by the annotations) or, for the detector, where its own
confidence passes a threshold fitted on the training split (searched among the quantiles of its
confidence there); the training split's median gaze elsewhere.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from drivex.attention.hazard import hazard_cells, load_hazard_net, map_peaks, points_in_boxes
from drivex.attention.motion import divergence
from drivex.attention.state import StateInputs, StateSpec, course_map, window_mean
from drivex.data.datasets import open_dataset
from drivex.metrics.accident import drive_protocol, fixation_distance, strict_protocol
from drivex.training.hazard import dangerous_steps, detect_clip, normalised_boxes

sys.path.insert(0, str(Path(__file__).resolve().parent))
from state_probe import cached, limit_threads, observe_clips, padded, probe_env  # noqa: E402 -- a sibling script

LAGS = 4
GAZE_NOISE = (0.05, 0.1)


@dataclass
class ClipView:
    """What one clip shows, step by step."""

    label: int
    toa_s: float
    step_fps: float
    phase: np.ndarray  # (T,) 1 from the distinct frame of an accident on
    dangerous: np.ndarray  # (T,) bool, from the hazard's onset on (accidents and near misses)
    boxes: np.ndarray  # (T, 4) hazard box x0, y0, x1, y1 normalised by the input; nan where none
    gaze: np.ndarray  # (T, 2) driver's fixation normalised by the input; nan where none
    flow: torch.Tensor  # (T, 2, h, w)
    saliency: torch.Tensor  # (T, 1, h, w) bottom-up, normalised
    volume: torch.Tensor  # (T, C, h, w) G's bottom-up feature volume, fp16
    state: np.ndarray  # (T, D) the drivex state, looking at the centre
    detector: torch.Tensor | None = None  # (T, 1, h, w) the hazard detector's logits, if one was given


def view_split(bench: Path, split: str, saliency: Path, threads: int) -> list[ClipView]:
    clips, observer, env = probe_env(bench, split, saliency, threads, state="drivex")
    h_in, w_in = observer.input_shape
    states = [c[0] for c in observe_clips(clips, env, split)]  # the drivex state, as state_probe observes it
    out = []
    for k, clip in enumerate(clips):
        ann = clip.annotation
        if ann is None or "distinct_frame" not in ann:
            sys.exit(f"error: {clip.clip_id} has no synthetic annotation (distinct_frame): "
                     "the ceiling needs a benchmark made by `drivex synth`")
        lb = env.letterbox(clip)
        steps = clip.num_steps
        frames = np.asarray(clip.frame_indices)
        phase = (frames >= ann["distinct_frame"]).astype(int) if clip.label == 1 and ann["distinct_frame"] else \
            np.zeros(steps, int)
        dangerous, boxes = dangerous_steps(clip), normalised_boxes(clip, (h_in, w_in))
        gaze = np.full((steps, 2), np.nan)
        fix = clip.fixations_input(lb)
        if fix is not None:
            seen = clip.has_fixation
            gaze[seen] = fix[seen] / [w_in, h_in]
        bu = env.bottom_up_of(clip)
        out.append(ClipView(clip.label, clip.toa_s, clip.step_fps, phase, dangerous, boxes, gaze,
                            observer.sequence_motion(env.frames_of(clip)), bu.saliency.float(), bu.volume.half(),
                            states[k]))
        print(f"\r{split}: {k + 1}/{len(clips)} clips", end="", file=sys.stderr)
    print(file=sys.stderr)
    return out


def add_detector(views: list[ClipView], bench: Path, split: str, detector: Path) -> None:
    """Put the hazard detector's maps of each of ``split``'s clips into its view (``views`` in the split's order)."""
    net = load_hazard_net(detector)[0]
    clips = list(open_dataset(bench, split))
    for k, (v, clip) in enumerate(zip(views, clips, strict=True)):
        v.detector = detect_clip(net, clip.letterboxed_frames(clip.letterbox(net.input_shape)))
        print(f"\r{split}: detector on {k + 1}/{len(clips)} clips", end="", file=sys.stderr)
    print(file=sys.stderr)


def _with_lags(x: np.ndarray) -> np.ndarray:
    lagged = [x] + [np.concatenate([np.repeat(x[:1], k, 0), x[:-k]]) for k in range(1, LAGS)]
    return np.concatenate(lagged, axis=1)


def _moves(xy: np.ndarray) -> np.ndarray:
    return np.nan_to_num(np.diff(xy, axis=0, prepend=xy[:1]))


def _box_centre(boxes: np.ndarray) -> np.ndarray:
    return np.stack([(boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2], 1)


def _box_foot(boxes: np.ndarray) -> np.ndarray:
    """(T, 4) boxes -> (T, 2) centre x and bottom edge (where the thing stands on the road)."""
    return np.stack([(boxes[:, 0] + boxes[:, 2]) / 2, boxes[:, 3]], 1)


def box_features(v: ClipView) -> np.ndarray:
    b = v.boxes
    size = np.stack([b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]], 1)
    where = _box_foot(b)
    growth = np.log(np.clip(size, 1e-3, None))
    growth = np.diff(growth, axis=0, prepend=growth[:1])
    seen = np.isfinite(b[:, :1]).astype(float)
    return np.nan_to_num(np.concatenate([seen, size, where, growth, _moves(where)], 1))


def box_flow_features(v: ClipView) -> np.ndarray:
    div = divergence(v.flow)[:, 0].numpy()
    h, w = div.shape[1:]
    inside = np.zeros(len(div))
    for t, b in enumerate(v.boxes):
        if np.isfinite(b).all():
            x0, x1 = int(b[0] * w), max(int(np.ceil(b[2] * w)), int(b[0] * w) + 1)
            y0, y1 = int(b[1] * h), max(int(np.ceil(b[3] * h)), int(b[1] * h) + 1)
            inside[t] = div[t, max(y0, 0):y1, max(x0, 0):x1].mean()
    return np.concatenate([np.nan_to_num(inside)[:, None], _moves(_box_foot(v.boxes))], 1)


def glance_features(v: ClipView, points: np.ndarray) -> np.ndarray:
    """The ``glance`` part at ``points`` (T, 2) in [0, 1] (nan: the centre), beside the points."""
    pts = np.where(np.isfinite(points), points, 0.5).astype(np.float32)
    volume = torch.zeros((len(pts), 1, *v.saliency.shape[2:]))
    inputs = StateInputs(v.saliency, volume, v.flow, fixation=torch.from_numpy(pts))
    return np.concatenate([StateSpec("glance")(inputs).numpy(), pts], 1)


def saliency_peaks(v: ClipView) -> np.ndarray:
    return map_peaks(v.saliency)


def course_peaks(v: ClipView) -> np.ndarray:
    return map_peaks(course_map(v.flow))


def looming_peaks(v: ClipView) -> np.ndarray:
    return map_peaks(window_mean(divergence(v.flow).clamp(min=0) * v.saliency.clamp(min=0)))


def detector_peaks(v: ClipView) -> np.ndarray:
    return map_peaks(v.detector)


LOCATORS = {"G's peak": saliency_peaks, "the course peak": course_peaks, "the salient looming peak": looming_peaks}
#: The image detector's locator, there when the views hold its maps (``--detector``).
DETECTOR = {"the image detector's peak": detector_peaks}
#: Most negative cells per positive one in the learnt locator's fit (the rest are left out at random).
LOCATOR_NEGATIVES = 4


def cell_features(v: ClipView) -> np.ndarray:
    """(T, h, w, F) what a locator may read at each cell of each step: G's saliency (at the cell, over a
    window, against the step's peak, and its change since the previous step), the flow's divergence and
    its windowed mean (now and at the previous step), the windowed flow less the frame's, the
    collision-course map, and the cell's position."""
    t, _, h, w = v.saliency.shape
    sal = v.saliency.clamp(min=0)
    div = divergence(v.flow)
    div_w = window_mean(div)
    flow_w = window_mean(v.flow) - v.flow.mean(dim=(2, 3), keepdim=True)

    def prev(x: torch.Tensor) -> torch.Tensor:  # the previous step's map, the first step's repeated
        return torch.cat([x[:1], x[:-1]])

    xs = torch.linspace(-1, 1, w).view(1, 1, 1, w).expand(t, 1, h, w)
    ys = torch.linspace(-1, 1, h).view(1, 1, h, 1).expand(t, 1, h, w)
    maps = [sal, window_mean(sal), sal / sal.amax(dim=(2, 3), keepdim=True).clamp(min=1e-8), sal - prev(sal),
            div, div_w, prev(div_w), flow_w * 10.0, course_map(v.flow), xs, ys]
    return torch.cat(maps, dim=1).permute(0, 2, 3, 1).numpy()


def box_cells(v: ClipView) -> tuple[np.ndarray, np.ndarray]:
    """(T,) steps whose hazard box is seen from its onset on, and (T, h, w) whether each cell centre is inside."""
    return hazard_cells(v.boxes, v.dangerous, v.saliency.shape[2:])


def volume_features(v: ClipView) -> np.ndarray:
    """(T, h, w, C) G's feature volume at each cell: what a 1x1 head on G would read."""
    return v.volume.float().permute(0, 2, 3, 1).numpy()


def fit_locator(train: list[ClipView], rng: np.random.Generator, features: Callable[[ClipView], np.ndarray],
                model: str):
    """A per-cell classifier (``trees``: boosted trees, ``linear``: logistic regression) of whether a cell
    lies inside the hazard's box, from ``features``, fitted on the training split's steps with a seen
    hazard; returns ``locate(view) -> (T, 2)`` peaks of its map. What a learnt hazard locator could do
    (it needs the boxes of synthetic data to learn from)."""
    from sklearn.ensemble import HistGradientBoostingClassifier
    from sklearn.linear_model import LogisticRegression

    xs, ys = [], []
    for v in train:
        seen, inside = box_cells(v)
        if not seen.any():
            continue
        f, lab = features(v)[seen], inside[seen]
        pos, neg = np.flatnonzero(lab.reshape(-1)), np.flatnonzero(~lab.reshape(-1))
        neg = rng.choice(neg, min(len(neg), LOCATOR_NEGATIVES * max(len(pos), 1)), replace=False)
        keep = np.concatenate([pos, neg])
        xs.append(f.reshape(-1, f.shape[-1])[keep])
        ys.append(lab.reshape(-1)[keep])
    x = np.concatenate(xs)
    mean, std = x.mean(0), x.std(0) + 1e-6
    clf = (HistGradientBoostingClassifier(max_iter=200, learning_rate=0.1, max_leaf_nodes=31, random_state=0)
           if model == "trees" else LogisticRegression(max_iter=500))
    clf.fit((x - mean) / std, np.concatenate(ys))

    def locate(v: ClipView) -> np.ndarray:
        f = features(v)
        t, h, w, n = f.shape
        p = clf.predict_proba((f.reshape(-1, n) - mean) / std)[:, 1].reshape(t, 1, h, w)
        return map_peaks(torch.from_numpy(p).float())

    return locate


#: Learnt locators: name -> (what they read at each cell, the classifier).
LEARNT = {"the learnt locator's peak": (cell_features, "trees"),
          "the peak of a learnt head on G's features": (volume_features, "linear")}


def peak_in_box(views: list[ClipView], peaks: list[np.ndarray]) -> float:
    """Share of the steps from a hazard's onset on (where its box is seen) whose located point, ``peaks``
    (T, 2) for each view, is inside it."""
    hits = [points_in_boxes(points[seen], v.boxes[seen])
            for v, points in zip(views, peaks, strict=True) if (seen := box_cells(v)[0]).any()]
    return float(np.concatenate(hits).mean()) if hits else float("nan")


def readouts(v: ClipView, rng: np.random.Generator, located: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Every read-out's features of ``v``; ``located`` holds each locator's (T, 2) points in it."""
    out = {"hazard box (annotations)": box_features(v), "flow in the hazard box": box_flow_features(v),
           "glance at the driver's gaze": glance_features(v, v.gaze)}
    for sigma in GAZE_NOISE:
        noisy = v.gaze + rng.normal(0.0, sigma, v.gaze.shape) * [1.0, v.flow.shape[3] / v.flow.shape[2]]
        out[f"glance at the gaze, {sigma:.0%} of the width off"] = glance_features(v, np.clip(noisy, 0, 1))
    for name, points in located.items():
        out[f"glance at {name}"] = glance_features(v, points)
    out["drivex state"] = v.state
    if v.detector is not None and "the image detector's peak" in located:  # what a `hazard` state part would add
        confidence, glance = detector_confidence(v)[:, None], out["glance at the image detector's peak"]
        out["drivex state and the detector's confidence"] = np.concatenate([v.state, confidence], 1)
        out["drivex state and glance at the detector's peak"] = np.concatenate([v.state, glance], 1)
        out["drivex state, the detector's confidence and glance at its peak"] = np.concatenate(
            [v.state, confidence, glance], 1)
    return {k: _with_lags(x) for k, x in out.items()}


def looked_at(views: list[ClipView], points: list[np.ndarray]) -> float:
    """The ``drive`` protocol's fixation distance at 480x640 of looking at ``points`` (T, 2) in [0, 1] in each
    view: step t's point against the driver's gaze of step t+1."""
    steps = max(len(v.gaze) for v in views)
    pred, truth = np.zeros((len(views), steps, 2)), np.zeros((len(views), steps, 2))
    for i, (v, p) in enumerate(zip(views, points, strict=True)):
        truth[i, : len(v.gaze) - 1] = np.nan_to_num(v.gaze[1:], nan=0.0) * [640, 480]  # 0: no gaze, not scored
        pred[i, : len(p)] = p * [640, 480]
    return fixation_distance(pred, truth)


def gated(v: ClipView, points: np.ndarray, gate: np.ndarray, median: np.ndarray) -> np.ndarray:
    """``points`` where ``gate`` (T,), ``median`` elsewhere."""
    return np.where(gate[:, None], points, median[None, :])


def detector_confidence(v: ClipView) -> np.ndarray:
    """(T,) the detector's highest cell probability."""
    return torch.sigmoid(v.detector.reshape(len(v.detector), -1).amax(1)).numpy()


def fixations(train: list[ClipView], test: list[ClipView], train_at: list[dict],
              test_at: list[dict]) -> tuple[dict[str, float], float | None]:
    """Fixation distances (480x640) on ``test`` of predictors built on the locators: the training split's
    median gaze; G's peak at every step; each locator's peak from the hazard's onset on while its box is
    seen, the median otherwise (when to look told by the annotations); and, with a detector, its peak where
    its confidence passes a threshold fitted on the training split among the quantiles of its confidence there,
    :data:`GATE_QUANTILES` (when to look told by itself). Returns
    the distances by predictor, and that threshold (None without a detector)."""
    median = np.nanmedian(np.concatenate([v.gaze for v in train]), axis=0)
    out = {"the training split's median gaze": looked_at(test, [np.broadcast_to(median, v.gaze.shape)
                                                                    for v in test]),
           "G's peak at every step": looked_at(test, [at["G's peak"] for at in test_at]),
           "the hazard box's centre from its onset on, the median before (a perfect locator)": looked_at(
               test, [gated(v, np.nan_to_num(_box_centre(v.boxes)), box_cells(v)[0], median) for v in test])}
    for name in test_at[0]:
        out[f"{name} from the hazard's onset on, the median before"] = looked_at(
            test, [gated(v, at[name], box_cells(v)[0], median) for v, at in zip(test, test_at, strict=True)])
    if "the image detector's peak" in test_at[0]:
        sure = {id(v): detector_confidence(v) for v in (*train, *test)}  # once per view, not per threshold

        def at_threshold(views: list[ClipView], ats: list[dict], tau: float) -> float:
            return looked_at(views, [gated(v, at["the image detector's peak"], sure[id(v)] >= tau, median)
                                     for v, at in zip(views, ats, strict=True)])

        seen = np.concatenate([sure[id(v)] for v in train])
        taus = np.unique(np.quantile(seen, GATE_QUANTILES))  # the detector's own scale: its probabilities bunch up
        tau = float(min(taus, key=lambda t: at_threshold(train, train_at, t)))
        out[CONFIDENT] = at_threshold(test, test_at, tau)
        return out, tau
    return out, None


#: Quantiles of the detector's confidence over the training split's steps that the gate's threshold is
#: searched among (the share of steps it leaves at the median gaze).
GATE_QUANTILES = (*np.linspace(0.05, 0.95, 19), 0.975, 0.99)


#: The fixation row of the detector gated on its own confidence (its threshold is ``detector threshold``).
CONFIDENT = "the image detector's peak where its highest probability passes a threshold fitted on the training " \
            "split, the median elsewhere"


def ceiling(train: list[ClipView], test: list[ClipView]) -> tuple[list[dict], dict[str, float], dict[str, float],
                                                                  float | None]:
    """The read-outs' scores on ``test``, each locator's share of steps inside the hazard's box there, and
    the fixation distances of looking where the locators point with the detector's threshold
    (:func:`fixations`)."""
    from sklearn.ensemble import HistGradientBoostingClassifier

    learnt = {name: fit_locator(train, np.random.default_rng(1), f, m) for name, (f, m) in LEARNT.items()}
    detector = DETECTOR if all(v.detector is not None for v in (*train, *test)) else {}
    locators = {**LOCATORS, **detector, **learnt}  # the learnt ones draw from their own generator, so that the rows
    rng = np.random.default_rng(0)  # with gaze noise stay what they were without it
    train_at = [{name: locate(v) for name, locate in locators.items()} for v in train]
    test_at = [{name: locate(v) for name, locate in locators.items()} for v in test]  # each located once
    train_x = [readouts(v, rng, at) for v, at in zip(train, train_at, strict=True)]
    test_x = [readouts(v, rng, at) for v, at in zip(test, test_at, strict=True)]
    labels = np.array([v.label for v in test])
    toa = np.array([v.toa_s for v in test])
    fps = float(np.median([v.step_fps for v in test]))
    y = np.concatenate([v.phase for v in train])
    rows = []
    for name in train_x[0]:
        clf = HistGradientBoostingClassifier(max_iter=300, learning_rate=0.05, max_leaf_nodes=15, random_state=0)
        clf.fit(np.concatenate([x[name] for x in train_x]), y)
        scores = padded([clf.predict_proba(x[name])[:, 1].astype(np.float32) for x in test_x])
        drive, strict = drive_protocol(scores, labels, toa, fps), strict_protocol(scores, labels, toa, fps)
        rows.append({"read-out": name, "drive_ap": drive.ap, "f_auc": drive.f_auc, "strict_recall": strict.recall,
                     "strict_mtta": strict.mtta})
    in_box = {name: peak_in_box(test, [at[name] for at in test_at]) for name in locators}
    return rows, in_box, *fixations(train, test, train_at, test_at)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bench", type=Path, help="a `drivex synth` benchmark (its training split trains)")
    parser.add_argument("--saliency", type=Path, required=True, help="G's weights (a run's saliency.pt)")
    parser.add_argument("--test-bench", type=Path, default=None,
                        help="score on this benchmark's testing split (default: BENCH's own)")
    parser.add_argument("--threads", type=int, default=1, help="CPU threads of torch and scikit-learn (default 1)")
    parser.add_argument("--cache", type=Path, default=None,
                        help="keep what the clips show in this file and reuse it when the inputs are the same")
    parser.add_argument("--detector", type=Path, default=None,
                        help="also read out at the peak of this hazard detector (train/hazard_detector.py's weights)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    limit_threads(args.threads)  # here too: a cached view skips probe_env, and the fits below use the threads
    key = [str(p.resolve()) for p in (args.bench, args.test_bench or args.bench, args.saliency)]
    train, test = cached(args.cache, ["ceiling, with G's volume", *key], lambda: (
        view_split(args.bench, "training", args.saliency, args.threads),
        view_split(args.test_bench or args.bench, "testing", args.saliency, args.threads)))
    if args.detector:
        add_detector(train, args.bench, "training", args.detector)
        add_detector(test, args.test_bench or args.bench, "testing", args.detector)
    rows, in_box, looks, threshold = ceiling(train, test)
    if args.json:
        print(json.dumps({"readouts": rows, "g_peak_in_hazard_box": in_box["G's peak"],
                          "peak_in_hazard_box": in_box,
                          "fixation_distance_480x640": looks, "detector_threshold": threshold}))
        return
    print("| read-out (with the previous three steps) | drive AP | f-AUC | strict recall | strict mTTA (s) |")
    print("|---|---|---|---|---|")
    for r in rows:
        mtta = "-" if r["strict_mtta"] is None else f"{r['strict_mtta']:.2f}"
        print(f"| {r['read-out']} | {r['drive_ap']:.2f} | {r['f_auc']:.2f} | {r['strict_recall']:.2f} | {mtta} |")
    print()
    for name, share in in_box.items():
        print(f"{name[0].upper()}{name[1:]} is inside the hazard's box on {share:.0%} of the testing steps from its "
              "onset on.")
    print()
    print("| looking at | fixation distance at 480x640 (px) |")
    print("|---|---|")
    for name, px in looks.items():
        print(f"| {name} | {px:.1f} |")
    if threshold is not None:
        print(f"\nThe detector's fitted threshold: {threshold:.2f}.")


if __name__ == "__main__":
    main()
