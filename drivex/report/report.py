"""``report.md`` with metric tables (model beside DRIVE's baselines) and its PNG figures.

Call :func:`write_report` after scoring predictions, e.g. from ``drivex eval`` or after running a
trained agent; ``extra_sections`` and ``faithfulness`` let callers add their own findings.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from drivex.io.atomic import atomic_open, write_json
from drivex.metrics.evaluation import PROTOCOLS, Evaluation
from drivex.metrics.results import EvalResults
from drivex.report import plots
from drivex.report.tables import BASELINE_TITLES, PROTOCOL_TITLES, markdown_table, protocol_rows


@dataclass(frozen=True)
class ExtraSection:
    """A section appended to the report: Markdown ``body`` and PNGs (paths relative to the report)."""

    title: str
    body: str
    images: tuple[str, ...] = ()


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote (absolute paths)."""

    report: Path
    metrics_json: Path
    baselines_json: Path
    figures: dict[str, Path] = field(default_factory=dict)


def write_report(out_dir: str | Path, results: EvalResults, evaluation: Evaluation,
                 extra_sections: Sequence[ExtraSection] = (),
                 faithfulness: plots.FaithfulnessCurves | None = None,
                 title: str = "drivex evaluation", source: str | None = None) -> ReportFiles:
    """Write ``report.md``, ``metrics.json`` (the ``--json`` schema), ``baselines.json`` and PNGs.

    ``results`` are the scored predictions (for the per-clip figures), ``evaluation`` their metrics.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    earlier = (out / "metrics.json").is_file()  # an earlier evaluation written here, which this one replaces
    figures = _draw_figures(out, results, evaluation, faithfulness)
    metrics_json = out / "metrics.json"
    write_json(metrics_json, evaluation.metrics_dict())
    baselines_json = out / "baselines.json"
    write_json(baselines_json, evaluation.baselines_dict())
    text = _markdown(results, evaluation, figures, extra_sections, title, source)
    report = out / "report.md"
    with atomic_open(report, "w", encoding="utf-8") as f:
        f.write(text)
    if earlier:  # its figures that this one does not draw (another protocol, no fixations) would be mistaken for its
        for name in set(_FIGURE_NAMES) - {p.name for p in figures.values()}:
            (out / name).unlink(missing_ok=True)
    return ReportFiles(report, metrics_json, baselines_json, figures)


#: Every figure a report may draw (what an evaluation written over an earlier one removes, if it does not draw it).
_FIGURE_NAMES = (*(f"pr_curve_{p}.png" for p in PROTOCOLS), "tta_recall.png", "score_timelines.png",
                 "fixation_errors.png", "faithfulness.png")


def _draw_figures(out: Path, results: EvalResults, evaluation: Evaluation,
                  faithfulness: plots.FaithfulnessCurves | None) -> dict[str, Path]:
    figures: dict[str, Path] = {}
    for protocol, metrics in evaluation.model.items():
        if not hasattr(metrics, "curve"):  # the strict protocol reads one threshold, it has no PR curve
            continue
        curves = {"model": metrics.curve, **{b: per[protocol].curve for b, per in evaluation.baselines.items()}}
        figures[f"pr_{protocol}"] = plots.plot_pr_curves(
            curves, out / f"pr_curve_{protocol}.png", f"Precision-recall, {protocol} protocol")
        if protocol == "classic":
            figures["tta_recall"] = plots.plot_tta_recall(
                curves, evaluation.fps, out / "tta_recall.png", "Time to accident vs recall, classic protocol")
    names = None if results.vids is None else [_vid_name(v) for v in results.vids]
    figures["timelines"] = plots.plot_score_timelines(results.scores, results.labels, results.toa_s,
                                                      evaluation.fps, out / "score_timelines.png", names=names)
    if results.has_fixations:
        figures["fixation_errors"] = plots.plot_fixation_errors(results.pred_fixations, results.gt_fixations,
                                                                out / "fixation_errors.png")
    if faithfulness is not None:
        figures["faithfulness"] = plots.plot_faithfulness(faithfulness, out / "faithfulness.png")
    return figures


def _vid_name(vid: object) -> str:
    # DRIVE stores vids as numeric rows (accident type, video id, ...); show them as "1/002"-like names.
    try:
        values = [int(v) for v in vid]  # type: ignore[union-attr]
        return "/".join(str(v) for v in values[:2])
    except TypeError:
        return str(vid)
    except ValueError:
        return str(vid)


def _markdown(results: EvalResults, evaluation: Evaluation, figures: dict[str, Path],
              extra_sections: Sequence[ExtraSection], title: str, source: str | None) -> str:
    n_acc = int(results.is_accident.sum())
    lines = [f"# {title}", ""]
    if source:
        lines += [f"Predictions: `{source}`", ""]
    lines += [f"{results.n_clips} clips ({n_acc} with an accident, {results.n_clips - n_acc} without), "
              f"{results.n_steps} steps each at {evaluation.fps:g} steps/s. Baselines as in DRIVE: random "
              "scores (seeded), every step positive, every step negative; each with random fixations.", ""]
    header = ["metric", "model", *(BASELINE_TITLES.get(b, b) for b in evaluation.baselines)]
    for protocol, metrics in evaluation.model.items():
        columns = {"model": metrics.to_dict(),
                   **{b: per[protocol].to_dict() for b, per in evaluation.baselines.items()}}
        lines += [f"## {PROTOCOL_TITLES.get(protocol, protocol)}", "",
                  markdown_table(header, protocol_rows(protocol, columns)), ""]
        lines += _image(figures, f"pr_{protocol}", f"Precision-recall curve ({protocol})")
        if protocol == "classic":
            lines += _image(figures, "tta_recall", "Time to accident versus recall")
    lines += ["## Per-clip scores", ""] + _image(figures, "timelines", "Score timelines")
    if "fixation_errors" in figures:
        lines += ["## Fixations", ""] + _image(figures, "fixation_errors", "Fixation error histogram")
    if "faithfulness" in figures:
        lines += ["## Faithfulness of the attention", "",
                  "Deletion: score as the most-attended pixels are removed first (a faithful map makes it "
                  "fall fast). Insertion: score as they are restored first (it should rise fast).", ""]
        lines += _image(figures, "faithfulness", "Deletion and insertion curves")
    for section in extra_sections:
        lines += [f"## {section.title}", "", section.body, ""]
        lines += [f"![{section.title}]({img})" for img in section.images] + ([""] if section.images else [])
    return "\n".join(lines).rstrip() + "\n"


def _image(figures: dict[str, Path], key: str, alt: str) -> list[str]:
    return [f"![{alt}]({figures[key].name})", ""] if key in figures else []
