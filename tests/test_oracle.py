"""The phase oracle: phases read from synthetic annotations, the search, and `drivex oracle`."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from drivex.data.datasets import open_dataset
from drivex.metrics.accident import classic_protocol, drive_protocol, strict_protocol
from drivex.metrics.oracle import (
    ABORTED,
    AMBIGUOUS,
    COMMITTED,
    CONTACT,
    QUIET,
    Target,
    clip_phases,
    parse_target,
    phase_scorings,
    search,
)
from drivex.synth import SynthConfig, generate

FPS = 6.0


def drivex(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "drivex.cli.main", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def bench(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("oracle") / "bench"
    generate(out, SynthConfig(clips=12, seed=4, width=160, height=68, splits=(0.0, 0.0, 1.0)), progress=False)
    return out


def test_phases_follow_the_annotations(bench: Path) -> None:
    clips = list(open_dataset(bench, "testing"))
    seen = set()
    for clip in clips:
        ann, phases = clip.annotation, clip_phases(clip)
        frames = np.asarray(clip.frame_indices)
        assert len(phases) == clip.num_steps
        onset = ann["hazard_onset_frame"]
        if onset is None:
            assert np.all(phases == QUIET)
            continue
        assert np.all(phases[frames < onset] == QUIET)
        assert np.all(phases[(frames >= onset) & (frames < ann["distinct_frame"])] == AMBIGUOUS)
        if clip.label == 1:
            assert np.all(phases[clip.toa_step:] == CONTACT)
            assert set(phases[frames >= ann["distinct_frame"]]) <= {COMMITTED, CONTACT}
        else:
            assert np.all(phases[frames >= ann["distinct_frame"]] == ABORTED)
        seen |= set(phases.tolist())
    assert seen == {QUIET, AMBIGUOUS, COMMITTED, CONTACT, ABORTED}


def test_committed_time_is_where_the_oracle_commits(bench: Path) -> None:
    """``Clip.committed_s`` (the committed labels' onset) is the step time of the first committed step."""
    clips = list(open_dataset(bench, "testing"))
    for clip in clips + [replace(c, start=c.start + 2) for c in clips]:  # another phase of the interval too
        phases = clip_phases(clip)
        if clip.label != 1:
            assert clip.committed_s == 0.0
            continue
        first = int(np.flatnonzero(phases >= COMMITTED)[0])
        assert clip.committed_s * clip.step_fps == pytest.approx(first)
    assert replace(clips[0], annotation_path=None).committed_s == 0.0  # e.g. DADA-2000: not known


def test_scorings_keep_the_phase_order() -> None:
    scorings = list(phase_scorings((0.0, 0.5, 1.0)))
    assert len(scorings) == len(set(scorings)) == 3 * 3 + 2 * 2 * 2 * 2 + 3 * 3  # ambiguous at 0, 0.5, 1
    for quiet, amb, committed, contact, aborted in scorings:
        assert quiet <= amb and aborted <= amb and committed >= amb and contact >= amb


def _toy() -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Two accident clips and two near misses, 30 steps; contact at step 20, quiet for the first 8."""
    q, a, c, k, x = QUIET, AMBIGUOUS, COMMITTED, CONTACT, ABORTED
    acc = np.array([q] * 8 + [a] * 6 + [c] * 6 + [k] * 10)
    near = np.array([q] * 8 + [a] * 6 + [x] * 16)
    return [acc, acc, near, near], np.array([1, 1, 0, 0]), np.array([20 / FPS, 20 / FPS, -1 / FPS, -1 / FPS])


def test_search_scores_with_the_real_protocols() -> None:
    phases, labels, toa = _toy()
    targets = (Target("drive", "ap", 0.85), Target("classic", "ap", 0.75))
    report = search(phases, labels, toa, FPS, targets, levels=(0.0, 0.3, 0.7))
    for scored in (*report.best_alone, report.most_met):
        scores = np.asarray(scored.scoring, dtype=np.float32)[np.stack(phases)]
        expected = drive_protocol(scores, labels, toa, FPS).ap, classic_protocol(scores, labels, toa, FPS).ap
        assert scored.values == expected
    # Contact alone, everything else exactly 0: DRIVE's AP is perfect.
    assert report.best_alone[0].values[0] == pytest.approx(1.0)


def test_strict_targets_are_scored_by_the_strict_protocol() -> None:
    phases, labels, toa = _toy()
    targets = (Target("strict", "recall", 0.6), Target("drive", "ap", 0.85))
    report = search(phases, labels, toa, FPS, targets, levels=(0.0, 0.3, 0.7))
    for scored in (*report.best_alone, report.most_met):
        scores = np.asarray(scored.scoring, dtype=np.float32)[np.stack(phases)]
        assert scored.values[0] == strict_protocol(scores, labels, toa, FPS).recall
    # committed steps above the ambiguous and aborted ones: every accident alarms before contact
    assert report.best_alone[0].values[0] == 1.0
    assert parse_target("strict.recall=0.6") == Target("strict", "recall", 0.6)


def test_conflicting_targets_are_reported() -> None:
    # DRIVE's AP takes the lowest threshold's precision for the top recall, so a perfect drive AP needs
    # every step of the near misses at exactly 0; the classic AP then loses the quiet start of accidents.
    phases, labels, toa = _toy()
    targets = (Target("drive", "ap", 0.85), Target("classic", "ap", 0.75))
    report = search(phases, labels, toa, FPS, targets, levels=(0.0, 0.05, 0.3, 0.7, 0.95))
    assert report.best_alone[0].values[0] >= 0.85 and report.best_alone[1].values[1] >= 0.75
    assert report.pairs[(0, 1)] is None
    assert report.best_with_others[0].values[0] < 0.85 and report.best_with_others[1].values[1] < 0.75
    assert report.to_dict()["conflicting_pairs"] == [["drive.ap", "classic.ap"]]


def test_parse_target() -> None:
    assert parse_target("drive.mtta_at_05=1.5") == Target("drive", "mtta_at_05", 1.5)
    for bad in ("drive.ap", "drive.nope=1", "x.ap=1", "drive.ap=high", "drive.ap=2", "strict.recall=-0.1",
                "drive.mtta_at_05=-1"):
        with pytest.raises(ValueError):
            parse_target(bad)


def test_cli_json(bench: Path) -> None:
    r = drivex("oracle", str(bench), "--no-progress", "--json", "--target", "drive.ap=0.85",
               "--target", "drive.mtta_at_05=1.5")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["targets"] == {"drive.ap": 0.85, "drive.mtta_at_05": 1.5}
    assert sum(report["phase_steps"].values()) == sum(c.num_steps for c in open_dataset(bench, "testing"))


def test_cli_errors_are_one_line(bench: Path, tmp_path: Path) -> None:
    r = drivex("oracle", str(bench), "--target", "drive.bogus=1")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "drive.bogus" in r.stderr
    for ann in (bench / "testing" / "annotations").rglob("*.json"):
        record = json.loads(ann.read_text())
        if record["hazard_onset_frame"] is not None:
            old = tmp_path / "old"
            import shutil

            shutil.copytree(bench, old)
            target = old / ann.relative_to(bench)
            record.pop("distinct_frame")
            target.write_text(json.dumps(record))
            break
    r = drivex("oracle", str(old), "--no-progress")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "distinct_frame" in r.stderr


def test_cli_refuses_data_without_synthetic_annotations(tiny_dada: Path) -> None:
    r = drivex("oracle", str(tiny_dada), "--split", "training", "--no-progress")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "annotation" in r.stderr


# ------------------------------------------------------------------------------ fixation predictors ---

def _next_step_error(clip, prediction: np.ndarray, input_hw=(240, 320)) -> float | None:
    """Mean distance of prediction[t] to the human fixation of step t+1, over steps that have one."""
    from drivex.data.preprocess import Letterbox

    fix = clip.fixations_input(Letterbox(clip.video_size[1], clip.video_size[0], *input_hw))
    has = (fix[1:] > 0).all(axis=1)
    return float(np.linalg.norm(prediction[:-1][has] - fix[1:][has], axis=1).mean()) if has.any() else None


def test_fixation_predictors_are_scored_against_the_next_step(bench: Path) -> None:
    from drivex.data.preprocess import Letterbox
    from drivex.metrics.fixation_bounds import fixation_bounds, median_fixation

    clips = list(open_dataset(bench, "testing"))
    bounds = fixation_bounds(clips, (240, 320))
    assert bounds.constant_from == "the scored split itself"
    constant = median_fixation(clips, (240, 320))
    per_clip_const, per_clip_prev = [], []
    for clip in clips:
        fix = clip.fixations_input(Letterbox(clip.video_size[1], clip.video_size[0], 240, 320))
        previous = np.where((fix > 0).all(axis=1, keepdims=True), fix, constant)
        if (err := _next_step_error(clip, np.broadcast_to(constant, fix.shape))) is not None:
            per_clip_const.append(err)
            per_clip_prev.append(_next_step_error(clip, previous))
    assert bounds.distances["constant"] == pytest.approx(np.mean(per_clip_const), rel=1e-5)
    assert bounds.distances["previous gaze"] == pytest.approx(np.mean(per_clip_prev), rel=1e-5)
    # The simulated driver pursues the hazard, so following its box beats any single point.
    assert bounds.distances["hazard"] < bounds.distances["constant"]


def test_fixation_distances_scale_with_the_input(bench: Path) -> None:
    from drivex.metrics.fixation_bounds import fixation_bounds

    clips = list(open_dataset(bench, "testing"))
    small, large = fixation_bounds(clips, (240, 320)), fixation_bounds(clips, (480, 640))
    for name, d in small.distances.items():
        assert large.distances[name] == pytest.approx(2 * d, rel=0.05), name  # rounding to whole pixels


def test_cli_reports_fixation_predictors(bench: Path) -> None:
    r = drivex("oracle", str(bench), "--no-progress", "--target", "drive.ap=0.85", "--input-shape", "240", "320",
               "--fixation-target", "30")
    assert r.returncode == 0, r.stderr
    assert "Fixation distance of informed predictors (240x320 input, target <= 30 px)" in r.stdout
    assert "| hazard |" in r.stdout and "| previous gaze |" in r.stdout
    r = drivex("oracle", str(bench), "--no-progress", "--json", "--target", "drive.ap=0.85")
    fixation = json.loads(r.stdout)["fixation"]
    assert fixation["input_hw"] == [480, 640] and set(fixation["distance_px"]) == {"constant", "hazard",
                                                                                 "previous gaze"}
    r = drivex("oracle", str(bench), "--input-shape", "240")
    assert r.returncode == 2 and "--input-shape" in r.stderr


def test_fixation_predictors_on_data_without_annotations(tiny_dada: Path) -> None:
    from drivex.metrics.fixation_bounds import fixation_bounds, format_bounds

    clips = list(open_dataset(tiny_dada, "training"))
    bounds = fixation_bounds(clips, (240, 320), target_px=30)
    assert np.isnan(bounds.distances["hazard"]) and bounds.to_dict()["distance_px"]["hazard"] is None
    assert np.isfinite(bounds.distances["constant"]) and np.isfinite(bounds.distances["previous gaze"])
    assert "| hazard | n/a | n/a |" in format_bounds(bounds)
    json.dumps(bounds.to_dict(), allow_nan=False)


def test_cli_takes_the_constant_from_the_training_split(bench: Path, tmp_path: Path) -> None:
    import shutil

    from drivex.metrics.fixation_bounds import fixation_bounds, median_fixation

    root = tmp_path / "with_training"
    shutil.copytree(bench, root)
    shutil.rmtree(root / "training", ignore_errors=True)  # the bench's training split is empty
    shutil.copytree(root / "testing", root / "training")
    (root / "training" / "testing.txt").rename(root / "training" / "training.txt")
    reference = list(open_dataset(root, "training"))
    bounds = fixation_bounds(list(open_dataset(root, "testing")), (240, 320), reference=reference)
    assert bounds.constant_from == "training"
    assert bounds.constant_xy == tuple(median_fixation(reference, (240, 320)))
    r = drivex("oracle", str(root), "--no-progress", "--target", "drive.ap=0.85", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["fixation"]["constant_from"] == "training"


def test_phase_peaks_average_each_kinds_highest_score_per_phase():
    from drivex.metrics.oracle import AMBIGUOUS, COMMITTED, CONTACT, QUIET, phase_peaks

    scores = np.array([[0.1, 0.4, 0.6, 0.9], [0.2, 0.2, 0.8, 0.8], [0.3, 0.5, 0.5, 0.5]])
    phases = [np.array([QUIET, AMBIGUOUS, COMMITTED, CONTACT]), np.array([QUIET, QUIET, AMBIGUOUS]),
              np.array([QUIET, QUIET, QUIET])]  # the second clip is one step shorter: its padding is not read
    got = phase_peaks(scores, phases, ["accident", "near_miss", "plain"])
    assert got == pytest.approx({"accident_quiet": 0.1, "accident_ambiguous": 0.4, "accident_committed": 0.6,
                                 "accident_contact": 0.9, "near_miss_quiet": 0.2, "near_miss_ambiguous": 0.8,
                                 "plain_quiet": 0.5})
    two = phase_peaks(scores[:2], [phases[0], phases[0]], ["accident", "accident"])
    assert two["accident_committed"] == pytest.approx(0.7) and two["accident_contact"] == pytest.approx(0.85)
