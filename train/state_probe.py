"""What each part of the observation is worth, measured with linear probes (the README's ablation table).

    python train/state_probe.py BENCH --saliency RUN/saliency.pt [--test-bench OTHER] [--horizon H]
                                [--model linear|trees] [--variants V,...] [--centre]
                                [--after-contact-weight W] [--negative-weight W] [--committed]
                                [--real VIDEO_OR_DIR ...] [--clip Q] [--cache FILE] [--speed-memory] [--json]

Every step of every clip is observed as the agent would see it when it looks at the centre and has
scored 0 (so the fused map is the bottom-up one and the gaze part is constant: the probe measures what
the *frames* tell through each part). On the training split a logistic regression learns the accident
score (targets and weights as DRIVE's exp_loss: accident steps weighted exp(-max(0, toa - t - 1)), the
others 1) and a ridge regression the next human fixation, each from the step's state and the mean of the
previous three steps' states (a crude memory). They are scored on the testing split (of BENCH, or of
``--test-bench``) with the drive protocol (AP, f-AUC) and the strict protocol (recall), and the fixation
distance at 480x640. ``--horizon H`` trains the score on drivex's horizon labels instead (accident steps
more than H s before the accident are negatives, every step weighted 1: ``aux.horizon_s``), and
``--model trees`` swaps the logistic regression for gradient-boosted trees (a non-linear read-out);
``--after-contact-weight W`` and ``--negative-weight W`` reweigh the steps from contact on and those of
the non-accident clips in the score's fit, and ``--committed`` makes an accident's steps before its
committed phase (the synthetic annotation's ``distinct_frame``) negatives, as a near miss's same steps are. A
probe is not the agent: the numbers say how much of the answer a part makes available, not what RL
makes of it.

``--variants`` names the states to probe (parts joined by ``+``, comma-separated; default the README's
table). ``--centre`` also probes each one *centred per clip*: every step's state less the mean of the
clip's earlier steps (what changed since the clip began; the first step is all zeros), which takes out
what a clip looks like throughout. ``--real VIDEO_OR_DIR ...`` also scores footage known to be benign
(e.g. ``../shared/data/real``) and reports each clip's highest score and how many reach 0.5: whether what
the probe learnt on synthetic clips stays quiet on real ones. Videos are stepped at about 6 per second
and read up to their last decodable step. ``--clip Q`` clips every read-out input to the training inputs'
Q-th and (100 - Q)-th percentiles (what ``drivex state-bounds`` does for an agent), and ``--cache FILE``
keeps the observed states so that other variants or read-outs of the same inputs take seconds.
``--speed-memory`` adds to every read-out input a memory of how the camera slowed (:func:`speed_memory`):
whether a halt came within a step, as a crash's does, or over seconds, as a benign stop's. The
observed state holds every part but ``change`` (which ``--centre`` stands for): ``course`` and ``glance``
can be probed too.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from drivex.attention.motion import FLOW_MODES
from drivex.attention.saliency import build_saliency_model, load_saliency_weights
from drivex.attention.state import ALL_PARTS, StateSpec
from drivex.data.clip import Clip
from drivex.data.datasets import open_dataset
from drivex.env.dashcam import DashcamEnv
from drivex.env.observer import AttentionObserver
from drivex.errors import DrivexError, TruncatedVideoWarning
from drivex.explain.bulk import clip_names, find_videos
from drivex.io.atomic import atomic_path
from drivex.io.video import VideoReader
from drivex.io.video import probe as probe_video
from drivex.metrics.accident import DRIVE_INPUT_HW, drive_protocol, fixation_distance, strict_protocol
from drivex.rewards import check_horizon, step_labels

VARIANTS = ("pooled", "pooled+where", "pooled+motion", "pooled+where+motion", "drivex")
#: What the probe observes: every part that is a function of the step's inputs (``change`` is ``--centre``;
#: ``hazard`` needs a detector, which perception_ceiling.py's ``--detector`` reads out).
OBSERVED = StateSpec("+".join(p for p in ALL_PARTS if p not in ("change", "hazard")))


def limit_threads(threads: int) -> None:
    """``threads`` for torch and for scikit-learn's OpenMP pool (the boosted trees), which otherwise takes every
    core: beside other work its threads spin at barriers while their partner waits for a core (a test of these
    scripts ran 13 times slower beside two others than alone)."""
    import sklearn.ensemble  # noqa: F401  (loads its OpenMP runtime, so that the limit reaches it)
    from threadpoolctl import threadpool_limits  # scikit-learn's own dependency

    torch.set_num_threads(threads)
    threadpool_limits(threads)


def probe_env(bench: Path, split: str, saliency: Path, threads: int, state: str = OBSERVED.name,
              flow: str = "frame") -> tuple[list, AttentionObserver, DashcamEnv]:
    """The split's clips, an observer with G of ``saliency`` (lite), ``state`` and ``flow``, and an environment
    on them."""
    limit_threads(threads)
    model = build_saliency_model("lite")
    load_saliency_weights(model, saliency)
    observer = AttentionObserver(model, model.input_shape, state=state, flow=flow)
    clips = list(open_dataset(bench, split))
    return clips, observer, DashcamEnv(clips, observer)


def benign_clips(paths: list[Path], step_fps: float) -> list[Clip]:
    """Label-0 clips of whole videos (``paths``: files, or folders searched as ``drivex explain`` searches
    them), stepped at about ``step_fps`` steps per second, each up to its last step that decodes."""
    clips = []
    try:
        videos = find_videos(paths)
        for path, name in zip(videos, clip_names(videos), strict=True):  # as explain names them: one per video
            reader = VideoReader(path, interval=max(1, round(probe_video(path).fps / step_fps)), partial_ok=True)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", TruncatedVideoWarning)
                last = max(frame.index for frame in reader)  # stepped frames only: the ones the probe will read
            clips.append(Clip(dataset="video", split="real", clip_id=name, label=0, start=0, end=last,
                              toa_frame=-1, interval=reader.interval, video=reader.info))
    except DrivexError as e:
        raise SystemExit(f"state_probe.py: error: {e}") from None
    return clips


def observe_clips(clips: list, env: DashcamEnv, split: str) -> list:
    """Per clip of ``clips``, through an environment built on them: (states (T, D) of the observer's state,
    label, toa_s, step_fps, next fixation (T, 2), clip id)."""
    out = []
    for k in range(0, len(clips), 5):
        batch = clips[k:k + 5]
        state, _ = env.reset(options={"clips": batch})
        states = [state]
        for _ in range(max(c.num_steps for c in batch) - 1):
            state, *_ = env.step(torch.zeros(len(batch), 3))
            states.append(state)
        seq = torch.stack(states, 1).numpy()
        for b, clip in enumerate(batch):
            fix = env.episode.fixations[b].numpy()
            next_fix = np.concatenate([fix[1:], np.zeros((1, 2), np.float32)])[: clip.num_steps]
            out.append((seq[b, : clip.num_steps], clip.label, clip.toa_s, clip.step_fps, next_fix, clip.clip_id))
        print(f"\r{split}: {min(k + 5, len(clips))}/{len(clips)} clips", end="", file=sys.stderr)
    print(file=sys.stderr)
    return out


def columns(variant: str) -> np.ndarray:
    """Indices of ``variant``'s parts inside the observed state (:data:`OBSERVED`)."""
    layout = OBSERVED.slices()
    return np.concatenate([np.arange(layout[p].start, layout[p].stop) for p in StateSpec(variant).parts])


def centred(states: np.ndarray) -> np.ndarray:
    """(T, D) -> (T, D): each step less the mean of the clip's earlier steps (zeros at the first step)."""
    past = np.cumsum(states, axis=0) - states
    counts = np.arange(len(states)).reshape(-1, 1)
    return np.where(counts > 0, states - past / np.maximum(counts, 1), 0.0).astype(states.dtype)


def with_memory(states: np.ndarray) -> np.ndarray:
    """(T, D) -> (T, 2D): each step beside the mean of its previous three (itself at the start)."""
    past = np.stack([states[max(0, t - 3):t].mean(0) if t else states[0] for t in range(len(states))])
    return np.concatenate([states, past], axis=1)


#: ``--speed-memory``'s decays per step (at 6 steps/s): of the running peak speed, and of the largest drop.
SPEED_DECAYS = (0.9, 0.95)


def speed_memory(states: np.ndarray) -> np.ndarray:
    """A clip's (T, D) observed states -> (T, 5) a memory of how the camera slowed: the flow's speed on the
    bottom row of the ``motion`` grid (the road just ahead), its running peak (decaying by
    :data:`SPEED_DECAYS`), this step's drop as a share of that peak, the largest such drop (decaying), and the
    speed as a share of the peak. A crash halts the car within a step; a benign stop slows it over seconds."""
    m = OBSERVED.slices()["motion"].start + 12  # the speed grid follows the 12 divergence cells
    speed = states[:, m + 8:m + 12].mean(axis=1)
    out = np.zeros((len(speed), 5), np.float32)
    peak = jolt = 0.0
    for t, v in enumerate(speed):
        drop = 0.0 if t == 0 else max(0.0, speed[t - 1] - v) / max(peak, 1e-3)
        peak, jolt = max(v, SPEED_DECAYS[0] * peak), max(drop, SPEED_DECAYS[1] * jolt)
        out[t] = (v, peak, drop, jolt, v / max(peak, 1e-3))
    return out


def features(states: np.ndarray, cols: np.ndarray, centre: bool = False, speed: bool = False) -> np.ndarray:
    """A clip's (T, D) full states -> the probe's (T, 2d) input for the variant's columns (and, with ``speed``,
    :func:`speed_memory`'s five numbers)."""
    x = states[:, cols]
    x = with_memory(centred(x) if centre else x)
    return np.concatenate([x, speed_memory(states)], axis=1) if speed else x


def design(clips: list, cols: np.ndarray, horizon: float | None = None, centre: bool = False,
           after_contact: float = 1.0, negative: float = 1.0,
           onsets: list[float] | None = None, speed: bool = False) -> tuple[np.ndarray, ...]:
    x = np.concatenate([features(c[0], cols, centre, speed) for c in clips])
    y = np.concatenate([np.full(len(c[0]), c[1]) for c in clips])
    t = np.concatenate([np.arange(len(c[0])) / c[3] for c in clips])
    toa = np.concatenate([np.full(len(c[0]), c[2]) for c in clips])
    fix = np.concatenate([c[4] for c in clips])
    accident_clip = y > 0  # the clip's label; the horizon and committed labels relabel y per step
    if horizon is None:  # DRIVE's exp_loss
        weight = np.where(accident_clip, np.exp(-np.maximum(0.0, toa - t - 1.0)), 1.0)
    else:  # drivex's horizon labels
        weight = np.ones(len(y))
    committed = None if onsets is None else torch.from_numpy(
        np.concatenate([np.full(len(c[0]), o) for c, o in zip(clips, onsets, strict=True)]))
    y = step_labels(torch.from_numpy(t), torch.from_numpy(toa), torch.from_numpy(y), horizon, committed).numpy()
    weight = weight * np.where(accident_clip, 1.0, negative) * np.where(accident_clip & (t >= toa), after_contact, 1.0)
    return x, y.astype(int), weight, fix


def score_model(kind: str):
    """The score read-out and the name of its sample-weight argument in ``fit``."""
    from sklearn.ensemble import HistGradientBoostingClassifier
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    if kind == "trees":
        return HistGradientBoostingClassifier(max_iter=200, learning_rate=0.05, max_leaf_nodes=15,
                                              random_state=0), "sample_weight"
    return make_pipeline(StandardScaler(), LogisticRegression(C=0.1, max_iter=2000)), \
        "logisticregression__sample_weight"


def padded(per_clip: list[np.ndarray], fill: float | None = None) -> np.ndarray:
    """Per-clip sequences of different lengths (each (T_i, ...)) -> one (N, T_max, ...) array, each clip
    padded with its last value (as the evaluation rollout pads scores and predicted fixations) or with
    ``fill`` (0 for true fixations: no fixation, not scored)."""
    t_max = max(len(x) for x in per_clip)
    def pad(x: np.ndarray) -> np.ndarray:
        tail = np.repeat(x[-1:], t_max - len(x), axis=0)
        return np.concatenate([x, tail if fill is None else np.full_like(tail, fill)])
    return np.stack([pad(x) for x in per_clip])


def probe(train: list, test: list, variant: str, input_hw: np.ndarray, horizon: float | None = None,
          model: str = "linear", centre: bool = False, real: list | None = None,
          clip: float | None = None, weights: tuple[float, float] = (1.0, 1.0),
          onsets: list[float] | None = None, speed: bool = False) -> dict:
    from sklearn.linear_model import Ridge
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    cols = columns(variant)
    x, y, w, fix = design(train, cols, horizon, centre, *weights, onsets=onsets, speed=speed)
    clf, weight_arg = score_model(model)
    clf.fit(x, y, **{weight_arg: w})
    seen = fix[:, 0] > 0
    reg = make_pipeline(StandardScaler(), Ridge(alpha=10.0)).fit(x[seen], fix[seen])
    if clip is None:
        def bounded(xi: np.ndarray) -> np.ndarray:
            return xi
    else:
        lo, hi = np.percentile(x, clip, axis=0), np.percentile(x, 100.0 - clip, axis=0)
        def bounded(xi: np.ndarray) -> np.ndarray:
            return np.clip(xi, lo, hi)
    h, w_in = input_hw
    inputs = [bounded(features(c[0], cols, centre, speed)) for c in test]
    scores = padded([clf.predict_proba(xi)[:, 1].astype(np.float32) for xi in inputs])
    pred_fix = padded([reg.predict(xi) * [w_in, h] for xi in inputs])
    gt_fix = padded([c[4] * [w_in, h] for c in test], fill=0.0)
    labels = np.array([c[1] for c in test])
    toa = np.array([c[2] for c in test])
    fps = float(np.median([c[3] for c in test]))
    drive = drive_protocol(scores, labels, toa, fps)
    scale = (DRIVE_INPUT_HW[1] / w_in, DRIVE_INPUT_HW[0] / h)
    row = {"state": variant, "centred": centre, "speed_memory": speed, "clip": clip,
           "dim": int(len(cols)) + (5 if speed else 0), "drive_ap": drive.ap,
           "f_auc": drive.f_auc, "recall_at_05": drive.recall_at_05, "mtta_at_05": drive.mtta_at_05,
           "strict_recall": strict_protocol(scores, labels, toa, fps).recall,
           "fixation_distance_480x640": fixation_distance(pred_fix, gt_fix, scale)}
    if real is not None:
        row["real_max"] = {c[5]: float(clf.predict_proba(bounded(features(c[0], cols, centre, speed)))[:, 1].max())
                           for c in real}
    return row


def cached(path: Path | None, key: list[str], compute: Callable[[], Any]) -> Any:
    """``compute()``, or what ``path`` holds if it was saved for the same ``key``; saved there when given."""
    held = torch.load(path, weights_only=False) if path and path.exists() else None
    if isinstance(held, dict) and held.get("key") == key:
        return held["value"]
    value = compute()
    if path:
        with atomic_path(path) as tmp:
            torch.save({"key": key, "value": value}, tmp)
    return value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bench", type=Path)
    parser.add_argument("--saliency", type=Path, required=True, help="G's weights (a run's saliency.pt)")
    parser.add_argument("--test-bench", type=Path, default=None,
                        help="score on this benchmark's testing split (default: BENCH's own)")
    parser.add_argument("--horizon", type=float, default=None,
                        help="train the score on horizon labels of H seconds (default: DRIVE's exp_loss)")
    parser.add_argument("--model", choices=("linear", "trees"), default="linear",
                        help="score read-out: logistic regression or gradient-boosted trees")
    parser.add_argument("--variants", default=",".join(VARIANTS),
                        help="states to probe, comma-separated (parts joined by '+'; default: the README's table)")
    parser.add_argument("--centre", action="store_true",
                        help="also probe each state centred per clip (each step less the mean of the earlier ones)")
    parser.add_argument("--real", type=Path, nargs="+", default=None, metavar="VIDEO_OR_DIR",
                        help="benign footage to score: each clip's highest score (a quiet probe stays below 0.5)")
    parser.add_argument("--clip", type=float, default=None, metavar="Q",
                        help="clip every input of the read-outs to the training inputs' Q and 100-Q percentiles "
                             "(no extrapolation beyond what training showed)")
    parser.add_argument("--flow", choices=FLOW_MODES, default="frame",
                        help="optical flow over the whole letterboxed frame (default, as the recipes) or inside "
                             "the bars only")
    parser.add_argument("--cache", type=Path, default=None,
                        help="keep the observed states in this file and reuse them when the inputs are the same")
    parser.add_argument("--after-contact-weight", type=float, default=1.0, metavar="W",
                        help="weight of the accident clips' steps from contact on in the score's fit (0 leaves "
                             "them out; DRIVE's loss: 1)")
    parser.add_argument("--negative-weight", type=float, default=1.0, metavar="W",
                        help="weight of every step of the non-accident clips in the score's fit (default 1)")
    parser.add_argument("--committed", action="store_true",
                        help="train the score positive only from each accident's committed phase on (the synthetic "
                             "annotation's distinct_frame): the manoeuvre accidents share with near misses is a "
                             "negative in both")
    parser.add_argument("--speed-memory", action="store_true",
                        help="add a memory of how the camera slowed to every read-out input (speed_memory: whether "
                             "a halt was abrupt, as a crash's, or gradual, as a benign stop's)")
    parser.add_argument("--threads", type=int, default=1, help="CPU threads of torch and scikit-learn (default 1)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    try:
        check_horizon(args.horizon)
    except ValueError as e:
        parser.error(f"--horizon: {e}")
    for name in ("after_contact_weight", "negative_weight"):
        if not getattr(args, name) >= 0:
            parser.error(f"--{name.replace('_', '-')} must be >= 0")
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    try:
        for v in variants:
            if not set(StateSpec(v).parts) <= set(OBSERVED.parts):
                raise ValueError(f"{v!r}: the probe observes {', '.join(OBSERVED.parts)} (centre them with "
                                 "--centre instead of naming change)")
    except ValueError as e:
        parser.error(f"--variants: {e}")
    train_clips, observer, train_env = probe_env(args.bench, "training", args.saliency, args.threads,
                                                 flow=args.flow)
    real_clips = benign_clips(args.real, float(np.median([c.step_fps for c in train_clips]))) if args.real else None
    test_clips = list(open_dataset(args.test_bench or args.bench, "testing"))
    key = [args.flow, *(str(p.resolve()) for p in (args.bench, args.test_bench or args.bench, args.saliency,
                                                   *(args.real or [])))]

    def observe():
        return (observe_clips(train_clips, train_env, "training"),
                observe_clips(test_clips, DashcamEnv(test_clips, observer), "testing"),
                None if real_clips is None else observe_clips(real_clips, DashcamEnv(real_clips, observer), "real"))

    train, test, real = cached(args.cache, [OBSERVED.name, *key], observe)
    input_hw = np.asarray(observer.input_shape)
    weights = (args.after_contact_weight, args.negative_weight)
    onsets = [c.committed_s for c in train_clips] if args.committed else None
    rows = [probe(train, test, v, input_hw, args.horizon, args.model, centre, real, args.clip, weights, onsets,
                  args.speed_memory)
            for v in variants for centre in ((False, True) if args.centre else (False,))]
    if args.json:
        print(json.dumps(rows))
        return
    extra = " | real clips: highest scores (>= 0.5) |" if real is not None else " |"
    print("| state | size | drive AP | f-AUC | strict recall | fixation at 480x640 (px)" + extra)
    print("|---|---|---|---|---|---|" + ("---|" if real is not None else ""))
    for r in rows:
        name = (f"`{r['state']}`" + (", centred" if r["centred"] else "")
                + (", speed memory" if r["speed_memory"] else ""))
        line = (f"| {name} | {r['dim']} | {r['drive_ap']:.2f} | {r['f_auc']:.2f} | {r['strict_recall']:.2f} "
                f"| {r['fixation_distance_480x640']:.1f} |")
        if real is not None:
            peaks = list(r["real_max"].values())
            line += f" {min(peaks):.2f}-{max(peaks):.2f} ({sum(p >= 0.5 for p in peaks)} of {len(peaks)}) |"
        print(line)


if __name__ == "__main__":
    main()
