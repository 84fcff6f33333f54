"""`drivex synth --stops`: plain drives in which the ego car brakes hard, so that a stop is not always a crash."""

from __future__ import annotations

import json

import numpy as np
import pytest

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
    pitch = braking.shake[:, 1]  # the nose dips while braking (the picture's rows move up)
    assert pitch[45:75].mean() < pitch[:30].mean() - 2


def test_only_a_clip_without_a_hazard_stops() -> None:
    for label, near in ((1, False), (0, True)):
        with pytest.raises(ValueError, match="without a hazard"):
            world((1.0, 4.0), label, near)


def test_stops_reach_the_plain_drives_only_and_leave_the_rest_unchanged(tmp_path) -> None:
    base = dict(clips=8, seconds=3, fps=10, width=160, height=68, splits=(0, 0, 1), seed=2, near_miss_ratio=0.0)
    generate(tmp_path / "plain", SynthConfig(**base), progress=False)
    generate(tmp_path / "stops", SynthConfig(**base, stops=1.0), progress=False)
    stopped = 0
    for path in sorted((tmp_path / "stops").rglob("annotations/*/*.json")):
        ann = json.loads(path.read_text())
        before = (tmp_path / "plain" / path.relative_to(tmp_path / "stops")).read_bytes()
        if ann["label"] == 1:
            assert "ego_stop" not in ann and path.read_bytes() == before  # accidents are the clips they were
        else:
            stopped += 1
            assert 0.5 <= ann["ego_stop"]["start_s"] and 3.0 <= ann["ego_stop"]["decel_m_s2"] <= 6.0
    assert stopped == 4
    with pytest.raises(Exception, match="stops must be in"):
        SynthConfig(stops=1.5)
