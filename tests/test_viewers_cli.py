"""`drivex explain` / `drivex app` with a stand-in for the explanation runner."""

from __future__ import annotations

import importlib.machinery
import importlib.util
import json
import os
import sys
import types

import pytest
from click.testing import CliRunner

os.environ["RERUN_ANALYTICS"] = "0"

from test_viewers_synth import VIDEO, FakeSession, make_records  # noqa: E402

from drivex.errors import DrivexError  # noqa: E402
from drivex.explain.records import GroundTruth  # noqa: E402
from viewers import cli  # noqa: E402


@pytest.fixture
def fake_runner(monkeypatch):
    mod = types.ModuleType(cli.RUNNER)
    mod.__spec__ = importlib.machinery.ModuleSpec(cli.RUNNER, loader=None)
    mod.calls = []

    def explain_video(video_path, run=None, interval=None, annotations=None, precision="auto", device="cpu",
                      fit="crop", mirror=False):
        mod.calls.append((video_path, run, interval, annotations, precision, fit, mirror))
        yield from make_records(12, hazard=True)

    mod.explain_video = explain_video
    mod.load_ground_truth = lambda video, annotations: GroundTruth(toa_s=0.3, label=1)
    mod.make_session = lambda **kw: FakeSession(make_records(5, video=False))
    monkeypatch.setitem(sys.modules, cli.RUNNER, mod)
    return mod


def test_explain_writes_recording_and_json(fake_runner, tmp_path):
    out = tmp_path / "o.rrd"
    res = CliRunner().invoke(cli.explain, [str(VIDEO), "--rrd", str(out), "--interval", "5", "--annotations",
                                           str(VIDEO), "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.output)
    assert out.exists() and s["steps"] == 12 and s["rrd"] == str(out) and s["toa_s"] == 0.3
    assert s["first_alarm_s"] is not None and s["tta_s"] is not None
    assert fake_runner.calls[0][2] == 5 and fake_runner.calls[0][4] == "auto"
    assert s["process_s"] is None or s["process_s"] > 0


def test_explain_passes_precision(fake_runner, tmp_path):
    args = [str(VIDEO), "--rrd", str(tmp_path / "o.rrd"), "--precision"]
    assert CliRunner().invoke(cli.explain, args + ["fp32"]).exit_code == 0
    assert fake_runner.calls[-1][4] == "fp32"
    res = CliRunner().invoke(cli.explain, args + ["half"])
    assert res.exit_code == 2 and "half" in res.output


def test_explain_fits_by_crop_unless_told(fake_runner, tmp_path):
    args = [str(VIDEO), "--rrd", str(tmp_path / "o.rrd")]
    assert CliRunner().invoke(cli.explain, args).exit_code == 0
    assert fake_runner.calls[-1][5] == "crop"
    assert CliRunner().invoke(cli.explain, args + ["--fit", "pad"]).exit_code == 0
    assert fake_runner.calls[-1][5] == "pad"
    res = CliRunner().invoke(cli.explain, args + ["--fit", "stretch"])
    assert res.exit_code == 2 and "stretch" in res.output
    assert fake_runner.calls[-1][6] is False  # frames are flipped only when asked
    res = CliRunner().invoke(cli.explain, args + ["--mirror", "--json"])
    assert res.exit_code == 0 and fake_runner.calls[-1][6] is True and json.loads(res.output)["mirror"] is True


def test_explain_text_summary(fake_runner, tmp_path):
    res = CliRunner().invoke(cli.explain, [str(VIDEO), "--rrd", str(tmp_path / "o.rrd")])
    assert res.exit_code == 0, res.output
    assert "first alarm" in res.output and "max score" in res.output and "time to accident: n/a" in res.output


def test_explain_needs_a_sink(fake_runner):
    res = CliRunner().invoke(cli.explain, [str(VIDEO)])
    assert res.exit_code == 2 and "--rrd" in res.output


def test_app_rejects_rrd_for_now(tmp_path):
    f = tmp_path / "x.rrd"
    f.write_bytes(b"")
    with pytest.raises(DrivexError, match="not supported"):
        CliRunner().invoke(cli.app, [str(f)], catch_exceptions=False)


def test_app_warns_once_when_the_video_is_far_outside_training(fake_runner, monkeypatch):
    import dataclasses

    import viewers.app

    served = []
    monkeypatch.setattr(viewers.app, "serve", lambda session, host, port: served.append(session))
    for shift, warned in ((3.0, True), (0.8, False)):
        records = [dataclasses.replace(r, domain_shift=shift) for r in make_records(5, video=False)]
        fake_runner.make_session = lambda records=records, **kw: FakeSession(records)
        res = CliRunner().invoke(cli.app, [str(VIDEO), "--port", "8131"])
        assert res.exit_code == 0, res.output
        said = [ln for ln in res.output.splitlines() if "far outside what the model was trained on" in ln]
        assert len(said) == (1 if warned else 0) and (not warned or "3.0" in said[0])
    assert len(served) == 2



def test_app_passes_fit_and_mirror_to_the_session(fake_runner, monkeypatch):
    import viewers.app

    monkeypatch.setattr(viewers.app, "serve", lambda session, host, port: None)
    asked = []
    fake_runner.make_session = lambda **kw: asked.append(kw) or FakeSession(make_records(5, video=False))
    for args in ([], ["--mirror", "--fit", "pad"]):
        res = CliRunner().invoke(cli.app, [str(VIDEO), "--port", "8131", *args])
        assert res.exit_code == 0, res.output
    assert [(kw["fit"], kw["mirror"]) for kw in asked] == [("crop", False), ("pad", True)]
