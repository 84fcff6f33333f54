"""Training on torch.distributed: sharding, gradient averaging, and a 2-process gloo torchrun run.

The torchrun test trains the tiny recipe of test_train_cli three times: one process with seeds 0 and
1, and two processes (gloo) with seed 0. A 2-process run is another draw of the same training (each
rank sees half the clips, with its own exploration noise and replay sampling), so "the same metrics
within noise" is checked against the seed-to-seed noise of one process: each training-side metric of
the last epoch (mean reward, critic loss, accident auxiliary loss; averages over every update of the
epoch, unlike the 4-clip validation AP, which jumps between 0.19 and 0.81 f-AUC across seeds here) must
lie within the single-process seeds' range widened by s = max(their spread, 30 % of their mean).
The 30 % floor: over three single-process and two 2-process runs of this config the critic loss
ranged 0.29-0.38 (27 % of its mean), the reward 3.21-3.63 and the accident loss 0.70-0.76; two seeds
can agree closely by chance, and the floor keeps that from failing a correct run. A broken
all-reduce shows elsewhere and exactly: every epoch logs ``dist/replicas_differ``, the spread of a
parameter checksum over ranks, which must be 0 (the replicas stay bit-identical). The runs play every
clip at phase 0 (``train.phase_jitter=false``): the band was measured that way, and random phases are
a second source of run-to-run spread that has nothing to do with the process count.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import torch
from test_train_cli import TINY as TINY_CLI
from test_train_cli import drivex, tiny_data  # noqa: F401  (tiny_data is a fixture)

from drivex.distributed import DistContext, average_gradients, env_rank, is_distributed

METRICS = ("train/reward", "losses/critic", "losses/accident_aux")
TINY = [*TINY_CLI, "--set", "train.phase_jitter=false"]


def test_shard_pads_and_splits_like_distributed_sampler():
    items = list(range(7))
    shards = [DistContext(rank=r, world_size=3).shard(items) for r in range(3)]
    assert [len(s) for s in shards] == [3, 3, 3]  # padded to 9 with the first items
    assert sorted(x for s in shards for x in s) == sorted(items + [0, 1])
    assert DistContext().shard(items) == items


def test_single_process_is_untouched():
    assert not is_distributed() and env_rank() == 0
    p = torch.nn.Parameter(torch.ones(3))
    p.grad = torch.full((3,), 2.0)
    average_gradients(torch.optim.SGD([p], lr=0.1))
    assert torch.equal(p.grad, torch.full((3,), 2.0))
    ctx = DistContext()
    assert ctx.all_true(True) and not ctx.all_true(False) and ctx.gather(5) == [5]


def _torchrun(*args):
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2", "-m", "drivex",
           *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, RERUN_ANALYTICS="0"))


def _rows(run) -> list[dict]:
    return [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]


def test_two_process_gloo_training_matches_one_process(tiny_data, tmp_path):  # noqa: F811
    one = tmp_path / "one_s0"
    res = drivex("train", "--data", tiny_data, "--out", one, "--set", "train.epochs=2", *TINY, "--quiet")
    assert res.returncode == 0, res.stderr
    weights = ["--set", f"saliency.weights={one / 'saliency.pt'}"]
    one_s1 = tmp_path / "one_s1"
    res = drivex("train", "--data", tiny_data, "--out", one_s1, "--set", "train.epochs=2", "--set", "seed=1",
                 *TINY, *weights, "--quiet")
    assert res.returncode == 0, res.stderr
    two = tmp_path / "two"
    res = _torchrun("train", "--data", tiny_data, "--out", two, "--set", "train.epochs=2", *TINY, *weights, "--quiet")
    assert res.returncode == 0, res.stderr[-2000:]

    rows = _rows(two)
    assert [r["epoch"] for r in rows] == [1, 2]
    assert all(r["dist/world_size"] == 2 and r["dist/replicas_differ"] == 0.0 for r in rows)
    assert 0.0 <= rows[-1]["val/ap"] <= 1.0
    assert _rows(one)[-1]["dist/world_size"] == 1
    # rank 0 alone wrote the run; rank 1 only its resume file
    assert sorted(p.name for p in two.iterdir()) == sorted(
        ["agent_best.pt", "agent_last.pt", "domain.npz", "metrics.jsonl", "recipe.yaml", "saliency.pt",
         "state_last.pt", "state_last.rank1.pt", "train.rrd"])
    assert res.stdout.count("best epoch") == 1

    singles = [_rows(one)[-1], _rows(one_s1)[-1]]
    for name in METRICS:
        values = [r[name] for r in singles]
        lo, hi = min(values), max(values)
        slack = max(hi - lo, 0.3 * abs(sum(values) / 2))
        assert lo - slack <= rows[-1][name] <= hi + slack, (name, values, rows[-1][name])

    # --resume under torchrun continues the run; one process cannot resume a 2-process run
    res = _torchrun("train", "--data", tiny_data, "--out", two, "--set", "train.epochs=3", *TINY, *weights, "--quiet",
                    "--resume")
    assert res.returncode == 0, res.stderr[-2000:]
    assert [r["epoch"] for r in _rows(two)] == [1, 2, 3]
    res = drivex("train", "--data", tiny_data, "--out", two, "--set", "train.epochs=4", *TINY, *weights, "--quiet",
                 "--resume")
    assert res.returncode == 2 and "2 process(es)" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.skipif(sys.platform != "linux", reason="torchrun test runs on Linux CI")
def test_python_dash_m_drivex_works():
    out = subprocess.run([sys.executable, "-m", "drivex", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and "drivex" in out.stdout


def test_two_process_train_saliency_uses_ddp(tiny_data, tmp_path):  # noqa: F811
    out = tmp_path / "g"
    res = _torchrun("train-saliency", tiny_data, "--out", out, "--input-shape", "96", "160", "--epochs", "1",
                    "--interval", "5")
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.count("weights:") == 1  # rank 0 alone reports and writes
    assert json.loads((out / "config.json").read_text())["world_size"] == 2
    assert len((out / "metrics.jsonl").read_text().splitlines()) == 1
    assert (out / "best.pt").exists() and (out / "state.pt").exists()
