"""Weight files: one-line WeightsErrors for every wrong file, round trips, VGG backbones, fingerprints."""

from __future__ import annotations

import argparse

import pytest
import torch

from drivex.attention.saliency import (
    build_saliency_model,
    load_saliency_weights,
    save_saliency_weights,
    weights_fingerprint,
)
from drivex.errors import WeightsError

SHAPE = (80, 160)


@pytest.fixture()
def lite():
    torch.manual_seed(0)
    return build_saliency_model("lite", SHAPE)


def _load_error(model, path) -> str:
    with pytest.raises(WeightsError) as info:
        load_saliency_weights(model, path)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_round_trip_keeps_weights_and_meta(lite, tmp_path):
    path = tmp_path / "lite.pt"
    save_saliency_weights(lite, path, meta={"epoch": 3})
    other = build_saliency_model("lite", SHAPE)
    assert weights_fingerprint(other) != weights_fingerprint(lite)
    meta = load_saliency_weights(other, path)
    assert weights_fingerprint(other) == weights_fingerprint(lite) == meta["fingerprint"]
    assert meta["name"] == "lite" and meta["epoch"] == 3 and meta["input_shape"] == list(SHAPE)


def test_drive_format_without_meta_loads(lite, tmp_path):
    path = tmp_path / "drive.pth"
    torch.save({"model": lite.state_dict()}, path)
    other = build_saliency_model("lite", SHAPE)
    assert load_saliency_weights(other, path) == {}
    assert weights_fingerprint(other) == weights_fingerprint(lite)


def test_missing_file(lite, tmp_path):
    assert "no such weight file" in _load_error(lite, tmp_path / "nope.pt")


def test_not_a_torch_file(lite, tmp_path):
    path = tmp_path / "notes.pt"
    path.write_text("hello\n")
    assert _load_error(lite, path).startswith(f"{path}: not a torch weight file")  # the whole path, as given


def test_unsafe_pickle_is_refused(lite, tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"model": lite.state_dict(), "config": argparse.Namespace(a=1)}, path)
    assert "unsafe" in _load_error(lite, path)


def test_not_a_checkpoint(lite, tmp_path):
    path = tmp_path / "list.pt"
    torch.save([1, 2, 3], path)
    assert "not a saliency checkpoint" in _load_error(lite, path)


def test_a_training_state_is_not_taken_for_weights(lite, tmp_path):
    path = tmp_path / "state.pt"  # what train-saliency writes for --resume: no meta, so no model name
    optimiser = torch.optim.Adam(lite.parameters())
    torch.save({"model": lite.state_dict(), "optimiser": optimiser.state_dict(), "epoch": 1, "best_cc": 0.2}, path)
    message = _load_error(lite, path)
    assert message.startswith(f"{path}: a training state") and "best.pt or last.pt" in message  # the whole path


def test_missing_keys_are_named_and_counted(tmp_path):
    mlnet = build_saliency_model("mlnet", SHAPE)
    state = mlnet.state_dict()
    for key in ["int_conv.weight", "int_conv.bias", "pre_final_conv.weight", "pre_final_conv.bias", "prior"]:
        del state[key]
    path = tmp_path / "mlnet_25.pth"
    torch.save({"model": state}, path)
    message = _load_error(mlnet, path)
    assert message == f"{path}: missing keys prior, int_conv.weight, int_conv.bias (and 2 more)"


def test_wrong_shapes_name_the_prior(tmp_path):
    path = tmp_path / "mlnet_25.pth"
    torch.save({"model": build_saliency_model("mlnet", (480, 640)).state_dict()}, path)
    message = _load_error(build_saliency_model("mlnet", (240, 320)), path)
    assert "wrong shapes prior (1, 1, 6, 8) vs model (1, 1, 3, 4)" in message
    assert "input shape" in message


def test_other_models_checkpoint(lite, tmp_path):
    path = tmp_path / "lite.pt"
    save_saliency_weights(lite, path)
    assert "a 'lite' checkpoint, not 'mlnet'" in _load_error(build_saliency_model("mlnet", SHAPE), path)


def test_torchvision_vgg16_file_fills_the_backbone_only(tmp_path):
    mlnet = build_saliency_model("mlnet", SHAPE)
    vgg = {k: torch.randn_like(v) for k, v in mlnet.state_dict().items() if k.startswith("features.")}
    vgg["features.30.weight_unused"] = torch.zeros(1)  # not in torchvision, must be reported
    path = tmp_path / "vgg16.pth"
    torch.save(vgg, path)
    assert "unexpected keys features.30.weight_unused" in _load_error(mlnet, path)
    del vgg["features.30.weight_unused"]
    vgg["classifier.0.weight"] = torch.zeros(4096, 25088)[:2]  # ignored, whatever its shape
    torch.save(vgg, path)
    head = mlnet.int_conv.weight.clone()
    load_saliency_weights(mlnet, path)
    assert torch.equal(mlnet.features[28].weight, vgg["features.28.weight"])
    assert torch.equal(mlnet.int_conv.weight, head)


def test_fingerprint_tracks_every_weight_and_buffer(lite):
    before = weights_fingerprint(lite)
    assert weights_fingerprint(lite) == before
    with torch.no_grad():
        lite.int_conv.weight[0, 0, 0, 0] += 1e-3
    changed = weights_fingerprint(lite)
    assert changed != before
    lite.stem[1].running_mean[0] += 1.0  # a BatchNorm buffer, not a parameter
    assert weights_fingerprint(lite) != changed
