"""The phase oracle: phases read from synthetic annotations, the search, and `drivex oracle`."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drivex.data.datasets import open_dataset
from drivex.metrics.accident import classic_protocol, drive_protocol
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
    for bad in ("drive.ap", "drive.nope=1", "x.ap=1", "drive.ap=high"):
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
