"""Rerun recordings of explanation records and training curves."""

from __future__ import annotations

import os
import shutil
import subprocess
from collections import Counter
from pathlib import Path

import pytest

os.environ["RERUN_ANALYTICS"] = "0"

from rerun.chunk import RrdReader  # noqa: E402
from test_viewers_synth import make_records  # noqa: E402

from drivex.explain.records import GroundTruth  # noqa: E402
from viewers import blueprint as bp  # noqa: E402
from viewers.rerun_log import ExplanationLogger, log_records, summarize_scores, summary  # noqa: E402
from viewers.train_log import TrainingCurveLogger, series_path  # noqa: E402

RERUN = shutil.which("rerun")


def rows_per_entity(path: Path) -> tuple[Counter, Counter]:
    """(temporal rows, static rows) per entity path of the recording store."""
    temporal, static = Counter(), Counter()
    for ch in RrdReader(path).stream():
        (static if ch.is_static else temporal)[str(ch.entity_path).lstrip("/")] += ch.num_rows
    return temporal, static


def verify(path: Path) -> None:
    if RERUN is None:
        pytest.skip("rerun CLI not on PATH")
    out = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, RERUN_ANALYTICS="0"))
    assert out.returncode == 0, out.stderr
    assert "verified without error" in out.stdout + out.stderr


def test_recording_rows_blueprint_and_verify(tmp_path):
    recs = make_records(30, gt=False, hazard=True)
    path = tmp_path / "x.rrd"
    s = log_records(recs, path, ground_truth=GroundTruth(toa_s=0.7, label=1))
    assert path.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    verify(path)
    temporal, static = rows_per_entity(path)
    n = len(recs)
    for entity in [bp.FRAME, *(bp.map_path(m) for m in bp.MAPS), bp.PREDICTED, "score/accident",
                   "score/threshold"]:
        assert temporal[entity] == n, entity
    assert bp.GROUND_TRUTH not in temporal and bp.GROUND_TRUTH not in static
    assert temporal[bp.HAZARD] == n - n // 3  # the hazard box appears at step n // 3 and stays
    for m in bp.MAPS:
        assert static[bp.map_path(m)] == 1  # the Transform3D scale
    assert temporal["score/first_alarm"] == 1 and temporal["score/accident_time"] == 1
    assert static["score/accident"] == static["score/first_alarm"] == 1
    reader = RrdReader(path)
    assert len(reader.blueprints()) == 1
    assert s["first_alarm_s"] is not None and s["tta_s"] == pytest.approx(max(0.7 - s["first_alarm_s"], 0))


def test_hazard_detector_map_logged_with_its_view_only_for_runs_that_have_one(tmp_path):
    with_detector, without = tmp_path / "d.rrd", tmp_path / "n.rrd"
    log_records(make_records(8, video=False, detector=True), with_detector, detector=True)
    log_records(make_records(8, video=False), without)
    verify(with_detector)
    temporal, static = rows_per_entity(with_detector)
    assert temporal[bp.map_path(bp.DETECTOR)] == 8 and static[bp.map_path(bp.DETECTOR)] == 1
    temporal, static = rows_per_entity(without)
    assert bp.map_path(bp.DETECTOR) not in temporal and bp.map_path(bp.DETECTOR) not in static
    titles = [v.name for v in bp.explanation_blueprint(detector=True).root_container.contents[1].contents]
    assert titles == ["Bottom-up", "Top-down", "Fused", "Hazard detector"]
    assert len(bp.explanation_blueprint().root_container.contents[1].contents) == 3


def test_ground_truth_fixation_logged_only_when_present(tmp_path):
    recs = make_records(6, gt=True, video=False)
    path = tmp_path / "gt.rrd"
    log_records(recs, path)
    temporal, _ = rows_per_entity(path)
    assert temporal[bp.GROUND_TRUTH] == 6 and temporal[bp.FRAME] == 6


def test_size_budget_10s_at_30fps(tmp_path):
    """A 10 s, 30 fps clip (300 steps of 960x540 frames) stays under 30 MB."""
    path = tmp_path / "big.rrd"
    log_records(make_records(300, gt=True, hazard=True), path)
    size = path.stat().st_size
    assert size < 30e6, f"{size / 1e6:.1f} MB"
    assert size / 300 < 100e3


def test_error_leaves_no_file(tmp_path):
    path = tmp_path / "x.rrd"
    recs = make_records(3, video=False)
    with pytest.raises(RuntimeError), ExplanationLogger(path) as logger:
        logger.log_record(recs[0])
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_frame_size_change_is_an_error(tmp_path):
    a = make_records(1, video=False)[0]
    b = make_records(1, video=True)[0]
    with ExplanationLogger(tmp_path / "x.rrd") as logger:
        logger.log_record(a)
        with pytest.raises(ValueError, match="size changed"):
            logger.log_record(b)


def test_logger_needs_a_sink():
    with pytest.raises(ValueError):
        ExplanationLogger()


def test_summary_values():
    s = summarize_scores([0.0, 0.5, 1.0, 1.5], [0.1, 0.6, 0.4, 0.9], threshold=0.5, toa_s=1.2)
    assert s["first_alarm_s"] == 0.5 and s["first_alarm_step"] == 1
    assert s["max_score"] == 0.9 and s["max_score_s"] == 1.5
    assert s["tta_s"] == pytest.approx(0.7)
    late = summarize_scores([0.0, 1.0], [0.1, 0.7], toa_s=0.5)
    assert late["tta_s"] == 0.0
    none = summarize_scores([0.0, 1.0], [0.1, 0.2], toa_s=0.5)
    assert none["first_alarm_s"] is None and none["tta_s"] is None and none["max_score"] == 0.2
    assert summarize_scores([], [])["max_score"] is None
    assert summary(make_records(4, video=False))["steps"] == 4


def test_training_curves(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    with TrainingCurveLogger(run) as t:
        for step in range(20):
            t.log_scalars(step, {"critic": 1.0 / (step + 1), "actor": -0.1 * step, "alpha": 0.2,
                                 "policy_accident": 0.5, "policy_fixation": 0.3, "autoencoder": 0.01})
            if step % 5 == 0:
                t.log_scalars(step, {"val/AP": step / 20, "val/mTTA": float("nan")})
    path = run / "train.rrd"
    verify(path)
    temporal, static = rows_per_entity(path)
    assert temporal["losses/critic"] == 20 and temporal["val/AP"] == 4 and "val/mTTA" not in temporal
    assert static["losses/alpha"] == 1
    assert len(RrdReader(path).blueprints()) == 1
    assert series_path("critic") == "losses/critic" and series_path("lr") == "charts/lr"
    assert series_path("val/AP") == "val/AP"


def test_an_ensembles_members_get_their_own_score_lines(tmp_path):
    """An ensemble's record keeps each member's score: each becomes a styled series under score/, and the
    summary gives each member's highest; one agent's records log no member lines."""
    import dataclasses

    from viewers.app import numbers_markdown

    recs = [dataclasses.replace(r, member_scores=(r.score * 0.5, min(1.0, r.score * 1.5)))
            for r in make_records(8, video=False)]
    path = tmp_path / "ens.rrd"
    s = log_records(recs, path)
    temporal, static = rows_per_entity(path)
    for k in (1, 2):
        assert temporal[f"score/members/{k}"] == 8 and static[f"score/members/{k}"] == 1
    assert s["member_max_scores"] == pytest.approx([max(r.member_scores[0] for r in recs),
                                                    max(r.member_scores[1] for r in recs)])
    assert "members (2)" in numbers_markdown(recs[3], 0.5)
    single = tmp_path / "one.rrd"
    assert "member_max_scores" not in log_records(make_records(4, video=False), single)
    assert not [e for e in rows_per_entity(single)[0] if e.startswith("score/members")]
    assert "members" not in numbers_markdown(make_records(2, video=False)[1], 0.5)
