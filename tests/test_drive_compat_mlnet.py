"""drivex's MLNet, fovea, fusion and state reproduce DRIVE's published code (fixture `mlnet` section)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from drivex.attention import Fovea, FoveaConfig, attention_state, fuse, minmax_normalise
from drivex.attention.saliency import build_saliency_model, load_saliency_weights

FIXTURE = Path(__file__).parent / "fixtures" / "drive_compat" / "drive_compat.json"


def drive_recipe_weights(manifest: list, base_seed: int) -> dict[str, torch.Tensor]:
    """The README's weight recipe: one numpy generator per manifest position."""
    state = {}
    for i, (name, shape) in enumerate(manifest):
        rng = np.random.default_rng(base_seed + i)
        if name == "prior":
            value = 1.0 + 0.1 * rng.standard_normal(shape)
        elif len(shape) >= 2:
            value = rng.standard_normal(shape) * np.sqrt(2.0 / np.prod(shape[1:]))
        else:
            value = 0.01 * rng.standard_normal(shape)
        state[name] = torch.from_numpy(value.astype(np.float32))
    return state


@pytest.fixture(scope="module")
def ref() -> dict:
    return json.loads(FIXTURE.read_text())["mlnet"]


@pytest.fixture(scope="module")
def run(ref, tmp_path_factory) -> dict:
    """Everything computed once: a VGG forward at 480x640 costs seconds on CPU."""
    threads = torch.get_num_threads()
    torch.set_num_threads(min(2, threads))
    try:
        path = tmp_path_factory.mktemp("w") / "mlnet_25.pth"
        # DRIVE's own checkpoint format, loaded through the user-facing loader.
        torch.save({"model": drive_recipe_weights(ref["state_dict_manifest"], ref["weight_base_seed"])}, path)
        model = build_saliency_model("mlnet", tuple(ref["input_shape"])).eval()
        load_saliency_weights(model, path)
        x = torch.from_numpy(np.random.default_rng(ref["input_seed"]).standard_normal(
            (1, 3, *ref["input_shape"])).astype(np.float32))
        fov = ref["fovea"]
        fovea = Fovea(tuple(ref["input_shape"]), FoveaConfig(levels=fov["levels"], sigma=fov["sigma"],
                                                             factor=fov["factor"]))
        with torch.no_grad():
            s_bu, volume = model(x)
            foveated = fovea(x, torch.tensor([fov["fixation_xy"]]))
            s_td, _ = model(foveated)
        return {"model": model, "x": x, "s_bu": s_bu, "volume": volume, "foveated": foveated, "s_td": s_td}
    finally:
        torch.set_num_threads(threads)


def test_state_dict_matches_drive_manifest(ref):
    model = build_saliency_model("mlnet")
    got = [[k, list(v.shape)] for k, v in model.state_dict().items()]
    assert got == ref["state_dict_manifest"]  # names, shapes and order (prior first)


def test_raw_saliency(ref, run):
    expected = np.array(ref["saliency_raw"], dtype=np.float64)
    got = run["s_bu"][0, 0].double().numpy()
    assert got.shape == tuple(ref["output_shape"])
    np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-4 * np.abs(expected).max())


def test_bottom_volume(ref, run):
    volume = run["volume"]
    assert list(volume.shape) == ref["bottom_shape"]
    assert volume.mean().item() == pytest.approx(ref["bottom_mean"], rel=1e-4)
    assert volume.std().item() == pytest.approx(ref["bottom_std"], rel=1e-4)


def test_bottom_up_state(ref, run):
    state = attention_state(minmax_normalise(run["s_bu"]), run["volume"])
    np.testing.assert_allclose(state[0].numpy(), ref["state_bottom_up"], atol=1e-4)


def test_fovea_samples(ref, run):
    samples = np.array(ref["fovea"]["samples"])
    c, r, q = (samples[:, i].astype(int) for i in range(3))
    got = run["foveated"][0].numpy()[c, r, q]
    np.testing.assert_allclose(got, samples[:, 3], atol=1e-5)
    mad = (run["foveated"] - run["x"]).abs().mean().item()
    assert mad == pytest.approx(ref["fovea"]["mean_abs_diff_from_input"], rel=1e-4)


def test_top_down_map(ref, run):
    got = minmax_normalise(run["s_td"])[0, 0].numpy()
    np.testing.assert_allclose(got, ref["saliency_top_down_minmax"], atol=1e-4)


def test_fused_state(ref, run):
    fused = fuse(minmax_normalise(run["s_bu"]), minmax_normalise(run["s_td"]), 0.5)
    state = attention_state(fused, run["volume"])
    np.testing.assert_allclose(state[0].numpy(), ref["state_fused_rho05"], atol=1e-4)
