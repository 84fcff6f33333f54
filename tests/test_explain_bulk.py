"""Bulk explanation: `drivex explain DIR_OR_FILES... --out DIR`, its summary rows and its overview page."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bad_inputs import write_avi

from drivex.errors import DrivexError
from drivex.explain.bulk import ClipSummary, clip_names, find_videos, write_summaries
from drivex.report.footage import write_index


def drivex(*args, cwd=None) -> subprocess.CompletedProcess:
    env = dict(os.environ, RERUN_ANALYTICS="0", PYTHONPATH=str(Path(__file__).parents[1]))
    return subprocess.run([sys.executable, "-m", "drivex.cli.main", *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=300, cwd=cwd)


def test_find_videos_searches_folders_and_keeps_given_files(tmp_path):
    for rel in ("a/1.mp4", "a/b/2.AVI", "a/.hidden/3.mp4", "a/notes.txt", "a/.4.mp4", "c.bin"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes(b"x")
    found = find_videos([tmp_path / "a", tmp_path / "c.bin", tmp_path / "a" / "1.mp4"])
    assert [p.relative_to(tmp_path).as_posix() for p in found] == ["a/1.mp4", "a/b/2.AVI", "c.bin"]
    (tmp_path / "empty").mkdir()
    with pytest.raises(DrivexError, match="no videos in this folder"):
        find_videos([tmp_path / "empty"])


def test_clip_names_are_distinct_and_safe():
    names = clip_names([Path("x/day 1.mp4"), Path("y/day 1.mp4"), Path("z/clip.avi"), Path("z/clip.mp4")])
    assert names == ["x_day_1", "y_day_1", "z_clip", "z_clip-2"]
    assert clip_names([Path("第2天.mp4"), Path("Straße 7.mp4"), Path("a/★.mp4"), Path("Mu\u0308ller.mp4")]) == [
        "第2天", "Straße_7", "clip", "Müller"]


def _rows() -> list[ClipSummary]:
    return [ClipSummary("low", "low.mp4", duration_s=2.0, steps=12, max_score=0.2, max_score_s=1.0,
                        recording="clips/low.rrd"),
            ClipSummary("bad", "bad.mp4", status="failed", error="bad.mp4: cannot decode video"),
            ClipSummary("high", "high.mp4", duration_s=3.0, steps=18, first_alarm_s=1.5, max_score=0.9,
                        max_score_s=2.0, recording="clips/high.rrd")]


def test_summaries_sorted_by_max_score_and_failed_rows_kept(tmp_path):
    write_summaries(tmp_path, _rows(), {"threshold": 0.5})
    table = list(csv.DictReader((tmp_path / "summary.csv").open()))
    assert [r["clip"] for r in table] == ["high", "low", "bad"]
    assert table[0]["first_alarm_s"] == "1.5" and table[1]["first_alarm_s"] == ""
    assert table[2]["status"] == "failed" and "cannot decode" in table[2]["error"]
    assert "domain_shift" not in table[0]  # no run gave one
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["clips"] == 3 and doc["failed"] == 1 and doc["rows"][0]["max_score"] == 0.9


def test_a_further_value_becomes_a_column_without_other_changes(tmp_path):
    rows = _rows()
    rows[0].extra["domain_shift"] = 0.31
    write_summaries(tmp_path, rows)
    table = list(csv.DictReader((tmp_path / "summary.csv").open()))
    assert list(table[0])[-1] == "domain_shift"
    assert {r["clip"]: r["domain_shift"] for r in table} == {"high": "", "low": "0.31", "bad": ""}
    assert json.loads((tmp_path / "summary.json").read_text())["columns"][-1] == "domain_shift"
    rows[0].extra["crop"] = {"x": 0, "y": 70, "width": 960, "height": 400}
    write_summaries(tmp_path, rows)
    table = {r["clip"]: r for r in csv.DictReader((tmp_path / "summary.csv").open())}
    assert table["low"]["crop"] == "x=0 y=70 width=960 height=400" and table["high"]["crop"] == ""
    page = write_index(tmp_path, rows, "t", 0.5).read_text()
    assert "domain_shift: 0.310" in page and "crop: x=0 y=70 width=960 height=400" in page


def test_index_lists_clips_by_max_score_with_the_open_command(tmp_path):
    page = write_index(tmp_path, _rows(), "day one", 0.5).read_text()
    assert page.index("<b>high</b>") < page.index("<b>low</b>") < page.index("failed: bad.mp4")
    assert "<code>rerun clips/high.rrd</code>" in page and "3 clips, 1 with an alarm" in page


@pytest.fixture(scope="module")
def footage(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("footage")
    write_avi(root / "road" / "a.avi", n=8, size_wh=(96, 54))
    write_avi(root / "road" / "b.avi", n=6, size_wh=(120, 50))
    (root / "road" / "broken.mp4").write_text("not a video\n")
    return root


def test_bulk_explain_end_to_end(footage, tmp_path):
    out = tmp_path / "explained"
    res = drivex("explain", footage / "road", "--out", out, "--quiet")
    # One clip failed: reported, the others explained, exit status 2 with one line naming it.
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr[-2000:]
    err = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(err) == 2 and "1 of 3 clips failed" in err[1] and "broken" in err[1]
    # and one warning for the clips unlike anything the model was trained on (these test patterns are)
    assert "2 of 3 clips are far outside what the model was trained on" in err[0] and "a, b" in err[0]
    assert "2 of 3 clips explained" in res.stdout and str(out / "index.html") in res.stdout
    table = list(csv.DictReader((out / "summary.csv").open()))
    assert sorted(r["clip"] for r in table) == ["a", "b", "broken"]
    ok = [r for r in table if r["status"] == "ok"]
    assert [float(r["max_score"]) for r in ok] == sorted((float(r["max_score"]) for r in ok), reverse=True)
    by_clip = {r["clip"]: r for r in table}
    assert by_clip["a"]["steps"] == "8" and by_clip["b"]["steps"] == "6"
    assert float(by_clip["a"]["duration_s"]) == pytest.approx(8 / 6, abs=0.01)
    assert by_clip["broken"]["status"] == "failed" and "cannot decode" in by_clip["broken"]["error"]
    # a is 16:9, cut to the bundled model's 2.4:1 (its middle 96x40 rows); b is 2.4:1 already, so uncut
    assert by_clip["a"]["crop"] == "x=0 y=7 width=96 height=40" and by_clip["b"]["crop"] == ""
    rows = {r["clip"]: r for r in json.loads((out / "summary.json").read_text())["rows"]}
    assert rows["a"]["crop"] == {"x": 0, "y": 7, "width": 96, "height": 40} and rows["b"].get("crop") is None
    assert all(float(r["domain_shift"]) > 1.5 for r in ok)
    for r in ok:
        for name in ("recording", "timeline", "thumbnail"):
            assert (out / r[name]).stat().st_size > 0, (r["clip"], name)
    png = (out / by_clip["a"]["timeline"]).read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    import cv2

    thumb = cv2.imread(str(out / by_clip["b"]["thumbnail"]))
    assert thumb.shape[1] == 320 and abs(thumb.shape[0] - round(50 * 320 / 120)) <= 1
    from rerun.chunk import RrdReader

    entities = {str(ch.entity_path) for ch in RrdReader(str(out / by_clip["a"]["recording"])).stream()}
    assert "/score/accident" in entities and "/video/frame" in entities
    page = (out / "index.html").read_text()
    first, second = (r["clip"] for r in ok)
    assert page.index(f"<b>{first}</b>") < page.index(f"<b>{second}</b>") < page.index("failed:")
    assert f"rerun clips/{first}.rrd" in page
    assert not [p for p in out.rglob(".*")]  # no temporary file left

    # A folder that is not empty is kept unless --force.
    again = drivex("explain", footage / "road" / "a.avi", "--out", out, "--quiet")
    assert again.returncode == 2 and "--force" in again.stderr and (out / "clips" / "b.rrd").exists()
    # With --force the clip given again is replaced and the earlier clips keep their rows (same model and
    # threshold); with another threshold the summaries list only this run's clips.
    again = drivex("explain", footage / "road" / "a.avi", "--out", out, "--quiet", "--force")
    assert again.returncode == 0, again.stderr[-2000:]
    assert sorted(r["clip"] for r in csv.DictReader((out / "summary.csv").open())) == ["a", "b", "broken"]
    assert json.loads((out / "summary.json").read_text())["clips"] == 3
    assert "<b>b</b>" in (out / "index.html").read_text()
    # Another video of the same name is another clip: its own name, a's recording and row untouched.
    other = tmp_path / "elsewhere" / "a.avi"
    other.parent.mkdir()
    shutil.copy(footage / "road" / "b.avi", other)
    before = (out / "clips" / "a.rrd").read_bytes()
    again = drivex("explain", other, "--out", out, "--quiet", "--force")
    assert again.returncode == 0, again.stderr[-2000:]
    rows = {r["clip"]: r for r in csv.DictReader((out / "summary.csv").open())}
    assert sorted(rows) == ["a", "a-2", "b", "broken"] and (out / "clips" / "a.rrd").read_bytes() == before
    assert rows["a-2"]["video"] == str(other) and rows["a"]["video"] == str(footage / "road" / "a.avi")
    # ... and given again, it keeps that name (its own row and recording replaced)
    again = drivex("explain", other, "--out", out, "--quiet", "--force")
    assert sorted(r["clip"] for r in csv.DictReader((out / "summary.csv").open())) == ["a", "a-2", "b", "broken"]
    again = drivex("explain", footage / "road" / "a.avi", "--out", out, "--quiet", "--force", "--threshold", "0.3")
    assert again.returncode == 0, again.stderr[-2000:]
    assert [r["clip"] for r in csv.DictReader((out / "summary.csv").open())] == ["a"]
    # other settings leave the earlier rows out of the summaries, not their names: b's recording stays b's
    before = (out / "clips" / "b.rrd").read_bytes()
    other_b = tmp_path / "elsewhere" / "b.avi"
    shutil.copy(footage / "road" / "b.avi", other_b)
    again = drivex("explain", other_b.name, "--out", out, "--quiet", "--force", "--threshold", "0.2",
                   cwd=other_b.parent)
    assert again.returncode == 0, again.stderr[-2000:]
    assert [r["clip"] for r in csv.DictReader((out / "summary.csv").open())] == ["b-2"]
    assert (out / "clips" / "b.rrd").read_bytes() == before
    assert json.loads((out / "summary.json").read_text())["rows"][0]["video"] == str(other_b)  # whatever the cwd


def test_bulk_needs_out_and_refuses_single_video_options(footage, tmp_path):
    res = drivex("explain", footage / "road")
    assert res.returncode == 2 and "--out DIR" in res.stderr and res.stderr.count("\n") == 1
    res = drivex("explain", footage / "road", "--out", tmp_path / "o", "--annotations", footage)
    assert res.returncode == 2 and "--annotations takes one video" in res.stderr
    assert not (tmp_path / "o").exists()


def test_peak_tracker_keeps_the_highest_scoring_record():
    from test_viewers_synth import make_records

    from drivex.explain.bulk import PeakTracker

    records = make_records(10, video=False)
    tracker = PeakTracker()
    for r in records:
        tracker.update(r)
    times, scores = tracker.arrays
    assert tracker.peak.score == max(r.score for r in records) and scores.shape == times.shape == (10,)
    assert np.all(np.diff(times) > 0)


def test_names_beside_keep_each_videos_name_and_give_others_their_own(tmp_path):
    from drivex.explain.bulk import names_beside

    old_a, new_a, c = tmp_path / "y" / "a.avi", tmp_path / "x" / "a.avi", tmp_path / "c.avi"
    earlier = [ClipSummary(clip="a", video=str(old_a)), ClipSummary(clip="b", video=str(tmp_path / "b.avi"))]
    # the new a comes first and must not take the name the old a (explained again) keeps; c's recording is there
    names, kept = names_beside([new_a, old_a, c], ["a", "a", "c"], earlier, recordings=["c"])
    assert names == ["a-2", "a", "c-2"] and [r.clip for r in kept] == ["b"]
