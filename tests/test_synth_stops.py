"""`drivex synth --stops`: plain drives in which the ego car brakes hard, so that a stop is not always a crash."""

from __future__ import annotations

import json

import numpy as np
import pytest
from dada_fixture import read_all_frames

from drivex.synth import SynthConfig, generate
from drivex.synth.world import build_world


def world(stop=None, label=0, near_miss=False, seed=4):
    return build_world("rear_end", label, near_miss, 150, 30, "clear", "day", 1.0, 1.0,
                       np.random.default_rng(seed), "city", stop)


def test_the_ego_car_brakes_from_the_start_at_the_deceleration() -> None:
    cruise, braking = world(), world((1.0, 4.0))
    v0 = cruise.ego_v[0]
    t = np.arange(150) / 30
    assert np.allclose(braking.ego_v, np.maximum(v0 - 4.0 * np.clip(t - 1.0, 0, None), 0))
    assert np.all(np.diff(braking.ego_s) >= 0) and braking.ego_s[-1] < cruise.ego_s[-1]
    hazard = braking.actors[braking.hazard]  # the lead car, which never manoeuvres, keeps its distance
    assert np.ptp(hazard.z) == 0 and np.ptp(hazard.x) == 0
    assert np.array_equal(braking.shake[:31], cruise.shake[:31])  # the same vibration until the braking, which
    assert np.abs(braking.shake[-20:]).max() < 1e-9  # dies with the speed, and a dip besides
    pitch = braking.camera_motion[:, 1]  # the nose dips while braking (the picture's rows move up)
    assert np.array_equal(pitch[:30], cruise.shake[:30, 1]) and braking.dive[45:75, 1].mean() < -2


def test_only_a_clip_without_a_hazard_stops() -> None:
    for label, near in ((1, False), (0, True)):
        with pytest.raises(ValueError, match="without a hazard"):
            world((1.0, 4.0), label, near)


def frames_of(bench, path) -> list[np.ndarray]:
    return read_all_frames(bench / "testing" / "rgb_videos" / path.parent.name / f"{path.stem}.avi")


@pytest.mark.parametrize("knobs", [dict(seed=2), dict(seed=2, shake=1.5),
                                   dict(seed=7, passing=1.0, ground="moving", shade=2.0)])
def test_stops_reach_the_plain_drives_only_and_leave_the_rest_unchanged(tmp_path, knobs) -> None:
    base = dict(clips=12, seconds=5, fps=10, width=160, height=68, splits=(0, 0, 1), near_miss_ratio=0.5, **knobs)
    generate(tmp_path / "plain", SynthConfig(**base), progress=False)
    generate(tmp_path / "stops", SynthConfig(**base, stops=1.0), progress=False)
    stopped = 0
    for path in sorted((tmp_path / "stops").rglob("annotations/*/*.json")):
        ann = json.loads(path.read_text())
        twin_path = tmp_path / "plain" / path.relative_to(tmp_path / "stops")
        twin = json.loads(twin_path.read_text())
        if ann["label"] == 1 or ann["near_miss"]:  # accidents and near misses are the clips they were
            assert "ego_stop" not in ann and path.read_bytes() == twin_path.read_bytes()
            continue
        stopped += 1
        start = ann["ego_stop"]["start_s"]
        assert 0.5 <= start <= 2.0 and 3.0 <= ann["ego_stop"]["decel_m_s2"] <= 6.0
        # otherwise the same clip: its camera, pictures and hazard as they were until the braking
        assert ann["camera"] == twin["camera"] and ann["scene"] == twin["scene"]
        braking = int(start * 10)
        assert ann["hazard_boxes"][:braking] == twin["hazard_boxes"][:braking]
        ours, theirs = frames_of(tmp_path / "stops", path), frames_of(tmp_path / "plain", path)
        assert all(np.array_equal(a, b) for a, b in zip(ours[:braking], theirs[:braking], strict=True)), path
        assert not np.array_equal(ours[-1], theirs[-1])
    assert stopped >= 2
    with pytest.raises(Exception, match="stops must be in"):
        SynthConfig(stops=1.5)
