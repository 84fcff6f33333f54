"""`drivex demo` end to end with the bundled model, and `drivex explain` on the real clip."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import DAMAGED_REAL, REAL_CLIP, SHARED_REAL

from drivex.explain.runner import BUNDLED_RUN
from drivex.metrics.accident import NEGATIVE_KINDS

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
    # 960x540 is taller than the bundled model's 2.4:1 training footage: its middle 960x400 rows are explained
    assert summary["fit"] == "crop" and summary["crop"] == {"x": 0, "y": 70, "width": 960, "height": 400}
    # real footage reads as outside the synthetic training: past the 99th percentile of held-out synthetic
    # frames on average (1.3 measured; the held-out synthetic clips of fresh seeds stay below 1.24)
    assert summary["domain_shift"] > 1.0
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


def _explain_quietly(video, out):
    env = {k: v for k, v in os.environ.items() if not k.startswith("OPENCV_")}
    return subprocess.run([sys.executable, "-m", "drivex.cli.main", "explain", str(video), "--rrd", str(out),
                           "--json", "--interval", "1"],
                          capture_output=True, text=True, env=dict(env, RERUN_ANALYTICS="0"), timeout=900)


@pytest.mark.skipif(not SHARED_REAL.is_dir(), reason="../shared/data/real is not beside the repository")
def test_explain_on_a_damaged_real_clip_warns_once(tmp_path):
    name, promised, decodes = DAMAGED_REAL[0]
    res = _explain_quietly(SHARED_REAL / name, tmp_path / "d.rrd")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["steps"] == decodes
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr  # no traceback, no second warning
    assert lines[0].startswith("drivex: warning: ") and f"only {decodes} of the {promised} frames" in lines[0]


def test_explain_on_a_chopped_clip_keeps_ffmpeg_quiet(tmp_path):
    cut = tmp_path / "cut.mp4"  # H.264 cut mid-packet: FFmpeg logs "Invalid NAL unit size" unless silenced
    data = REAL_CLIP.read_bytes()
    cut.write_bytes(data[: len(data) // 5])
    res = _explain_quietly(cut, tmp_path / "c.rrd")
    assert res.returncode == 0, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("drivex: warning: ") and "of the 221 frames" in lines[0], \
        res.stderr


@pytest.mark.slow
def test_demo_runs_end_to_end(tmp_path):
    res = drivex("demo", tmp_path / "demo", "--clips", "12")
    assert res.returncode == 0, res.stderr
    out = tmp_path / "demo"
    assert (out / "eval" / "report.md").exists() and (out / "eval" / "metrics.json").exists()
    assert list(out.glob("explain_*.rrd")) and "rerun " in res.stdout and "drivex app" in res.stdout
    summary = json.loads((out / "demo.json").read_text())
    assert set(summary["metrics"]) == {"drive", "classic", "strict", "attention", "negatives", "phases"}
    negatives = summary["metrics"]["negatives"]  # the harmless testing clips, by kind
    assert sum(negatives.get(f"{k}_clips", 0) for k in NEGATIVE_KINDS) >= 1
    assert summary["explain"]["toa_s"] is not None
    # Again with --force: the demo's outputs replaced, the earlier recording (of a benchmark since replaced) gone
    earlier = out / "explain_9_999.rrd"
    earlier.write_bytes((out / Path(summary["recording"]).name).read_bytes())
    (out / "demo.json").write_text(json.dumps({**summary, "recording": str(earlier)}))
    (out / "notes.txt").write_text("mine\n")
    res = drivex("demo", out, "--clips", "12", "--force")
    assert res.returncode == 0, res.stderr
    assert not earlier.exists() and len(list(out.glob("explain_*.rrd"))) == 1
    assert (out / "notes.txt").read_text() == "mine\n"
