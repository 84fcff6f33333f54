"""Evaluating a trained run on a dataset split: predictions, metrics, report."""

from __future__ import annotations

import dataclasses
import json
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivex.data.clip import Clip, check_hazard_boxes
from drivex.data.datasets import detect_kind, open_dataset
from drivex.errors import DrivexError
from drivex.explain.records import require_fit
from drivex.io.atomic import write_json
from drivex.metrics.accident import KIND_NAMES, NEGATIVE_KINDS, negative_alarms
from drivex.metrics.baselines import DEFAULT_SEED
from drivex.metrics.evaluation import PROTOCOLS, Evaluation, evaluate
from drivex.metrics.oracle import PHASES, clip_phases, phase_peaks
from drivex.metrics.results import EvalResults, save_results
from drivex.report.report import ExtraSection, ReportFiles, write_report
from drivex.runs import load_ensemble, shared_crop
from drivex.training.agent import make_env
from drivex.training.rollout import ensemble_predictions, predict

SOURCE = "source.json"
"""What an evaluation folder was made from: ``{"data", "split", "runs"}``."""


@dataclass
class RunEvaluation:
    results: EvalResults
    evaluation: Evaluation
    hazard_attention: float | None
    report: ReportFiles


def hazard_section(ratio: float | None) -> ExtraSection:
    """Report section on attention on the hazard (synthetic benchmark only)."""
    if ratio is None:
        body = "No hazard boxes in this dataset (attention on the hazard needs drivex's synthetic benchmark)."
    else:
        body = (f"Share of fused attention inside the hazard box divided by the box's share of the frame, "
                f"mean over steps where the hazard is visible: **{ratio:.2f}x chance** (1 = chance).")
    return ExtraSection("Attention on the hazard", body)


def clip_kind(clip: Clip) -> str | None:
    """"accident", or for a harmless clip of drivex's synthetic benchmark "plain", "stop" (a plain drive
    that brakes hard) or "near_miss"; None for a harmless clip whose annotation does not say."""
    if clip.label == 1:
        return "accident"
    ann = clip.annotation
    if ann is None or "near_miss" not in ann:
        return None
    return "near_miss" if ann["near_miss"] else "stop" if ann.get("ego_stop") else "plain"


def synthetic_figures(scores: np.ndarray, clips: list[Clip]) -> dict[str, dict[str, float | int]]:
    """What the synthetic annotations let drivex measure beyond the protocols: ``negatives`` (false alarms
    by kind of harmless clip) where harmless clips say their kind, and ``phases`` (where the scores peak)
    where every clip has the oracle's phases."""
    kinds = [clip_kind(c) for c in clips]
    out: dict[str, dict[str, float | int]] = {}
    if any(k in NEGATIVE_KINDS for k in kinds):
        out["negatives"] = negative_alarms(scores, [k if k in NEGATIVE_KINDS else None for k in kinds])
    if all(kinds) and all("distinct_frame" in (c.annotation or {}) for c in clips):
        out["phases"] = phase_peaks(scores, [clip_phases(c) for c in clips], kinds)
    return out


def negatives_section(negatives: Mapping[str, float | int]) -> ExtraSection:
    """Report section on false alarms per kind of harmless clip."""
    names = {"plain": "plain drives (no hazard)", "stop": "plain drives that brake hard (no hazard)",
             "near_miss": "near misses (a manoeuvre that aborts)"}
    rows = [f"| {names[k]} | {negatives[k + '_clips']} | {negatives[k + '_alarms']} "
            f"({negatives[k + '_share']:.0%}) | {negatives[k + '_max']:.3f} |"
            for k in NEGATIVE_KINDS if f"{k}_clips" in negatives]
    body = "\n".join([f"Harmless clips whose score ever reaches {negatives['threshold']:g}:", "",
                      "| kind | clips | alarm | highest score |", "|---|---:|---:|---:|", *rows])
    return ExtraSection("False alarms by kind of harmless clip", body)


def phases_section(phases: Mapping[str, float]) -> ExtraSection:
    """Report section: the mean peak score of each kind of clip in each phase of `drivex oracle`."""
    rows = [f"| {name} | " + " | ".join(f"{phases[f'{kind}_{p}']:.2f}" if f"{kind}_{p}" in phases else ""
                                        for p in PHASES) + " |"
            for kind, name in KIND_NAMES.items() if any(key.startswith(kind + "_") for key in phases)]
    body = "\n".join([
        "Mean over clips of the highest score in each phase (`drivex oracle`'s phases: quiet, a manoeuvre "
        "accidents and near misses share, an accident that can no longer be avoided, contact on, a near "
        "miss after it turned away). An agent that anticipates peaks higher while committed than any near "
        "miss does; one that reacts to what is close peaks at contact and as near misses pass.", "",
        "| clips | " + " | ".join(PHASES) + " |", "|---|" + "---:|" * len(PHASES), *rows])
    return ExtraSection("Scores by phase", body)


def _step_rate_interval(agent, clip) -> int | None:
    """The frame interval that keeps ``agent``'s trained step rate on ``clip``'s video, where it differs from
    the one the dataset was opened with (None: it does not, or the run does not record its step rate)."""
    from drivex.explain.runner import default_interval

    if "step_fps" not in agent.meta:
        return None
    kept = default_interval(agent, clip.fps)
    return kept if kept != clip.interval else None


def default_out(agent, members: int, data: str | Path, split: str, fit: str = "crop", mirror: bool = False) -> Path:
    """Where an evaluation goes without ``--out``: ``RUN/eval_<split>`` on the data the run was trained on
    (or where the run does not say, as an imported DRIVE run, or its data has moved),
    ``RUN/eval_<data>_<split>`` on any other (so that one run scored on two benchmarks keeps both; a
    benchmark of the same folder name as one already there gets ``eval_<data>-2_<split>``), with
    ``_ensemble<N>`` for an ensemble, and for one run the name of any other checkpoint than ``agent_best.pt``
    (``_last``, ``_epoch3``), and ``_pad`` and ``_mirror`` for those ways of playing the clips, so that no
    evaluation of the run replaces another of other weights or another way (an ensemble's folder is named by
    its size alone: give --out to keep two of one size apart). The bundled model has none: its folder is part
    of drivex."""
    from drivex.explain.runner import refuse_bundled
    from drivex.runs import trained_on_other_data

    refuse_bundled(agent.path, "writing the evaluation into it", "give --out DIR")
    own = trained_on_other_data(agent.meta, data) is None  # or a run that does not say (imported), or data moved
    data = Path(data).resolve()
    stem = "eval" if own else f"eval_{data.name}"
    ending = f"_{split}" if members == 1 else f"_{split}_ensemble{members}"
    weights = Path(agent.checkpoint).stem
    if members == 1 and weights != "agent_best":
        ending += "_" + weights.removeprefix("agent_")
    ending += ("_pad" if fit == "pad" else "") + ("_mirror" if mirror else "")
    out, k = agent.path / f"{stem}{ending}", 1
    while evaluated_data(out) not in (None, str(data)):  # another benchmark of the same folder name
        k += 1
        out = agent.path / f"{stem}-{k}{ending}"
    return out


def evaluated_data(folder: Path) -> str | None:
    """The data root an evaluation folder says it was made from (its ``source.json``), or None."""
    try:
        return str(json.loads((folder / SOURCE).read_text(encoding="utf-8"))["data"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def evaluate_run(run: str | Path | Sequence[str | Path], data: str | Path, split: str = "testing",
                 out: str | Path | None = None, progress: bool = True, extra_sections: tuple[ExtraSection, ...] = (),
                 faithfulness_clips: int = 0, precision: str | None = None,
                 protocols: Sequence[str] = tuple(PROTOCOLS), seed: int = DEFAULT_SEED,
                 fit: str = "crop", mirror: bool = False) -> RunEvaluation:
    """Run ``run`` deterministically over ``data``'s ``split``; write results.npz, metrics.json, report.md.

    ``run`` may be several runs: an ensemble (:func:`~drivex.training.rollout.ensemble_predictions`), each
    member playing every clip on its own, scored by the mean of their scores and fixations. Without ``out``
    the report goes to :func:`default_out`'s folder (the first run's, for an ensemble). With
    ``faithfulness_clips`` > 0 (one run only) the report also gets deletion / insertion curves on that many
    accident clips (:mod:`drivex.explain.faithfulness`). ``precision`` is G's (None: each run's own);
    ``protocols`` are the protocols to score, ``seed`` the random baseline's. ``fit`` (``crop`` or ``pad``)
    says how clips of another aspect ratio than a run's training footage are fitted into its input, as
    for `drivex explain` (clips of the training aspect are never cut). ``mirror`` plays every clip flipped
    left-right (:meth:`~drivex.data.clip.Clip.mirror`: frames, attention maps, fixations and hazard boxes), as
    `drivex explain --mirror` shows footage.
    """
    runs = [run] if isinstance(run, (str, Path)) else list(run)
    if not runs:
        raise DrivexError("no run to evaluate")
    if faithfulness_clips and len(runs) > 1:
        raise DrivexError("--faithfulness explains one run's attention: give a single RUN")
    agents = load_ensemble(runs, precision=precision)
    agent = agents[0]
    out = Path(out) if out is not None else default_out(agent, len(agents), data, split, fit, mirror)
    clips = list(open_dataset(data, split, interval=agent.recipe.env.interval))
    if not clips:
        raise DrivexError(f"{data}/{split}: no clips")
    kept = _step_rate_interval(agent, clips[0])
    if kept is not None:  # videos at another frame rate than the run's: step as `drivex explain` does
        warnings.warn(f"{data}: {clips[0].fps:g} fps video, and {Path(agent.path).name} was trained at "
                      f"{agent.step_fps:g} steps/s: it steps every {kept} frames here ({clips[0].fps / kept:.3g} "
                      f"steps/s), as `drivex explain` does, not every {clips[0].interval}", stacklevel=2)
        clips = list(open_dataset(data, split, interval=kept))
    if not any(c.label == 1 for c in clips):
        raise DrivexError(f"{data}/{split}: no accident clip, so AP and TTA are undefined")
    check_hazard_boxes(clips)  # a synthetic annotation whose boxes do not cover its clip fails before the rollout
    if mirror:
        clips = [c.mirror() for c in clips]
    has_fix = detect_kind(data) == "dada"
    require_fit(fit)
    if fit == "crop":
        width, height = clips[0].video_size
        shared_crop(agents, height, width, f"{data}'s clips")
    members = []
    for k, member in enumerate(agents):
        env = make_env(member.recipe, clips, member.observer, None, has_fix,
                       aspect_hw=member.image_hw if fit == "crop" else None)
        members.append(predict(env, member.learner, clips, member.recipe.env.batch_size, progress=progress,
                               label="evaluating" if len(agents) == 1 else f"member {k + 1}/{len(agents)}"))
    pred = members[0] if len(members) == 1 else ensemble_predictions(members)
    out.mkdir(parents=True, exist_ok=True)
    save_results(out / "results.npz", pred.results)
    write_json(out / SOURCE, {"data": str(Path(data).resolve()), "split": split,
                              "runs": [str(Path(m.checkpoint).resolve()) for m in agents], "fit": fit,
                              "mirror": mirror})
    evaluation = evaluate(pred.results, pred.step_fps, protocols, seed=seed)
    extra = synthetic_figures(pred.results.scores, clips)
    if pred.hazard_ratio is not None:
        extra["attention"] = {"hazard_ratio": pred.hazard_ratio}
    if len(agents) > 1:
        extra["ensemble"] = {"members": len(agents)}
    evaluation = dataclasses.replace(evaluation, extra=extra)
    sections = (hazard_section(pred.hazard_ratio),
                *([negatives_section(extra["negatives"])] if "negatives" in extra else []),
                *([phases_section(extra["phases"])] if "phases" in extra else []), *extra_sections)
    faithfulness = None
    if faithfulness_clips:
        from drivex.explain.faithfulness import faithfulness_curves, select_clips

        faithfulness = faithfulness_curves(agent, select_clips(clips, faithfulness_clips), progress=progress).curves()
    name = agent.path.name if len(agents) == 1 else f"ensemble of {', '.join(m.path.name for m in agents)}"
    source = agent.checkpoint if len(agents) == 1 else ", ".join(str(m.checkpoint) for m in agents)
    report = write_report(out, pred.results, evaluation, extra_sections=sections, faithfulness=faithfulness,
                          title=f"drivex evaluation: {name} on {Path(data).name}/{split}",
                          source=f"{source} on {data} ({split}, {len(clips)} clips{', mirrored' if mirror else ''})")
    return RunEvaluation(pred.results, evaluation, pred.hazard_ratio, report)
