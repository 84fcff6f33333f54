"""Runs load for acting only (no optimisers, targets or torch._dynamo), and decoding runs ahead in a thread."""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading

import pytest
import torch

from drivex.agents import zero_lstm_state
from drivex.agents.policy import Policy
from drivex.errors import DrivexError
from drivex.explain.runner import BUNDLED_RUN
from drivex.io.prefetch import prefetch
from drivex.runs import load_run


def test_policy_acts_as_the_learner():
    policy_run = load_run(BUNDLED_RUN)
    full_run = load_run(BUNDLED_RUN, inference=False)
    assert isinstance(policy_run.learner, Policy) and not hasattr(policy_run.learner, "critic_optimiser")
    assert hasattr(full_run.learner, "critic_optimiser")
    dim = policy_run.learner.config.network.dim_state
    states = torch.randn(3, dim, generator=torch.Generator().manual_seed(0))
    lstm = zero_lstm_state(3, policy_run.learner.config.network.hidden)
    a1, l1 = policy_run.learner.act(states, lstm)
    a2, l2 = full_run.learner.act(states, lstm, explore=False)
    assert torch.equal(a1, a2) and torch.equal(l1.h, l2.h)
    with pytest.raises(DrivexError, match="does not explore"):
        policy_run.learner.act(states, lstm, explore=True)


def test_loading_for_inference_imports_no_dynamo():
    code = ("import sys; from drivex.runs import load_run; from drivex.explain.runner import BUNDLED_RUN; "
            "load_run(BUNDLED_RUN); print('torch._dynamo' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", out.stderr


def test_precision_field_defaults_for_old_runs(tmp_path):
    # a recipe.yaml that predates train.precision loads, in fp32 unless asked otherwise
    old = tmp_path / "old_run"
    shutil.copytree(BUNDLED_RUN, old)
    recipe = (old / "recipe.yaml").read_text()
    (old / "recipe.yaml").write_text("".join(ln for ln in recipe.splitlines(keepends=True)
                                             if not ln.strip().startswith("precision:")))
    assert "precision" not in (old / "recipe.yaml").read_text()
    assert load_run(old).observer.precision == "fp32"
    assert load_run(old, precision="bf16").observer.precision == "bf16"
    with pytest.raises(DrivexError, match="unknown precision"):
        load_run(old, precision="int8")


def test_prefetch_keeps_order_and_runs_ahead():
    produced = []

    def items():
        for i in range(6):
            produced.append(i)
            yield i

    it = prefetch(items(), depth=2)
    assert next(it) == 0
    for _ in range(50):  # the producer fills the queue while the consumer holds item 0
        if len(produced) >= 3:
            break
        threading.Event().wait(0.01)
    assert len(produced) >= 3
    assert list(it) == [1, 2, 3, 4, 5]


def test_prefetch_raises_the_producers_error_and_stops_on_close():
    def failing():
        yield 1
        raise ValueError("bad frame 2")

    it = prefetch(failing())
    assert next(it) == 1
    with pytest.raises(ValueError, match="bad frame 2"):
        next(it)

    stopped = threading.Event()

    def endless():
        try:
            i = 0
            while True:
                yield i
                i += 1
        finally:
            stopped.set()

    it = prefetch(endless(), depth=1)
    assert next(it) == 0
    it.close()
    assert not any(t.name == "drivex-prefetch" and t.is_alive() for t in threading.enumerate()) or stopped.wait(5)
    with pytest.raises(ValueError):
        list(prefetch([], depth=0))


def test_the_apps_example_clip_says_why_a_run_has_none(tmp_path):
    """`drivex app RUN` plays an accident clip of the run's data; where there is none, one line says why."""
    from types import SimpleNamespace

    from dada_fixture import make_dada

    from drivex.explain.runner import _example_video

    def example(data):
        return _example_video(SimpleNamespace(path=tmp_path / "run", meta={} if data is None else {"data": str(data)}))

    data = make_dada(tmp_path / "d")
    video, _ = example(data)
    assert video.name == "002.avi"  # the testing split's accident clip
    (data / "testing" / "testing.txt").write_text("")
    for where, said in ((None, "does not say where its data is"), (tmp_path / "gone", "is not on this machine"),
                        (data, "has no testing clips"), (tmp_path / "empty", "no example clip")):
        if where == tmp_path / "empty":
            where.mkdir()
        with pytest.raises(DrivexError, match=said) as e:
            example(where)
        assert "pass a VIDEO" in str(e.value) and "\n" not in str(e.value)
