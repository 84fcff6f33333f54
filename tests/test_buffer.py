"""Replay buffer: consistent fields, wrap-around, seeded sampling and resume."""

import pytest
import torch

from drivex.agents.buffer import ReplayBuffer, Transition, field_shapes


def indexed_transitions(start: int, n: int, dim_state=4, dim_lstm=3) -> Transition:
    """Transitions whose every field encodes its index i (start <= i < start + n)."""
    shapes = field_shapes(dim_state, 3, dim_lstm)
    index = torch.arange(start, start + n, dtype=torch.float32)
    fields = {name: index.reshape(n, *([1] * len(shape))).expand(n, *shape).clone()
              for name, shape in shapes.items()}
    return Transition(**fields)


def make_buffer(capacity=10, **kwargs):
    return ReplayBuffer(capacity, dim_state=4, dim_action=3, dim_lstm=3, **kwargs)


def test_sample_fields_agree():
    buffer = make_buffer(capacity=100)
    buffer.add(indexed_transitions(0, 30))
    sample = buffer.sample(64)
    index = sample.reward
    for name, value in zip(Transition._fields, sample, strict=True):
        assert torch.equal(value.reshape(64, -1), index.reshape(64, 1).expand_as(value.reshape(64, -1))), name
    assert index.min() >= 0 and index.max() < 30


def test_wraps_around_and_keeps_newest():
    buffer = make_buffer(capacity=10)
    buffer.add(indexed_transitions(0, 7))
    buffer.add(indexed_transitions(7, 7))
    assert len(buffer) == 10
    seen = set(buffer.sample(500).reward.long().tolist())
    assert seen == set(range(4, 14))


def test_seeded_sampling_is_reproducible():
    a, b = make_buffer(seed=3), make_buffer(seed=3)
    for buffer in (a, b):
        buffer.add(indexed_transitions(0, 10))
    assert torch.equal(a.sample(16).reward, b.sample(16).reward)


def test_state_dict_stores_filled_part_and_resumes_exactly():
    buffer = make_buffer(capacity=50, seed=1)
    buffer.add(indexed_transitions(0, 12))
    buffer.sample(5)
    state = buffer.state_dict()
    assert state["fields"]["state"].shape == (12, 4)
    other = make_buffer(capacity=50, seed=99)
    other.load_state_dict(state)
    assert torch.equal(buffer.sample(8).reward, other.sample(8).reward)
    buffer.add(indexed_transitions(12, 3))
    other.add(indexed_transitions(12, 3))
    assert torch.equal(buffer.sample(8).state, other.sample(8).state)


def test_fp16_states_come_back_as_float32():
    buffer = make_buffer(states_fp16=True)
    buffer.add(indexed_transitions(0, 5))
    assert buffer.storage["state"].dtype == torch.float16
    assert buffer.sample(4).state.dtype == torch.float32


def test_wrong_shape_is_rejected():
    buffer = make_buffer()
    good = indexed_transitions(0, 2)
    with pytest.raises(ValueError, match="next_fixation_xy"):
        buffer.add(good._replace(next_fixation_xy=torch.zeros(2, 3)))


def test_a_state_saved_before_committed_labels_resumes_with_none_known():
    old = make_buffer()
    old.add(indexed_transitions(1, 4))
    state = old.state_dict()
    del state["fields"]["committed_s"]  # what drivex saved before it stored the field
    new = make_buffer()
    new.load_state_dict(state)
    assert len(new) == 4
    assert torch.equal(new.storage["committed_s"][:4], torch.zeros(4))
    assert torch.equal(new.storage["time_s"][:4], old.storage["time_s"][:4])
