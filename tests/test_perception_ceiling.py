"""train/perception_ceiling.py and train/state_probe.py end to end on a tiny synthetic benchmark, and the
ceiling's refusal of other data."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from train_fixture import small_synth

from drivex.attention.saliency import build_saliency_model, save_saliency_weights

TRAIN = Path(__file__).resolve().parents[1] / "train"
SCRIPT = TRAIN / "perception_ceiling.py"


def run(*args, script=SCRIPT):
    return subprocess.run([sys.executable, str(script), *map(str, args)], capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    path = tmp_path_factory.mktemp("g") / "saliency.pt"
    save_saliency_weights(build_saliency_model("lite"), path)
    return path


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    return small_synth(tmp_path_factory.mktemp("synth") / "bench", 16, "0.5,0.1,0.4")


def test_reads_out_every_feature_set(bench, weights):
    res = run(bench, "--saliency", weights, "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    rows = out["readouts"]
    assert 0.0 <= out["g_peak_in_hazard_box"] <= 1.0
    assert out["peak_in_hazard_box"]["G's peak"] == out["g_peak_in_hazard_box"]
    assert all(0.0 <= v <= 1.0 for v in out["peak_in_hazard_box"].values())
    assert [r["read-out"] for r in rows] == [
        "hazard box (annotations)", "flow in the hazard box", "glance at the driver's gaze",
        "glance at the gaze, 5% of the width off", "glance at the gaze, 10% of the width off", "glance at G's peak",
        "glance at the course peak", "glance at the salient looming peak", "glance at the learnt locator's peak",
        "glance at the peak of a learnt head on G's features",
        "drivex state"]
    for r in rows:
        assert 0.0 <= r["drive_ap"] <= 1.0 and 0.0 <= r["f_auc"] <= 1.0 and 0.0 <= r["strict_recall"] <= 1.0


def test_ceiling_reuses_its_cache(bench, weights, tmp_path):
    cache = tmp_path / "views.pt"
    first = run(bench, "--saliency", weights, "--json", "--cache", cache)
    assert first.returncode == 0, first.stderr
    assert cache.exists() and "clips" in first.stderr  # observed the clips, with progress
    again = run(bench, "--saliency", weights, "--json", "--cache", cache)
    assert again.returncode == 0, again.stderr
    assert "clips" not in again.stderr and json.loads(again.stdout) == json.loads(first.stdout)
    other = run(bench, "--saliency", weights, "--json", "--cache", cache, "--test-bench", bench.parent / "bench")
    assert other.returncode == 0 and "clips" not in other.stderr  # the same benchmark by another path: same key


def test_state_probe_scores_every_variant(bench, weights):
    res = run(bench, "--saliency", weights, "--json", script=TRAIN / "state_probe.py")
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)
    assert rows[-1]["state"] == "drivex" and rows[0]["dim"] < rows[-1]["dim"]
    for r in rows:
        assert 0.0 <= r["drive_ap"] <= 1.0 and 0.0 <= r["strict_recall"] <= 1.0
        assert 0.0 < r["fixation_distance_480x640"] < 800.0  # padded steps carry no fixation and are not scored


def test_needs_the_synthetic_annotations(tiny_dada, weights):
    res = run(tiny_dada, "--saliency", weights)
    assert res.returncode != 0
    assert res.stderr.strip().splitlines()[-1].startswith("error: ") and "drivex synth" in res.stderr
    assert "Traceback" not in res.stderr


def test_state_probe_centres_and_scores_benign_footage(bench, weights, tmp_path):
    from drivex.explain.bulk import clip_names

    videos = sorted((bench / "testing" / "rgb_videos").rglob("*.avi"))[:2]
    res = run(bench, "--saliency", weights, "--json", "--variants", "pooled,motion+gaze", "--centre",
              "--real", *videos, script=TRAIN / "state_probe.py")
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)
    assert [(r["state"], r["centred"]) for r in rows] == [
        ("pooled", False), ("pooled", True), ("motion+gaze", False), ("motion+gaze", True)]
    for r in rows:
        assert set(r["real_max"]) == set(clip_names(videos)) and len(r["real_max"]) == len(videos)
        assert all(0.0 <= p <= 1.0 for p in r["real_max"].values())
    assert rows[0]["real_max"] != rows[1]["real_max"]  # centring changes what the read-out sees
    bad = run(bench, "--saliency", weights, "--real", tmp_path, script=TRAIN / "state_probe.py")
    assert bad.returncode != 0 and "no videos" in bad.stderr and "Traceback" not in bad.stderr


def test_centred_states_are_each_step_less_the_mean_of_the_earlier_ones():
    import numpy as np

    sys.path.insert(0, str(TRAIN))
    from state_probe import centred

    x = np.array([[1.0, 2.0], [3.0, 2.0], [5.0, 8.0]], np.float32)
    np.testing.assert_allclose(centred(x), [[0, 0], [2, 0], [3, 6]])


def test_speed_memory_tells_an_abrupt_halt_from_a_gradual_one():
    """The road's flow speed falling to 0 within a step leaves a largest drop of the whole peak; falling over ten
    steps, a tenth of the peak at first and a quarter by the end (the peak it is measured against decays too)."""
    import numpy as np

    sys.path.insert(0, str(TRAIN))
    from state_probe import OBSERVED, speed_memory

    m = OBSERVED.slices()["motion"].start + 12 + 8  # the speed grid's bottom row

    def states(speed):
        x = np.zeros((len(speed), OBSERVED.dim()), np.float32)
        x[:, m:m + 4] = np.asarray(speed, np.float32)[:, None]
        return x

    abrupt = speed_memory(states([1.0] * 5 + [0.0] * 5))
    gradual = speed_memory(states([1.0] + list(np.linspace(0.9, 0.0, 10))))
    assert abrupt[5, 2] == 1.0 and abrupt[-1, 3] == np.float32(0.95 ** 4)  # the drop, then its fading memory
    assert 0.1 <= gradual[:, 3].max() < 0.3 and abrupt[-1, 4] == 0.0 and abrupt[4, 1] == 1.0


def test_probe_weights_reweigh_steps_from_contact_and_the_harmless_clips():
    import numpy as np

    sys.path.insert(0, str(TRAIN))
    from state_probe import design

    states = np.zeros((4, 3), np.float32)
    fix = np.zeros((4, 2), np.float32)
    clips = [(states, 1, 1.0, 2.0, fix), (states, 0, -0.5, 2.0, fix)]  # steps at 0, 0.5, 1 and 1.5 s
    cols = np.arange(3)
    _, y, w, _ = design(clips, cols, horizon=1.5)
    assert y.tolist() == [1, 1, 1, 1, 0, 0, 0, 0] and w.tolist() == [1.0] * 8
    _, _, w, _ = design(clips, cols, horizon=1.5, after_contact=0.0, negative=3.0)
    assert w.tolist() == [1.0, 1.0, 0.0, 0.0, 3.0, 3.0, 3.0, 3.0]  # contact at 1 s: its step and the next


def test_detector_trains_on_the_boxes_and_the_ceiling_reads_at_its_peak(bench, weights, tmp_path):
    detector = tmp_path / "hazard.pt"
    res = run(bench, "--saliency", weights, "--out", detector, "--epochs", "1", "--threads", "1",
              script=TRAIN / "hazard_detector.py")
    assert res.returncode == 0, res.stderr
    row = json.loads(res.stdout.splitlines()[-1])
    assert row["epoch"] == 1 and row["loss"] > 0 and "hazard detector, epoch 1/1" in res.stderr
    assert detector.exists()
    out = run(bench, "--saliency", weights, "--detector", detector, "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert 0.0 <= result["peak_in_hazard_box"]["the image detector's peak"] <= 1.0
    names = [r["read-out"] for r in result["readouts"]]
    assert names[-5:] == ["glance at the peak of a learnt head on G's features", "drivex state",
                          "drivex state and the detector's confidence",
                          "drivex state and glance at the detector's peak",
                          "drivex state, the detector's confidence and glance at its peak"]
    assert "glance at the image detector's peak" in names
    looks = result["fixation_distance_480x640"]
    assert "the image detector's peak from the hazard's onset on, the median before" in looks
    assert all(0.0 < px < 800.0 for px in looks.values())
    assert 0.0 < result["detector_threshold"] < 1.0 and any("fitted on the training split" in k for k in looks)
    refused = run(bench, "--saliency", weights, "--detector", weights)
    assert refused.returncode != 0 and "not a hazard detector" in refused.stderr


def test_a_finer_detector_trained_with_negatives_says_whether_there_is_a_hazard(bench, weights, tmp_path):
    from drivex.attention.hazard import load_hazard_net

    detector = tmp_path / "fine.pt"
    res = run(bench, "--saliency", weights, "--out", detector, "--epochs", "1", "--threads", "1", "--stride", "4",
              "--negatives", "0.25", "--target", "centre", script=TRAIN / "hazard_detector.py")
    assert res.returncode == 0, res.stderr
    row = json.loads(res.stdout.splitlines()[-1])
    assert 0.0 <= row["val_peak_in_box"] <= 1.0 and 0.0 <= row["val_confidence_auc"] <= 1.0
    net, meta = load_hazard_net(detector)
    assert meta["stride"] == 4 and meta["val_confidence_auc"] == row["val_confidence_auc"]
    assert net.output_shape == (net.input_shape[0] // 4, net.input_shape[1] // 4)
    for bad, why in (("1.0", "share of the batch"), ("-0.1", "share of the batch")):
        refused = run(bench, "--saliency", weights, "--out", tmp_path / "no.pt", "--negatives", bad,
                      script=TRAIN / "hazard_detector.py")
        assert refused.returncode == 2 and why in refused.stderr and "Traceback" not in refused.stderr
    assert not (tmp_path / "no.pt").exists()


def test_negatives_are_every_step_without_a_seen_hazard(bench):
    import numpy as np

    from drivex.data.datasets import open_dataset
    from drivex.training.hazard import HazardSamples, dangerous_steps, normalised_boxes

    clips = list(open_dataset(bench, "training"))
    hw, grid = (48, 64), (6, 8)
    alone = HazardSamples(clips, hw, grid, progress=False)
    both = HazardSamples(clips, hw, grid, progress=False, negatives=True)
    seen = sum(int((dangerous_steps(c) & np.isfinite(normalised_boxes(c, hw)).all(1)).sum()) for c in clips)
    assert len(alone) == len(both) == seen > 0 and not len(alone.negative)
    assert len(both.negative) == sum(c.num_steps for c in clips) - seen > 0
    assert np.array_equal(alone.masks, both.masks)  # the hazard steps are the same, whichever is asked
    assert len(both.frames) == len(clips) >= len(alone.frames)
    assert both.inputs(np.arange(3), negative=True).shape == (3, 6, *hw)


def test_detector_needs_the_synthetic_boxes(tiny_dada, weights, tmp_path):
    res = run(tiny_dada, "--saliency", weights, "--out", tmp_path / "h.pt", script=TRAIN / "hazard_detector.py")
    assert res.returncode != 0 and "hazard boxes" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "h.pt").exists()


def test_the_confidence_gate_works_on_the_detectors_own_scale():
    """A detector whose probabilities all lie above 0.95, higher while the hazard is there, is still gated
    where it is sure: looking at its peak then and at the median point otherwise beats the median point."""
    import numpy as np
    import torch

    sys.path.insert(0, str(TRAIN))
    from perception_ceiling import DETECTOR, ClipView, fixations, looked_at

    steps, h, w, onset = 20, 6, 8, 14
    box = np.array([0.7, 0.7, 0.9, 0.9])
    boxes = np.where(np.arange(steps)[:, None] >= onset, box, np.nan)
    gaze = np.where(np.isfinite(boxes[:, :1]), [0.8, 0.8], [0.5, 0.5])
    peak = np.where(np.isfinite(boxes[:, :1]), [0.8, 0.8], [0.1, 0.1])  # somewhere else before the hazard
    logits = torch.full((steps, 1, h, w), -5.0)
    for t, (x, y) in enumerate(peak):
        logits[t, 0, int(y * h), int(x * w)] = 4.6 if t >= onset else 3.5  # sigmoid 0.990 and 0.971

    def view() -> ClipView:
        return ClipView(1, 1.9, 10.0, np.zeros(steps, int), np.arange(steps) >= onset, boxes, gaze,
                        torch.zeros(steps, 2, h, w), torch.zeros(steps, 1, h, w), torch.zeros(steps, 1, h, w),
                        np.zeros((steps, 1)), logits)

    views = [view(), view()]
    ats = [{"G's peak": peak, **{name: locate(v) for name, locate in DETECTOR.items()}} for v in views]
    looks, tau = fixations(views, views, ats, ats)
    gated = next(px for name, px in looks.items() if "fitted on the training split" in name)
    assert 0.971 < tau <= 0.990
    assert gated < 0.5 * looks["the training split's median gaze"]
    always = looked_at(views, [a["the image detector's peak"] for a in ats])
    assert gated < 0.5 * always  # the earlier grid of probabilities (0.05-0.95) left the gate always open


def test_benign_footage_of_one_name_in_two_folders_is_two_clips(tmp_path):
    """Each video is scored on its own (stops9/testing/rgb_videos holds 1/001.avi and 2/001.avi)."""
    from dada_fixture import write_video

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "train"))
    from state_probe import benign_clips

    for folder in ("1", "2"):
        write_video(tmp_path / "footage" / folder / "001.avi", 12, fps=6)
    clips = benign_clips([tmp_path / "footage"], 6.0)
    assert sorted(c.clip_id for c in clips) == ["1_001", "2_001"]
