"""Behaviour of `drivex synth`: layout, labels, timing, gaze ground truth, determinism, errors."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from drivex.synth import SynthConfig, generate
from drivex.synth.checks import gaze_on_hazard, read_split
from drivex.synth.config import SPLITS
from drivex.synth.generate import plan_clips

TINY = ["--clips", "4", "--seconds", "3", "--size", "160x68", "--fps", "10", "--quiet"]


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "drivex.cli.main", "synth", *args], capture_output=True, text=True)


def digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "bench"
    r = run_cli(str(out), *TINY, "--seed", "5")
    assert r.returncode == 0, r.stderr
    return out


def test_layout_matches_dada(tiny: Path) -> None:
    rows = [row for split in SPLITS for row in read_split(tiny, split)]
    assert len(rows) == 4
    for split in SPLITS:
        for clip, label, start, end, toa in read_split(tiny, split):
            acc, vid = clip.split("/")
            assert acc.isdigit() and len(vid) == 3 and start == 0 and end == 29
            assert (toa == -1) == (label == 0)
            base = tiny / split
            for video in (base / "rgb_videos" / acc / f"{vid}.avi", base / "salmap_videos" / acc / f"{vid}.avi"):
                cap = cv2.VideoCapture(str(video))
                assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 30 and cap.get(cv2.CAP_PROP_FPS) == 10
                ok, frame = cap.read()
                assert ok and frame.shape == (68, 160, 3)
            lines = (base / "coordinate" / acc / f"{vid}_coordinate.txt").read_text().splitlines()
            assert len(lines) == 30 and all(len(line.split(",")) == 2 for line in lines)
            ann = json.loads((base / "annotations" / acc / f"{vid}.json").read_text())
            assert {"scenario", "label", "hazard_onset_frame", "toa_frame", "hazard_boxes"} <= set(ann)
            assert ann["label"] == label and ann["toa_frame"] == toa and len(ann["hazard_boxes"]) == 30


def test_salmap_is_grey_blob_at_gaze(tiny: Path) -> None:
    clip = read_split(tiny, "training")[0][0]
    acc, vid = clip.split("/")
    cap = cv2.VideoCapture(str(tiny / "training" / "salmap_videos" / acc / f"{vid}.avi"))
    ok, frame = cap.read()
    assert ok and np.abs(frame[..., 0].astype(int) - frame[..., 2]).max() <= 2
    assert frame.max() > 200 and (frame[..., 0] < 10).mean() > 0.5


def test_same_arguments_give_identical_bytes(tiny: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    assert run_cli(str(again), *TINY, "--seed", "5").returncode == 0
    assert digest(again) == digest(tiny)
    other = tmp_path / "other"
    assert run_cli(str(other), *TINY, "--seed", "6").returncode == 0
    assert digest(other) != digest(tiny)


def test_non_empty_out_is_refused_on_one_line(tiny: Path) -> None:
    r = run_cli(str(tiny), *TINY)
    assert r.returncode == 2 and "not empty" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_force_replaces(tmp_path: Path) -> None:
    out = tmp_path / "b"
    out.mkdir()
    (out / "junk.txt").write_text("x")
    assert run_cli(str(out), *TINY, "--force").returncode == 0
    assert not (out / "junk.txt").exists() and (out / "training" / "training.txt").exists()


@pytest.mark.parametrize("args", [["--seconds", "2"], ["--size", "12"], ["--splits", "1,2"],
                                  ["--accident-ratio", "1.5"]])
def test_bad_options_are_one_line_errors(tmp_path: Path, args: list[str]) -> None:
    r = run_cli(str(tmp_path / "x"), *args)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_every_split_gets_both_labels() -> None:
    for clips in (3, 7, 40):
        plans = plan_clips(SynthConfig(clips=clips, seed=3))
        for split in SPLITS:
            labels = {p.label for p in plans if p.split == split}
            if sum(p.split == split for p in plans) >= 2:
                assert labels == {0, 1}


def test_near_misses_are_at_least_half_of_negatives() -> None:
    plans = plan_clips(SynthConfig(clips=200, seed=1))
    negatives = [p for p in plans if p.label == 0]
    assert sum(p.near_miss for p in negatives) >= len(negatives) / 2


def test_timing_and_gaze_on_small_benchmark(tmp_path: Path) -> None:
    cfg = SynthConfig(clips=10, seed=2, width=264, height=110)
    metas = generate(tmp_path / "b", cfg, progress=False)
    _check_timing(tmp_path / "b", cfg.fps)
    inside, total = gaze_on_hazard(tmp_path / "b", cfg.fps)
    assert total > 0 and inside / total >= 0.9
    assert {m.scenario for m in metas if m.label == 1} and any(m.near_miss for m in metas)


def _check_timing(root: Path, fps: int) -> None:
    for split in SPLITS:
        for clip, label, start, end, toa in read_split(root, split):
            acc, vid = clip.split("/")
            ann = json.loads((root / split / "annotations" / acc / f"{vid}.json").read_text())
            xy = np.loadtxt(root / split / "coordinate" / acc / f"{vid}_coordinate.txt", delimiter=",")
            assert xy.any(axis=1).sum() < len(xy)  # sparse by default
            if label == 1:
                assert start + 2 * fps <= toa <= end - fps // 2
                assert fps <= toa - ann["hazard_onset_frame"] <= 3 * fps
                assert ann["hazard_boxes"][toa] is not None
                assert ann["hazard_onset_frame"] < ann["distinct_frame"] <= toa
            elif ann["near_miss"]:
                assert ann["hazard_onset_frame"] < ann["distinct_frame"] <= ann["closest_frame"]
            else:
                assert ann["hazard_onset_frame"] is None and ann["distinct_frame"] is None


@pytest.mark.parametrize("seed", range(6))
def test_near_miss_follows_the_accident_curve_until_its_distinct_frame(seed: int) -> None:
    from drivex.synth.world import ABORT_RANGE, Timing, distinct_frame, progress_curve

    fps, onset, toa = 30, 40, 100
    accident, _, none = progress_curve(150, Timing(onset, toa, True), fps, np.random.default_rng(seed), False)
    near, closest, abort_s = progress_curve(150, Timing(onset, toa, False), fps, np.random.default_rng(seed), True)
    assert none is None and abort_s is not None
    split = distinct_frame(Timing(onset, toa, False), abort_s)
    np.testing.assert_allclose(near[:split], accident[:split])
    assert np.all(near[split + 1:closest + 1] < accident[split + 1:closest + 1])
    # an accident is dated where the earliest usual abort would show
    assert distinct_frame(Timing(onset, toa, True), None) == onset + int(np.ceil(ABORT_RANGE[0] * (toa - onset)))


@pytest.mark.slow
def test_done_when_clips_40_seed_3(tmp_path: Path) -> None:
    out = tmp_path / "b40"
    r = run_cli(str(out), "--clips", "40", "--seed", "3", "--quiet")
    assert r.returncode == 0, r.stderr
    for split in SPLITS:
        assert {row[1] for row in read_split(out, split)} == {0, 1}
    _check_timing(out, 30)
    inside, total = gaze_on_hazard(out)
    assert inside / total >= 0.9


def test_full_fixations_option(tmp_path: Path) -> None:
    out = tmp_path / "full"
    assert run_cli(str(out), *TINY, "--full-fixations").returncode == 0
    for path in out.rglob("*_coordinate.txt"):
        assert "0,0" not in path.read_text().splitlines()


def test_help_lists_knobs() -> None:
    r = run_cli("--help")
    for knob in ("--clips", "--seconds", "--fps", "--size", "--splits", "--seed", "--weather", "--light",
                 "--density", "--shake", "--accident-ratio", "--full-fixations", "--force"):
        assert knob in r.stdout
