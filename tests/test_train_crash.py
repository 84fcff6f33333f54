"""Crash-safe training, proven: `drivex train` killed with SIGKILL at random points and resumed ends
exactly where an uninterrupted run of the same seed ends (same metrics, same weights)."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import train_fixture

TINY = [*train_fixture.TINY, "--set", "train.epochs=3", "--set", "train.log_rerun=false", "--quiet"]
KILLS = 3
SEED = 1414


def _env() -> dict:
    return dict(os.environ, RERUN_ANALYTICS="0")


def _train(data: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "drivex.cli.main", "train", "--data", str(data), "--out", str(out), *TINY, *extra]


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory) -> Path:
    return train_fixture.tiny_bench(tmp_path_factory.mktemp("crash") / "d")


def _rows(run: Path) -> list[dict]:
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in rows]


def _weights(path: Path) -> dict[str, torch.Tensor]:
    state = torch.load(path, weights_only=True)["learner"]
    return {k: v for k, v in state.items() if isinstance(v, torch.Tensor)}


def _assert_same_run(a: Path, b: Path) -> None:
    assert _rows(b) == _rows(a)
    for name in ("agent_last.pt", "agent_best.pt"):
        wa, wb = _weights(a / name), _weights(b / name)
        assert wa.keys() == wb.keys()
        assert all(torch.equal(wa[k], wb[k]) for k in wa), name


@pytest.mark.slow
def test_sigkill_at_random_points_then_resume_matches_uninterrupted(tiny_data, tmp_path):
    start = time.monotonic()
    full = subprocess.run(_train(tiny_data, tmp_path / "full"), capture_output=True, text=True, env=_env())
    assert full.returncode == 0, full.stderr[-2000:]
    duration = time.monotonic() - start
    # Kill points are drawn over the uninterrupted run's own duration (start-up, G's pretraining and all
    # epochs), seeded so a failure can be replayed; each resumed process is killed again.
    # The first kill lands just after the first epoch's state is saved (inside the second epoch).
    rng = random.Random(SEED)
    cut = tmp_path / "cut"
    kills = []
    for k in range(KILLS + 1):
        delay = rng.uniform(0.3, 1.0) * duration if k else None
        log = tmp_path / f"stderr-{k}.txt"
        with open(log, "w") as err:
            proc = subprocess.Popen(_train(tiny_data, cut, *(["--resume"] if k else [])), env=_env(),
                                    stdout=subprocess.DEVNULL, stderr=err)
        if delay is None:
            while proc.poll() is None and not (cut / "state_last.pt").exists():
                time.sleep(0.02)
        else:
            try:
                proc.wait(timeout=delay)
            except subprocess.TimeoutExpired:
                pass
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
        kills.append((None if delay is None else round(delay, 2), proc.returncode))
        if proc.returncode not in (0, -signal.SIGKILL):
            pytest.fail(f"run {k} failed: {log.read_text()[-2000:]}")
    resumed = subprocess.run(_train(tiny_data, cut, "--resume"), capture_output=True, text=True, env=_env())
    assert resumed.returncode == 0, (kills, resumed.stderr[-2000:])
    assert "Traceback" not in resumed.stderr
    assert any(code == -signal.SIGKILL for _, code in kills), f"no kill landed: {kills}"
    _assert_same_run(tmp_path / "full", cut)
    assert not list(cut.glob(".*.tmp")) and not [p for p in cut.iterdir() if p.name.startswith(".")]


def test_a_kill_between_state_and_log_loses_no_row(tiny_data, tmp_path, monkeypatch):
    """The narrowest window, hit on purpose: the state of epoch 2 is saved, its log line is not."""
    from drivex.training import agent
    from drivex.training.recipe import load_recipe

    overrides = [s for s in TINY if "=" in s and not s.startswith("--")]
    recipe = load_recipe(None, [*overrides, "train.epochs=2"])
    agent.train_agent(recipe, tiny_data, tmp_path / "full", progress=False)

    real_write = agent._write_log
    calls = []

    def crash_on_second_epoch(path, rows):
        calls.append(len(rows))
        if len(rows) == 2:
            raise KeyboardInterrupt  # stands for the kill: the process stops right here
        real_write(path, rows)

    monkeypatch.setattr(agent, "_write_log", crash_on_second_epoch)
    with pytest.raises(KeyboardInterrupt):
        agent.train_agent(recipe, tiny_data, tmp_path / "cut", progress=False)
    assert len(_rows(tmp_path / "cut")) == 1  # the log lacks epoch 2, the state has it
    monkeypatch.setattr(agent, "_write_log", real_write)
    agent.train_agent(recipe, tiny_data, tmp_path / "cut", resume=True, progress=False)
    _assert_same_run(tmp_path / "full", tmp_path / "cut")


def test_stale_temporaries_of_a_killed_run_are_removed_and_nothing_else(tmp_path):
    from drivex.training.agent import remove_stale_temporaries

    (tmp_path / "saliency").mkdir()
    stale = [tmp_path / ".state_last.pt.a1b2.pt", tmp_path / ".metrics.jsonl.x.jsonl", tmp_path / ".agent_best.pt.tmp",
             tmp_path / "saliency" / ".best.pt.q.pt", tmp_path / ".state_last.rank1.pt.c3.pt"]
    kept = [tmp_path / "metrics.jsonl", tmp_path / ".notes", tmp_path / ".train.rrd.z.rrd", tmp_path / "mine.txt"]
    for p in stale + kept:
        p.write_text("x")
    assert sorted(remove_stale_temporaries(tmp_path)) == sorted(stale)
    assert all(p.exists() for p in kept) and not any(p.exists() for p in stale)
    assert remove_stale_temporaries(tmp_path, also=("train.rrd",)) == [tmp_path / ".train.rrd.z.rrd"]


def test_starting_afresh_removes_the_old_runs_agents_and_keeps_the_rest(tmp_path):
    from drivex.training.agent import clear_run

    old = [tmp_path / n for n in ("state_last.pt", "state_last.rank1.pt", "agent_best.pt", "agent_last.pt",
                                  "agent_average.pt", "agent_epoch3.pt", "agent_epoch12.pt", "saliency.pt",
                                  "domain.npz", "state_bounds.npz")]
    kept = [tmp_path / n for n in ("metrics.jsonl", "mine.txt", "agent_mine.pt", "train.rrd")]
    (tmp_path / "eval_testing").mkdir()
    for p in old + kept + [tmp_path / "eval_testing" / "agent_epoch1.pt"]:
        p.write_text("x")
    assert sorted(clear_run(tmp_path)) == sorted(old)
    assert all(p.exists() for p in kept) and not any(p.exists() for p in old)
    assert (tmp_path / "eval_testing" / "agent_epoch1.pt").exists() and clear_run(tmp_path) == []
