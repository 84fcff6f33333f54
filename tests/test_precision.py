"""Reduced precision of G: detection, the autocast switch, and bf16 against fp32 on the DRIVE fixture.

Bounds (measured on the fixture's random-weight MLNet and random input, which is harder than trained
weights on real frames, where the error is a few times smaller): raw bottom-up map within 5 % of its
maximum (measured 3.6 %) and correlated >= 0.998 with fp32 (measured 0.9993); min-max normalised
top-down map within 0.08 (measured 0.055); the 128-d state within 0.01 per component (measured 0.006;
each half has unit norm, so components are ~0.12); the DRIVE SAC checkpoint's accident score within
1e-3 (measured 2e-5).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from test_drive_compat_mlnet import FIXTURE, drive_recipe_weights

from drivex import precision as P
from drivex.agents.drive_checkpoint import drive_sac_policies, load_drive_checkpoint
from drivex.agents.networks import deterministic_action, zero_lstm_state
from drivex.attention import FoveaConfig, minmax_normalise
from drivex.attention.saliency import build_saliency_model
from drivex.env.observer import AttentionObserver, BottomUp
from drivex.errors import DrivexError

CHECKPOINT = FIXTURE.parent / "drive_sac_checkpoint.pt"


def test_resolve_names_and_auto(monkeypatch):
    assert P.resolve_precision("fp32") == "fp32"
    assert P.resolve_precision("bf16") == "bf16"
    with pytest.raises(DrivexError, match="unknown precision 'half'"):
        P.resolve_precision("half")
    with pytest.raises(DrivexError, match="fp16 is for GPUs"):
        P.resolve_precision("fp16", "cpu")
    monkeypatch.setattr(P, "cpu_bf16_native", lambda: True)
    assert P.resolve_precision("auto", "cpu") == "bf16"
    monkeypatch.setattr(P, "cpu_bf16_native", lambda: False)  # emulated bf16 is slower than fp32
    assert P.resolve_precision("auto", "cpu") == "fp32"


def test_cpu_flags_parse(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nflags\t\t: fpu sse avx512f avx512_bf16 amx_tile\n")
    assert {"avx512_bf16", "amx_tile"} <= P._cpu_flags(str(info))
    assert P._cpu_flags(str(tmp_path / "missing")) == set()


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no GPU")
def test_auto_on_gpu_is_reduced():
    assert P.resolve_precision("auto", "cuda") in ("bf16", "fp16")


def test_fp32_is_untouched():
    model = build_saliency_model("lite").eval()
    x = torch.randn(1, 3, *model.input_shape)
    with torch.no_grad():
        direct = model(x)
        via = P.run_model(model, x, "fp32")
    for a, b in zip(direct, via, strict=True):
        assert torch.equal(a, b)


@pytest.fixture(scope="module")
def fixture_runs() -> dict[str, dict]:
    """Bottom-up, top-down, state and DRIVE SAC score of the fixture frame in fp32 and in bf16."""
    ref = json.loads(FIXTURE.read_text())["mlnet"]
    fov = ref["fovea"]
    x = torch.from_numpy(np.random.default_rng(ref["input_seed"]).standard_normal(
        (1, 3, *ref["input_shape"])).astype(np.float32))
    accident, _ = drive_sac_policies(load_drive_checkpoint(CHECKPOINT))
    threads = torch.get_num_threads()
    torch.set_num_threads(min(2, threads))
    out = {}
    try:
        for name in ("fp32", "bf16"):
            model = build_saliency_model("mlnet", tuple(ref["input_shape"])).eval()
            model.load_state_dict(drive_recipe_weights(ref["state_dict_manifest"], ref["weight_base_seed"]))
            observer = AttentionObserver(model, model.input_shape, precision=name, fovea=FoveaConfig(
                levels=fov["levels"], sigma=fov["sigma"], factor=fov["factor"]))
            with torch.no_grad():
                raw, volume = P.run_model(observer.model, x, name)
                bu = BottomUp(minmax_normalise(raw), volume)  # what observer.bottom_up gives, one pass fewer
                td = observer.top_down(x, torch.tensor([fov["fixation_xy"]]))
                obs = observer.observe(bu, td, torch.tensor([0.5]))
                head, _ = accident(obs.state, zero_lstm_state(1, 64))
            score = float((deterministic_action(head)[0, 0] + 1) / 2)
            out[name] = {"raw": raw[0, 0].double().numpy(), "td": td[0, 0].double().numpy(),
                         "state": obs.state[0].double().numpy(), "score": score, "dtype": raw.dtype}
    finally:
        torch.set_num_threads(threads)
    out["ref"] = ref
    return out


def test_fp32_observer_matches_drive(fixture_runs):
    ref = fixture_runs["ref"]
    expected = np.array(ref["saliency_raw"])
    np.testing.assert_allclose(fixture_runs["fp32"]["raw"], expected, rtol=1e-4, atol=1e-4 * np.abs(expected).max())


def test_bf16_saliency_within_bounds(fixture_runs):
    fp32, bf16 = fixture_runs["fp32"], fixture_runs["bf16"]
    assert bf16["dtype"] == torch.float32  # callers always get float32 back
    scale = np.abs(fp32["raw"]).max()
    assert np.abs(bf16["raw"] - fp32["raw"]).max() <= 0.05 * scale
    assert np.corrcoef(bf16["raw"].ravel(), fp32["raw"].ravel())[0, 1] >= 0.998
    assert np.abs(bf16["td"] - fp32["td"]).max() <= 0.08
    assert not np.array_equal(bf16["raw"], fp32["raw"])  # it did run in reduced precision


def test_bf16_state_and_score_within_bounds(fixture_runs):
    fp32, bf16 = fixture_runs["fp32"], fixture_runs["bf16"]
    assert np.abs(bf16["state"] - fp32["state"]).max() <= 0.01
    assert abs(bf16["score"] - fp32["score"]) <= 1e-3
