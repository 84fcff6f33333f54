"""`drivex bench all`: the sections run and report measured figures (no timing is asserted)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from drivex.bench_all import bench_replay, bench_updates, format_table, hardware


def _drivex(*args):
    return subprocess.run([sys.executable, "-m", "drivex", *args], capture_output=True, text=True,
                          env=dict(os.environ, RERUN_ANALYTICS="0"))


def test_hardware_names_threads_and_versions():
    hw = hardware()
    assert hw["cores"] >= 1 and hw["torch_threads"] >= 1
    assert {"python", "torch", "numpy", "opencv", "drivex"} <= set(hw["versions"])
    assert hw["auto_precision_cpu"] in ("fp32", "bf16")


def test_replay_storage_per_million_matches_the_field_sizes():
    r = bench_replay(capacity=20_000)
    # 128-d state and next state, 3 actions, 4 x 64 LSTM, 2 fixation and 6 scalars: 523 float32 per row
    assert abs(r["fp32_states"]["storage_mb_per_million"] - 523 * 4 * 1e6 / (1 << 20)) < 1
    assert r["fp16_states"]["storage_mb_per_million"] < r["fp32_states"]["storage_mb_per_million"]


def test_updates_and_table():
    u = bench_updates(quick=True, rounds=(2, 4))
    assert u["td3_ms"] > 0 and u["sac_ms"] > 0 and u["td3_over_sac"] == u["td3_ms"] / u["sac_ms"]
    table = format_table({"hardware": hardware(), "updates": u, "replay": bench_replay(10_000)})
    assert "TD3 update / SAC update" in table and "<= 0.6" in table and "replay MiB per million" in table


def test_cli_json_and_bad_section():
    res = _drivex("bench", "all", "--only", "replay", "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert set(out) >= {"hardware", "replay", "seconds"} and "env" not in out
    res = _drivex("bench", "all", "--only", "nope")
    assert res.returncode == 2 and "unknown bench section 'nope'" in res.stderr and "Traceback" not in res.stderr
