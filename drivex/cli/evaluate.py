"""``drivex eval``, ``drivex eval-saliency`` and ``drivex compare``: metrics from saved outputs.

``eval`` scores a DRIVE-layout ``results.npz`` (made by DRIVE's code or by drivex), or runs a trained
RUN over a dataset split first, with the ``drive``, ``classic`` and ``strict`` protocols (README, Evaluation) and
DRIVE's baselines beside.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import click
import numpy as np

from drivex.cli.types import SEED, FiniteFloat
from drivex.errors import DataError, DrivexError
from drivex.explain.records import FITS
from drivex.precision import PRECISIONS

if TYPE_CHECKING:
    from drivex.metrics.evaluation import Evaluation

PROTOCOL_CHOICES = ("drive", "classic", "strict", "all")  # PROTOCOLS and all, kept literal for start-up


@click.command("eval")
@click.argument("runs", nargs=-1, type=click.Path(path_type=Path))
@click.option("--data", "data", type=click.Path(path_type=Path), default=None,
              help="With RUN: the dataset root to evaluate on.")
@click.option("--split", default="testing", show_default=True, help="With RUN: the split to evaluate.")
@click.option("--results", "results_path", type=click.Path(path_type=Path), default=None,
              help="Saved predictions in DRIVE's results.npz layout (pred_scores, gt_labels, toas, ...).")
@click.option("--fps", type=FiniteFloat(min=0, min_open=True), default=None,
              help="With --results: agent steps per second of the saved scores (DRIVE on DADA: 30 / 5 = 6).")
@click.option("--protocol", type=click.Choice(PROTOCOL_CHOICES), default="all", show_default=True,
              help="Which evaluation protocol(s) to compute (the README's Evaluation section defines each).")
@click.option("--json", "as_json", is_flag=True,
              help="Print the metrics as one JSON object on stdout, metrics.json's schema: each protocol's "
                   "{metric: value}, and for a RUN on drivex's synthetic benchmark also negatives, phases and "
                   "attention (progress still goes to stderr).")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default=None,
              help="Write metrics.json, baselines.json, report.md and PNG figures into this folder, replacing an "
                   "earlier evaluation there (with RUN also results.npz; a run's own folder is refused). Default "
                   "RUN/eval_<split> on the run's own training data or where the run does not say, "
                   "RUN/eval_<data>_<split> on other data, ending in _last or _epochN for another checkpoint than "
                   "agent_best.pt (one run) and in _pad / _mirror with --fit pad / --mirror; the bundled model needs "
                   "--out.")
@click.option("--seed", type=SEED, default=123, show_default=True, help="Seed of the random baseline.")
@click.option("--faithfulness", "faithfulness_clips", type=click.IntRange(min=0), default=0, show_default=True,
              help="With RUN: add deletion/insertion curves of the attention on this many accident clips to the "
                   "report (about a minute per clip on CPU with the lite model).")
@click.option("--precision", type=click.Choice(PRECISIONS), default=None,
              help="What the saliency model runs in (auto, fp32, bf16, fp16); default: the run's train.precision.")
@click.option("--fit", type=click.Choice(FITS), default="crop", show_default=True,
              help="With RUN: how clips of another aspect ratio than the run's training footage are fitted into "
                   "the model, as for `drivex explain`: crop cuts them, centred, to the training aspect (fixations "
                   "and hazard boxes move with the cut), pad letterboxes the whole frame. Clips of the training "
                   "aspect are never cut; --faithfulness always letterboxes.")
@click.option("--mirror", is_flag=True,
              help="With RUN: play every clip flipped left-right (frames, maps, fixations and hazard boxes), as "
                   "`drivex explain --mirror` shows footage: a benchmark of left-hand traffic for a run trained on "
                   "right-hand traffic, or how a run does with the traffic on the other side.")
@click.option("--quiet", is_flag=True, help="No progress bar (it goes to stderr, also with --json).")
def eval_cmd(runs: tuple[Path, ...], data: Path | None, split: str, results_path: Path | None, fps: float | None,
             protocol: str, as_json: bool, out_dir: Path | None, seed: int, faithfulness_clips: int,
             precision: str | None, fit: str, mirror: bool, quiet: bool) -> None:
    """Evaluate saved predictions, or a trained RUN on a dataset split, with the drive, classic and strict protocols.

    \b
    drivex eval RUN --data ROOT [--split testing] [--out DIR]
    drivex eval RUN RUN2 RUN3 --data ROOT     # an ensemble: the mean of the runs' scores
    drivex eval --results results.npz --fps 6 [--protocol drive|classic|strict|all] [--json]

    Metrics: mTTA@0.5, AP, precision/recall@0.5, v-AUC, f-AUC, fixation distance (drive protocol, as
    DRIVE's test script); AP, mTTA, TTA@R80 (classic protocol, as DSA/UString); recall and mTTA where at
    most 10 % of the harmless clips alarm (strict protocol, drivex's); baselines beside. On drivex's
    synthetic benchmark a RUN also gets attention on the hazard, false alarms by kind of harmless clip
    (plain drives, near misses) and its mean peak score in each of `drivex oracle`'s phases.

    Several RUNs are scored as an ensemble: each plays every clip on its own (its own fixations and
    top-down maps) and the ensemble's score and fixation at each step are the mean of theirs (the runs
    must share the frame interval and model input; the report goes to the first run's
    eval_<split>_ensemble<N>, or eval_<data>_<split>_ensemble<N> on other data, unless --out says).
    """
    from drivex.io.writable import require_no_foreign_files, require_output_folder
    from drivex.metrics.evaluation import evaluate, resolve_protocols
    from drivex.metrics.results import load_results

    if out_dir is not None:
        require_output_folder(out_dir)
        require_no_foreign_files(out_dir, ("report.md", "baselines.json"), "metrics.json", "an evaluation")
        if (out_dir / "recipe.yaml").is_file() or any(out_dir.glob("agent_*.pt")):
            raise DrivexError(f"{out_dir}: is a run's folder; give the evaluation a folder of its own (without --out "
                              "it goes to RUN/eval_<split>)")
    if runs:
        if results_path is not None:
            raise DrivexError("give either RUN (with --data) or --results, not both")
        if data is None:
            raise DrivexError("RUN needs --data ROOT (the dataset to evaluate on)")
        if fps is not None:
            raise click.UsageError("--fps goes with --results: a RUN is scored at the step rate its clips play at")
        from drivex.run_eval import evaluate_run

        done = evaluate_run(list(runs), data, split, out_dir, progress=not quiet,
                            faithfulness_clips=faithfulness_clips, precision=precision,
                            protocols=resolve_protocols(protocol), seed=seed, fit=fit, mirror=mirror)
        if as_json:
            click.echo(json.dumps(done.evaluation.metrics_dict()))
            return
        click.echo(_text_report(done.evaluation, done.results.n_clips, int(done.results.is_accident.sum())))
        if done.hazard_attention is not None:
            click.echo(f"\nattention on the hazard: {done.hazard_attention:.2f}x chance")
        negatives = done.evaluation.extra.get("negatives")
        if negatives:
            from drivex.metrics.accident import KIND_NAMES, NEGATIVE_KINDS

            kinds = [f"{negatives[k + '_alarms']} of {negatives[k + '_clips']} {KIND_NAMES[k]}"
                     for k in NEGATIVE_KINDS if k + "_clips" in negatives]
            click.echo(f"harmless clips that alarm (>= {negatives['threshold']:g}): {', '.join(kinds)}")
        click.echo(f"\nwrote {done.report.report} (+ results.npz, metrics.json, {len(done.report.figures)} figures)")
        return
    if results_path is None:
        raise DrivexError("give a RUN (with --data ROOT) or --results FILE.npz")
    given = [name for name, value in (("--data", data), ("--split", None if split == "testing" else split),
                                      ("--faithfulness", faithfulness_clips or None), ("--precision", precision),
                                      ("--fit", None if fit == "crop" else fit), ("--mirror", mirror or None))
             if value is not None]
    if given:
        raise click.UsageError(f"{' and '.join(given)} {'goes' if len(given) == 1 else 'go'} with a RUN: --results "
                               "scores saved predictions as they are")
    if fps is None:
        raise DrivexError("--results needs --fps (agent steps per second of the saved scores)")
    if not fps > 0:
        raise DrivexError(f"--fps must be positive, got {fps:g}")
    if out_dir is not None:
        _refuse_a_runs_evaluation(out_dir, results_path)
    results = load_results(results_path)
    try:
        evaluation = evaluate(results, fps, resolve_protocols(protocol), seed=seed)
    except DataError as e:  # what the scores and toas cannot give (a toa past the last step) is the file's fault
        if e.path is not None:
            raise
        raise DataError(str(e), results_path) from None
    if out_dir is not None:
        from drivex.report.report import write_report

        files = write_report(out_dir, results, evaluation, source=str(results_path))
    if as_json:
        click.echo(json.dumps(evaluation.metrics_dict()))
    else:
        click.echo(_text_report(evaluation, results.n_clips, int(results.is_accident.sum())))
        if out_dir is not None:
            click.echo(f"\nwrote {files.report} (+ metrics.json, {len(files.figures)} figures)")


def _refuse_a_runs_evaluation(out_dir: Path, results_path: Path) -> None:
    """``--results --out`` into a run's evaluation (its source.json and results.npz say what was evaluated) would
    leave them beside metrics of other scores; only its own results.npz may be scored into it again."""
    from drivex.run_eval import SOURCE

    own = out_dir / "results.npz"
    if (out_dir / SOURCE).is_file() and not (own.is_file() and own.resolve() == results_path.resolve()):
        raise DrivexError(f"{out_dir}: holds a run's evaluation ({SOURCE}, results.npz); --results would leave them "
                          "beside the metrics of other scores: give another folder")


def _text_report(evaluation: Evaluation, n_clips: int, n_accident: int) -> str:
    from drivex.report.tables import BASELINE_TITLES, PROTOCOL_TITLES, protocol_rows, text_table

    parts = [f"{n_clips} clips ({n_accident} with an accident) at {evaluation.fps:g} steps/s"]
    header = ["metric", "model", *(BASELINE_TITLES.get(b, b) for b in evaluation.baselines)]
    for protocol, metrics in evaluation.model.items():
        columns = {"model": metrics.to_dict(),
                   **{b: per[protocol].to_dict() for b, per in evaluation.baselines.items()}}
        parts += ["", PROTOCOL_TITLES[protocol], text_table(header, protocol_rows(protocol, columns))]
    return "\n".join(parts)


# ------------------------------------------------------------------------------------ eval-saliency ---


@click.command("eval-saliency")
@click.option("--pred", "pred_path", type=click.Path(path_type=Path), required=True,
              help="Predicted maps: an .npz holding one (N, H, W) array (any key).")
@click.option("--gt", "gt_path", type=click.Path(path_type=Path), required=True,
              help="Ground-truth attention maps: an .npz holding one (N, H, W) array.")
@click.option("--fixations", "fix_path", type=click.Path(path_type=Path), default=None,
              help="An .npz with 'fixations' (N, K, 2) (x, y) gt-map pixels; rows with a negative value are "
                   "padding. Needed for NSS.")
@click.option("--json", "as_json", is_flag=True, help='Print {"sim", "cc", "kld", "nss", "n"} as JSON.')
def eval_saliency(pred_path: Path, gt_path: Path, fix_path: Path | None, as_json: bool) -> None:
    """SIM, CC, KLD (and NSS) of predicted maps against ground truth, averaged over maps.

    A prediction of another size than its ground truth is resized (bilinear) to the ground-truth size.
    """
    from drivex.metrics.saliency import saliency_scores

    preds = _load_maps(pred_path)
    gts = _load_maps(gt_path)
    if len(preds) != len(gts):
        raise DataError(f"{len(preds)} predicted maps but {len(gts)} ground-truth maps in {gt_path}", pred_path)
    negative = _negative_maps(gts)
    if len(negative):  # attention is a density: SIM, KLD and the blank check below read it as one
        raise DataError(f"{len(negative)} ground-truth map(s) have negative values, the first at index "
                        f"{int(negative[0])}; a saliency map is 0 or more everywhere", gt_path)
    negative = _negative_maps(preds)
    if len(negative):  # CC and NSS read any real map (log-densities, z-scores); SIM and KLD only densities
        warnings.warn(f"{pred_path}: {len(negative)} predicted map(s) have negative values (the first at index "
                      f"{int(negative[0])}): CC and NSS score them as they are, SIM and KLD read maps of 0 or "
                      "more", stacklevel=1)
    blank = _blank_maps(gts)
    if len(blank):  # a map with no attention: SIM, CC and KLD against it mean nothing
        raise DataError(f"{len(blank)} ground-truth map(s) hold no attention (all zero), the first at index "
                        f"{int(blank[0])}; leave such frames out", gt_path)
    empty = _blank_maps(preds)
    if len(empty):  # scored as a uniform map would be (the metrics' normalisation): said, not refused
        warnings.warn(f"{pred_path}: {len(empty)} predicted map(s) are all zero (the first at index "
                      f"{int(empty[0])}); they are scored as a uniform map", stacklevel=1)
    fixations = _load_fixations(fix_path, len(gts)) if fix_path is not None else None
    try:
        scores = saliency_scores(preds, gts, fixations)
    except ValueError as e:  # a fixation outside the map, raised with a user-facing message
        raise DataError(str(e), fix_path) from None
    if as_json:
        click.echo(json.dumps(scores.to_dict()))
        return
    if scores.nss is None or not np.isfinite(scores.nss):
        nss = "n/a (no --fixations)" if fixations is None else "n/a (no fixation in --fixations: every row is padding)"
    else:
        nss = f"{scores.nss:.4f}"
    click.echo(f"{scores.n} maps: SIM {scores.sim:.4f}  CC {scores.cc:.4f}  KLD {scores.kld:.4f}  NSS {nss}")


def _blank_maps(maps: np.ndarray) -> np.ndarray:
    """Indices of the maps with nothing above 0."""
    return np.flatnonzero(maps.reshape(len(maps), -1).max(axis=1) <= 0)


def _negative_maps(maps: np.ndarray) -> np.ndarray:
    """Indices of the maps with values below 0 (beyond a millionth of their largest magnitude, which resizing a
    map of zeros and ones can leave)."""
    flat = maps.reshape(len(maps), -1)
    return np.flatnonzero(flat.min(axis=1) < -1e-6 * np.abs(flat).max(axis=1))


def _load_maps(path: Path) -> np.ndarray:
    from drivex.metrics.results import names_found, read_npz

    arrays = read_npz(path)
    if len(arrays) != 1:
        raise DataError(f"expected exactly one array (N, H, W), found {len(arrays)}: {names_found(arrays)}", path)
    maps = next(iter(arrays.values()))
    if maps.ndim == 2:
        maps = maps[None]
    if maps.ndim != 3 or 0 in maps.shape or not np.issubdtype(maps.dtype, np.number):
        raise DataError(f"expected a non-empty numeric (N, H, W) array, got {maps.dtype} {maps.shape}", path)
    if not np.isfinite(maps).all():
        raise DataError("maps hold NaN or infinite values", path)
    return maps


def _load_fixations(path: Path, n_maps: int) -> np.ndarray:
    from drivex.metrics.results import names_found, read_npz

    arrays = read_npz(path)
    if "fixations" not in arrays:
        raise DataError(f"missing array 'fixations'; found {names_found(arrays)}", path)
    fix = arrays["fixations"]
    if fix.ndim != 3 or fix.shape[0] != n_maps or fix.shape[2] != 2:
        raise DataError(f"fixations must have shape ({n_maps}, K, 2), got {fix.shape}", path)
    return fix


# ------------------------------------------------------------------------------------------ compare ---


@click.command("compare")
@click.argument("paths", nargs=-1, type=click.Path(path_type=Path))
@click.option("--data", "data", type=click.Path(path_type=Path), default=None,
              help="Evaluate each RUN given as an argument on this dataset first (its --split).")
@click.option("--split", default="testing", show_default=True, help="With --data: the split to evaluate on.")
@click.option("--metrics", "metrics_paths", multiple=True, type=click.Path(path_type=Path),
              help="metrics.json files to compare (written by `drivex eval --out`); further files may "
                   "follow as arguments: --metrics a/metrics.json b/metrics.json.")
@click.option("--names", "names", multiple=True,
              help="Column names, comma-separated or repeated (default: each run's or file's folder name); "
                   "runs given one name are grouped into one column (mean and min-max).")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default=None,
              help="Write compare.md and compare.json into this folder (with --data, also each run's evaluation, "
                   "as <name>_<split>/; without --out each goes where `drivex eval` puts it: RUN/eval_<split>, or "
                   "RUN/eval_<data>_<split> on other data than the run's own).")
@click.option("--json", "as_json", is_flag=True, help="Print the JSON table instead of Markdown.")
@click.option("--quiet", is_flag=True, help="No progress bar (it goes to stderr, also with --json).")
def compare(paths: tuple[Path, ...], data: Path | None, split: str, metrics_paths: tuple[Path, ...],
            names: tuple[str, ...], out_dir: Path | None, as_json: bool, quiet: bool) -> None:
    """Compare runs in one table: metrics as rows, runs as columns (the shape of the thesis' Table 5.1).

    Runs given the same name in --names form one column: the mean over them and their min-max range,
    e.g. one recipe trained with several seeds.

    \b
    drivex compare RUN_A RUN_B ... --data ROOT [--split testing] [--out DIR]
    drivex compare --metrics a/metrics.json b/metrics.json [--names A,B]
    drivex compare td3_s0 td3_s1 sac_s0 sac_s1 --data ROOT --names TD3,TD3,SAC,SAC
    """
    from drivex.report.compare import (
        comparison_table,
        grouped_columns,
        load_metrics,
        run_names,
        unique_names,
        write_comparison,
    )

    given = [n.strip() for item in names for n in item.split(",") if n.strip()]
    if names and not given:
        raise click.UsageError(f"--names {','.join(names)!r} gives no name")
    if out_dir is not None:
        from drivex.io.writable import require_no_foreign_files, require_output_folder

        require_output_folder(out_dir)
        require_no_foreign_files(out_dir, ("compare.md",), "compare.json", "a comparison")
    if data is not None:
        if metrics_paths or not paths:
            raise DrivexError("with --data give run folders as arguments (and no --metrics)")
        from drivex.run_eval import evaluate_run

        if given and len(given) != len(paths):
            raise DataError(f"--names gives {len(given)} names for {len(paths)} runs")
        if out_dir is None:  # each evaluation goes into its run: the bundled model's folder is not to be written
            from drivex.explain.runner import refuse_bundled
            from drivex.runs import resolve_checkpoint

            for run in paths:
                refuse_bundled(resolve_checkpoint(run)[0], "writing the evaluation into it", "give --out DIR")
        labels = given or unique_names([Path(run).resolve().name for run in paths])
        folders = unique_names([f"{label}_{split}" for label in labels])  # grouped runs share a label, not a folder
        files = []
        for run, folder in zip(paths, folders, strict=True):  # with --out each run's evaluation goes there too
            done = evaluate_run(run, data, split, None if out_dir is None else out_dir / folder,
                                progress=not quiet)
            files.append(done.report.metrics_json)
    else:
        if not metrics_paths:
            raise DrivexError("give run folders with --data ROOT, or --metrics FILE...")
        files = [*metrics_paths, *paths]
        _require_distinct([Path(f) for f in files], "metrics files")
        labels = run_names(files, given)
    table = comparison_table(grouped_columns(labels, [load_metrics(p) for p in files]))
    if out_dir is not None:
        md, js = write_comparison(out_dir, table)
    click.echo(json.dumps(table.to_json()) if as_json else table.to_markdown().rstrip())
    if out_dir is not None and not as_json:
        click.echo(f"\nwrote {md} and {js}")


def _require_distinct(paths: list[Path], what: str) -> None:
    """Refuse a metrics file given twice: it would count twice in a group's mean and range."""
    seen: dict[Path, Path] = {}
    for p in paths:
        key = p.resolve()
        if key in seen:
            raise DrivexError(f"{p}: given twice among the {what} (as {seen[key]}); each is one run's, counted once")
        seen[key] = p
