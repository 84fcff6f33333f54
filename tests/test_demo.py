"""`drivex demo` end to end with the bundled model, and `drivex explain` on the real clip."""

import json
import os
import subprocess
import sys

import pytest
from conftest import REAL_CLIP

from drivex.explain.runner import BUNDLED_RUN

pytestmark = pytest.mark.skipif(not (BUNDLED_RUN / "agent_best.pt").exists(), reason="no bundled model")


def drivex(*args, timeout=900):
    return subprocess.run([sys.executable, "-m", "drivex.cli.main", *map(str, args)], capture_output=True, text=True,
                          env=dict(os.environ, RERUN_ANALYTICS="0"), timeout=timeout)


def test_bundled_model_explains_the_real_clip(tmp_path):
    out = tmp_path / "real.rrd"
    res = drivex("explain", REAL_CLIP, "--rrd", out, "--json")
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["steps"] == 56 and summary["toa_s"] is None  # 221 frames at 25 fps, every 4th
    verify = subprocess.run(["rerun", "rrd", "verify", str(out)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for chunk in RrdReader(str(out)).stream():
        rows[str(chunk.entity_path)] = rows.get(str(chunk.entity_path), 0) + chunk.num_rows
    for entity in ("/video/frame", "/video/attention/bottom_up", "/video/attention/top_down",
                   "/video/attention/fused", "/video/fixation/predicted", "/score/accident"):
        assert rows.get(entity, 0) >= 56, (entity, rows.get(entity))
    assert "/video/fixation/ground_truth" not in rows


@pytest.mark.slow
def test_demo_runs_end_to_end(tmp_path):
    res = drivex("demo", tmp_path / "demo", "--clips", "12")
    assert res.returncode == 0, res.stderr
    out = tmp_path / "demo"
    assert (out / "eval" / "report.md").exists() and (out / "eval" / "metrics.json").exists()
    assert list(out.glob("explain_*.rrd")) and "rerun " in res.stdout and "drivex app" in res.stdout
    summary = json.loads((out / "demo.json").read_text())
    assert set(summary["metrics"]) == {"drive", "classic"} and summary["explain"]["toa_s"] is not None
