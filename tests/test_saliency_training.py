"""`drivex train-saliency` and `drivex saliency-eval` on a tiny DADA-layout dataset, and the losses."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch
from dada_fixture import make_dada

from drivex.training.augment import jitter_appearance
from drivex.training.saliency import LOSSES


def drivex(*args):
    return subprocess.run([sys.executable, "-m", "drivex.cli.main", *map(str, args)], capture_output=True, text=True,
                          env=dict(os.environ, RERUN_ANALYTICS="0"))


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    lines = ["1/001 1 0 29 20", "2/002 0 0 29 -1"]
    return make_dada(tmp_path_factory.mktemp("sal") / "d", {"training": lines, "validation": lines}, n_frames=30,
                     size_wh=(132, 55))


@pytest.mark.parametrize("name", sorted(LOSSES))
def test_losses_are_finite_and_prefer_the_truth(name):
    torch.manual_seed(0)
    gt = torch.zeros(2, 1, 6, 8)
    gt[:, :, 2, 3] = 1.0
    prior = torch.ones(1, 1, 1, 1)
    good = gt * 5 + 0.01
    bad = torch.roll(good, shifts=4, dims=-1)
    assert torch.isfinite(LOSSES[name](good, gt, prior))
    assert LOSSES[name](good, gt, prior) < LOSSES[name](bad, gt, prior)


def test_train_then_eval_then_resume(data, tmp_path):
    out = tmp_path / "sal"
    args = ["train-saliency", data, "--out", out, "--input-shape", "96", "160", "--epochs", "1", "--interval", "5"]
    res = drivex(*args)
    assert res.returncode == 0, res.stderr
    for name in ("best.pt", "last.pt", "state.pt", "config.json", "metrics.jsonl"):
        assert (out / name).exists(), name
    row = json.loads((out / "metrics.jsonl").read_text().splitlines()[0])
    assert {"epoch", "loss", "val/sim", "val/cc", "val/kld", "val/nss"} <= set(row)
    again = drivex(*args)
    assert again.returncode == 2 and "--resume" in again.stderr
    resumed = drivex(*args[:-4], "--epochs", "2", "--interval", "5", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert [json.loads(x)["epoch"] for x in (out / "metrics.jsonl").read_text().splitlines()] == [1, 2]
    # what it learns from stays the run's own: a changed setting is refused, one left out is the run's
    changed = drivex("train-saliency", data, "--out", out, "--epochs", "3", "--lr", "0.01", "--resume")
    assert changed.returncode == 2 and "--lr 0.01 (the run's: 0.001)" in changed.stderr, changed.stderr
    resumed = drivex("train-saliency", data, "--out", out, "--epochs", "3", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    stored = json.loads((out / "config.json").read_text())
    assert stored["input_shape"] == [96, 160] and stored["interval"] == 5 and stored["epochs"] == 3
    frames = [json.loads(x)["train_frames"] for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert len(frames) == 3 and frames[2] == frames[0]  # read at the run's interval, not the option's default
    ev = drivex("saliency-eval", data, "--weights", out / "best.pt", "--split", "validation", "--json")
    assert ev.returncode == 0, ev.stderr
    scores = json.loads(ev.stdout)
    assert set(scores) == {"model", "center_bias", "clips", "frames"}
    assert {"sim", "cc", "kld", "nss"} <= set(scores["model"])
    assert scores["clips"] == 2 and scores["frames"] == 12  # the validation split: 2 clips of 30 frames, every 5th
    partial = shutil.copytree(data, tmp_path / "partial")
    shutil.rmtree(next((partial / "validation" / "salmap_videos").iterdir()))  # a clip without its map: left out
    ev = drivex("saliency-eval", partial, "--weights", out / "best.pt", "--split", "validation")
    assert ev.returncode == 0 and "1 of 2 clips have no attention-map video" in ev.stderr, ev.stderr
    assert ev.stdout.strip().endswith(f"(1 clip, {scores['frames'] // 2} frames)")


def test_appearance_jitter_changes_the_picture_only():
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (6, 24, 32, 3), dtype=np.uint8)
    frames[:, :5] = frames[:, -5:] = 0  # letterbox bars
    boxes = np.tile([5, 0, 14, 32], (6, 1))
    before = frames.copy()
    out = jitter_appearance(frames, boxes, np.random.default_rng(1))
    assert out.shape == frames.shape and out.dtype == np.uint8
    assert np.array_equal(frames, before)  # the input is not changed
    assert not out[:, :5].any() and not out[:, -5:].any()  # the bars stay black
    diffs = [np.abs(out[i, 5:19].astype(int) - frames[i, 5:19]).mean() for i in range(6)]
    assert min(diffs) > 1.0 and len({round(d, 3) for d in diffs}) == 6  # every frame drawn afresh
    assert np.array_equal(out, jitter_appearance(frames, boxes, np.random.default_rng(1)))  # seeded
    with pytest.raises(ValueError, match="boxes"):
        jitter_appearance(frames, boxes[:2], rng)


def test_augmented_training_runs_and_records_it(data, tmp_path):
    out = tmp_path / "g"
    res = drivex("train-saliency", data, "--out", out, "--epochs", "1", "--interval", "20", "--augment")
    assert res.returncode == 0, res.stderr
    assert json.loads((out / "config.json").read_text())["augment"] is True
    assert (out / "best.pt").exists()


@pytest.mark.parametrize("make_bad, message", [
    (lambda p: p.write_bytes(b"not a torch file"), "not a torch weight file"),
    (lambda p: torch.save({"model": {"nope": torch.zeros(1)}}, p), "missing keys"),
])
def test_wrong_weight_files_are_one_line_errors(data, tmp_path, make_bad, message):
    bad = tmp_path / "w.pt"
    make_bad(bad)
    res = drivex("saliency-eval", data, "--weights", bad, "--model", "lite", "--split", "validation")
    assert res.returncode == 2 and message in res.stderr and res.stderr.count("\n") == 1
