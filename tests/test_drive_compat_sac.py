"""DRIVE's SAC checkpoint: safe loading and the fixture's evaluation actions (SPEC §8)."""

import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from drivex.agents.drive_checkpoint import drive_sac_policies, load_drive_checkpoint
from drivex.agents.networks import deterministic_action, zero_lstm_state
from drivex.errors import WeightsError

FIXTURES = Path(__file__).parent / "fixtures" / "drive_compat"
CHECKPOINT = FIXTURES / "drive_sac_checkpoint.pt"


@pytest.fixture(scope="module")
def expected():
    return json.loads((FIXTURES / "drive_compat.json").read_text())["sac_policies"]


def test_checkpoint_loads_configs_as_plain_dict():
    checkpoint = load_drive_checkpoint(CHECKPOINT)
    assert type(checkpoint.configs) is dict
    assert type(checkpoint.configs["SAC"]) is dict
    assert checkpoint.configs["SAC"]["dim_latent"] == 64


def test_policy_names_and_shapes_match_manifest(expected):
    accident, fixation = drive_sac_policies(load_drive_checkpoint(CHECKPOINT))
    for module, manifest in ((accident, expected["accident_manifest"]), (fixation, expected["fixation_manifest"])):
        assert [[name, list(t.shape)] for name, t in module.state_dict().items()] == manifest


def test_eval_actions_match_drive(expected):
    torch.set_num_threads(1)
    accident, fixation = drive_sac_policies(load_drive_checkpoint(CHECKPOINT))
    rng = np.random.default_rng(expected["states_seed"])
    states = torch.from_numpy(rng.standard_normal((4, 128)).astype(np.float32))
    with torch.no_grad():
        head1, lstm1 = accident(states, zero_lstm_state(4, 64))
        head_fix = fixation(states)
        head2, _ = accident(states, lstm1)
    np.testing.assert_allclose(deterministic_action(head1).numpy(), expected["eval_action_acc_step1"], atol=1e-5)
    np.testing.assert_allclose(deterministic_action(head_fix).numpy(), expected["eval_action_fix"], atol=1e-5)
    np.testing.assert_allclose(deterministic_action(head2).numpy(), expected["eval_action_acc_step2"], atol=1e-5)


class _Exploit:
    def __reduce__(self):
        return (os.system, ("echo pwned > /dev/null",))


def test_foreign_global_is_refused(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"policy_acc_model": {}, "policy_fix_model": {}, "configs": _Exploit()}, path)
    with pytest.raises(WeightsError, match="system") as info:
        load_drive_checkpoint(path)
    assert "\n" not in str(info.value)


def test_foreign_global_in_legacy_pickle_is_refused(tmp_path):
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps({"configs": _Exploit()}))
    with pytest.raises(WeightsError, match="system"):
        load_drive_checkpoint(path)


def test_missing_and_foreign_files(tmp_path):
    with pytest.raises(WeightsError, match="not found"):
        load_drive_checkpoint(tmp_path / "nope.pt")
    other = tmp_path / "other.pt"
    torch.save({"model": {}}, other)
    with pytest.raises(WeightsError, match="policy_acc_model"):
        load_drive_checkpoint(other)


def test_load_into_sac_learner_networks(expected):
    from dataclasses import replace

    from drivex.agents import make_learner
    from drivex.agents.config import SACConfig
    from drivex.agents.drive_checkpoint import load_drive_policies, network_config_from_drive

    checkpoint = load_drive_checkpoint(CHECKPOINT)
    tied = make_learner("sac")
    with pytest.raises(WeightsError, match="tie_encoder"):  # the fixture's two encoders differ
        load_drive_policies(tied.networks, checkpoint)
    sac = make_learner("sac", replace(SACConfig(), network=network_config_from_drive(checkpoint)))
    load_drive_policies(sac.networks, checkpoint)
    states = torch.from_numpy(np.random.default_rng(expected["states_seed"]).standard_normal((4, 128))
                              .astype(np.float32))
    action, lstm = sac.act(states, zero_lstm_state(4, 64), explore=False)
    np.testing.assert_allclose(action[:, :1].numpy(), expected["eval_action_acc_step1"], atol=1e-5)
    np.testing.assert_allclose(action[:, 1:].numpy(), expected["eval_action_fix"], atol=1e-5)
    action2, _ = sac.act(states, lstm, explore=False)
    np.testing.assert_allclose(action2[:, :1].numpy(), expected["eval_action_acc_step2"], atol=1e-5)
    with pytest.raises(WeightsError, match="Gaussian"):
        load_drive_policies(make_learner("td3").networks, checkpoint)
