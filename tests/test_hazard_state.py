"""The ``hazard`` state part: the image hazard detector's peak and the motion there, through the observer, the
recipe, `drivex train` (which trains the detector after G) and the run's files."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from train_fixture import TINY, drivex, small_synth

from drivex.attention.hazard import HazardNet, detector_input
from drivex.attention.saliency import build_saliency_model, save_saliency_weights
from drivex.attention.state import StateInputs, StateSpec, hazard_peak
from drivex.env.observer import AttentionObserver, model_input
from drivex.training.recipe import load_recipe

RECIPE = Path(__file__).resolve().parents[1] / "train" / "td3_hazard.yaml"


def _inputs(hazard=None, fixation=None, seed=0):
    gen = torch.Generator().manual_seed(seed)
    sal = torch.rand((2, 1, 12, 20), generator=gen)
    flow = torch.randn((2, 2, 12, 20), generator=gen) * 0.02
    return StateInputs(sal, torch.rand((2, 8, 12, 20), generator=gen), flow, fixation=fixation, hazard=hazard)


def test_the_part_is_the_detectors_peak_and_the_glance_there():
    hazard = torch.zeros((2, 1, 12, 20))
    hazard[0, 0, 3, 15], hazard[1, 0, 10, 2] = 0.9, 0.4  # the peak is where the detector is surest, however sure
    peak = hazard_peak(hazard)
    assert torch.allclose(peak, torch.tensor([[15.5 / 20, 3.5 / 12], [2.5 / 20, 10.5 / 12]]))
    part = StateSpec("hazard")(_inputs(hazard))
    assert part.shape == (2, 8)
    assert torch.allclose(part[:, :2], peak * 2 - 1)
    glance_there = StateSpec("glance")(_inputs(fixation=peak))
    assert torch.allclose(part[:, 2:], glance_there)
    assert not torch.allclose(part[:, 2:], StateSpec("glance")(_inputs()))  # not where the agent looks
    spec = StateSpec("drivex+hazard")
    assert spec.dim(64) == StateSpec("drivex").dim(64) + 8 and spec.needs_hazard and spec.needs_motion
    assert list(spec.slices(64))[-1] == "hazard" and not StateSpec("drivex").needs_hazard
    with pytest.raises(ValueError, match="hazard detector's map"):
        spec(_inputs())


@pytest.fixture(scope="module")
def g_and_net():
    torch.manual_seed(0)
    g = build_saliency_model("lite", (64, 96)).eval()
    return g, HazardNet.from_saliency(g, stride=4).eval()


def test_the_observer_carries_the_detectors_map_with_the_flow(g_and_net):
    g, net = g_and_net
    with pytest.raises(ValueError, match="reads the hazard detector's map"):
        AttentionObserver(g, g.input_shape, state="drivex+hazard")
    other = HazardNet.from_saliency(build_saliency_model("lite", (96, 160)))
    with pytest.raises(ValueError, match="same input"):
        AttentionObserver(g, g.input_shape, state="drivex+hazard", hazard_net=other)
    plain = AttentionObserver(g, g.input_shape, state="drivex", hazard_net=net)
    assert plain.hazard_net is None and plain.motion_channels == 2  # a state without the part ignores it
    observer = AttentionObserver(g, g.input_shape, state="drivex+hazard", hazard_net=net)
    observer.train()
    assert observer.motion_channels == 3 and not observer.hazard_net.training  # frozen like G
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 255, (5, 64, 96, 3), dtype=np.uint8)
    whole = observer.sequence_motion(frames)
    assert whole.shape == (5, 3, 8, 12) and 0 <= float(whole[:, 2].min()) and float(whole[:, 2].max()) <= 1
    assert torch.allclose(observer.sequence_motion(frames, chunk=2), whole, atol=1e-5)  # chunks see their step before
    for t in range(5):
        step = observer.motion(frames[t - 1:t] if t else None, frames[t:t + 1])
        assert torch.allclose(step[0], whole[t], atol=1e-5)
    with torch.no_grad():  # the stride-4 map (16x24) is max-pooled onto G's grid
        own = torch.sigmoid(net(detector_input(model_input(frames[1:2]), model_input(frames[0:1]))))
    assert own.shape == (1, 1, 16, 24) and torch.allclose(F.max_pool2d(own, 2)[0], whole[1, 2:], atol=1e-3)
    bu = observer.bottom_up(torch.randn(1, 3, 64, 96))
    obs = observer.observe(bu, None, None, flow=whole[1:2])
    assert obs.state.shape == (1, StateSpec("drivex+hazard").dim(64))
    assert torch.allclose(obs.state[0, -8:-6], hazard_peak(whole[1:2, 2:3])[0] * 2 - 1)


def test_the_recipe_checks_the_hazard_section(tmp_path):
    recipe = load_recipe(None, ["state=drivex+hazard"])
    assert recipe.hazard.weights is None and recipe.hazard.stride == 8
    for override, why in (("hazard.stride=5", "hazard.stride must be 4 or 8"),
                          ("hazard.epochs=0", "hazard.epochs must be >= 1"),
                          ("hazard.negatives=1.0", "share of the batch")):
        with pytest.raises(Exception, match=why):
            load_recipe(None, ["state=drivex+hazard", override])
    with pytest.raises(Exception, match="saliency.model must be lite"):
        load_recipe(None, ["state=drivex+hazard", "saliency.model=mlnet"])


@pytest.fixture(scope="module")
def synth_bench(tmp_path_factory):
    return small_synth(tmp_path_factory.mktemp("synth") / "bench", 12, "0.5,0.25,0.25")


@pytest.mark.slow
def test_train_makes_the_detector_and_the_run_reads_it(synth_bench, tmp_path):
    run = tmp_path / "run"
    res = drivex("train", "--config", RECIPE, "--data", synth_bench, "--out", run, *TINY,
                 "--set", "train.epochs=1", "--set", "hazard.epochs=1", "--set", "train.phase_jitter=false", "--quiet")
    assert res.returncode == 0, res.stderr[-2000:]
    assert (run / "hazard.pt").exists() and (run / "hazard" / "best.pt").exists()
    rows = [json.loads(line) for line in (run / "hazard" / "metrics.jsonl").read_text().splitlines()]
    share = rows[0]["val_peak_in_box"]  # None when no validation clip shows its hazard
    assert [r["epoch"] for r in rows] == [1] and (share is None or 0.0 <= share <= 1.0)
    from drivex.runs import load_run

    loaded = load_run(run)
    assert loaded.observer.hazard_net is not None and loaded.observer.hazard_net.input_shape == (96, 160)
    video = next((synth_bench / "testing" / "rgb_videos").rglob("*.avi"))
    res = drivex("explain", video, "--run", run, "--rrd", tmp_path / "x.rrd", "--json")
    assert res.returncode == 0, res.stderr[-2000:]
    assert 0.0 <= json.loads(res.stdout)["max_score"] <= 1.0
    from rerun.chunk import RrdReader

    entities = {str(ch.entity_path).lstrip("/") for ch in RrdReader(tmp_path / "x.rrd").stream()}
    assert "video/attention/detector" in entities  # the detector's map beside G's
    # a second run given the first's detector copies it rather than training one
    again = tmp_path / "again"
    res = drivex("train", "--config", RECIPE, "--data", synth_bench, "--out", again, *TINY,
                 "--set", "train.epochs=1", "--set", f"hazard.weights={run / 'hazard.pt'}",
                 "--set", f"saliency.weights={run / 'saliency.pt'}", "--set", "train.phase_jitter=false", "--quiet")
    assert res.returncode == 0, res.stderr[-2000:]
    assert (again / "hazard.pt").read_bytes() == (run / "hazard.pt").read_bytes() and not (again / "hazard").exists()
    (again / "hazard.pt").unlink()
    res = drivex("explain", video, "--run", again, "--rrd", tmp_path / "y.rrd", "--json")
    assert res.returncode != 0 and "has no hazard.pt" in res.stderr and "Traceback" not in res.stderr
    shutil.copy(run / "saliency.pt", again / "hazard.pt")  # G's weights are not a detector's
    res = drivex("eval", again, "--data", synth_bench, "--out", tmp_path / "ev")
    assert res.returncode != 0 and "not a hazard detector" in res.stderr and "Traceback" not in res.stderr


def test_train_refuses_a_detector_for_another_input(synth_bench, tmp_path):
    path = tmp_path / "wide.pt"
    save_saliency_weights(HazardNet.from_saliency(build_saliency_model("lite", (64, 96))), path)
    res = drivex("train", "--data", synth_bench, "--out", tmp_path / "r", *TINY, "--set", "state=drivex+hazard",
                 "--set", f"hazard.weights={path}", "--set", "train.epochs=1", "--quiet")
    assert res.returncode != 0 and "same input" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "r").exists()  # refused before G is trained or anything is written
    res = drivex("train", "--data", synth_bench, "--out", tmp_path / "r", *TINY, "--set", "state=drivex+hazard",
                 "--set", f"hazard.weights={tmp_path / 'missing.pt'}", "--quiet")
    assert res.returncode != 0 and "no such weight file" in res.stderr and not (tmp_path / "r").exists()


