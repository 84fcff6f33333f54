"""State bounds: fitted per dimension, saved and loaded, applied by the inference policy only."""

import numpy as np
import pytest
import torch

from drivex.agents import zero_lstm_state
from drivex.agents.bounds import StateBounds, fit_state_bounds, load_state_bounds
from drivex.agents.config import NetworkConfig, TD3Config
from drivex.agents.policy import Policy
from drivex.errors import WeightsError


def test_bounds_are_the_training_percentiles_per_dimension(tmp_path):
    rng = np.random.default_rng(0)
    states = np.stack([rng.normal(0, 1, 1000), rng.uniform(10, 20, 1000), np.full(1000, 3.0)], axis=1)
    b = fit_state_bounds(states, 5.0)
    np.testing.assert_allclose(b.lo, np.percentile(states, 5, axis=0), rtol=1e-6)
    np.testing.assert_allclose(b.hi, np.percentile(states, 95, axis=0), rtol=1e-6)
    assert b.dim == 3 and b.n_states == 1000 and b.lo[2] == b.hi[2] == 3.0
    full = fit_state_bounds(states, 0.0)
    np.testing.assert_allclose(full.lo, states.min(0), rtol=1e-6)
    x = torch.tensor([[-10.0, 15.0, 0.0], [0.1, 100.0, 3.0]])
    clamped = b.clamp(x)
    assert clamped[0, 0] == pytest.approx(float(b.lo[0])) and clamped[0, 1] == 15.0 and clamped[0, 2] == 3.0
    assert clamped[1, 0] == pytest.approx(0.1) and clamped[1, 1] == pytest.approx(float(b.hi[1]))
    b.save(tmp_path / "b.npz")
    again = load_state_bounds(tmp_path / "b.npz")
    np.testing.assert_array_equal(again.lo, b.lo) and np.testing.assert_array_equal(again.hi, b.hi)
    assert (again.percentile, again.n_states) == (5.0, 1000)
    assert load_state_bounds(tmp_path / "none.npz") is None
    assert [p.name for p in tmp_path.iterdir()] == ["b.npz"]  # written through a temporary, nothing left over


@pytest.mark.parametrize("states, percentile", [(np.zeros((1, 3)), 5.0), (np.zeros(10), 5.0),
                                                (np.zeros((10, 3)), 50.0), (np.zeros((10, 3)), -1.0)])
def test_bad_fits_are_refused(states, percentile):
    with pytest.raises(ValueError):
        fit_state_bounds(states, percentile)


def test_a_damaged_bounds_file_is_one_error(tmp_path):
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(WeightsError, match="not a state-bounds file"):
        load_state_bounds(tmp_path / "junk.npz")
    np.savez(tmp_path / "swapped.npz", lo=np.ones(3, np.float32), hi=np.zeros(3, np.float32), percentile=5.0,
             n_states=10)
    with pytest.raises(WeightsError, match="lo <= hi"):
        load_state_bounds(tmp_path / "swapped.npz")


def test_the_policy_acts_on_bounded_inputs_only_when_it_has_bounds():
    torch.manual_seed(0)
    policy = Policy("td3", TD3Config(network=NetworkConfig(dim_state=6)))
    state = torch.randn(4, 6) * 10.0
    lstm = zero_lstm_state(4)
    free, _ = policy.act(state, lstm)
    bounds = StateBounds(np.full(6, -1.0, np.float32), np.full(6, 1.0, np.float32), 5.0, 100)
    policy.bounds = bounds
    bounded, _ = policy.act(state, lstm)
    policy.bounds = None
    expected, _ = policy.act(state.clamp(-1.0, 1.0), lstm)
    torch.testing.assert_close(bounded, expected)
    assert not torch.allclose(bounded, free)
    inside = state.clamp(-1.0, 1.0)
    policy.bounds = bounds
    torch.testing.assert_close(policy.act(inside, lstm)[0], expected)  # inputs inside the bounds are unchanged
