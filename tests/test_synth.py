"""Behaviour of `drivex synth`: layout, labels, timing, gaze ground truth, determinism, errors."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from drivex.synth import SynthConfig, generate
from drivex.synth.checks import gaze_on_hazard, read_split
from drivex.synth.config import SPLITS
from drivex.synth.generate import plan_clips

TINY = ["--clips", "4", "--seconds", "3", "--size", "160x68", "--fps", "10", "--quiet"]


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "drivex.cli.main", "synth", *args], capture_output=True, text=True)


def digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "bench"
    r = run_cli(str(out), *TINY, "--seed", "5")
    assert r.returncode == 0, r.stderr
    return out


def test_layout_matches_dada(tiny: Path) -> None:
    rows = [row for split in SPLITS for row in read_split(tiny, split)]
    assert len(rows) == 4
    for split in SPLITS:
        for clip, label, start, end, toa in read_split(tiny, split):
            acc, vid = clip.split("/")
            assert acc.isdigit() and len(vid) == 3 and start == 0 and end == 29
            assert (toa == -1) == (label == 0)
            base = tiny / split
            for video in (base / "rgb_videos" / acc / f"{vid}.avi", base / "salmap_videos" / acc / f"{vid}.avi"):
                cap = cv2.VideoCapture(str(video))
                assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 30 and cap.get(cv2.CAP_PROP_FPS) == 10
                ok, frame = cap.read()
                assert ok and frame.shape == (68, 160, 3)
            lines = (base / "coordinate" / acc / f"{vid}_coordinate.txt").read_text().splitlines()
            assert len(lines) == 30 and all(len(line.split(",")) == 2 for line in lines)
            ann = json.loads((base / "annotations" / acc / f"{vid}.json").read_text())
            assert {"scenario", "label", "hazard_onset_frame", "toa_frame", "hazard_boxes"} <= set(ann)
            assert ann["label"] == label and ann["toa_frame"] == toa and len(ann["hazard_boxes"]) == 30


def test_salmap_is_grey_blob_at_gaze(tiny: Path) -> None:
    clip = read_split(tiny, "training")[0][0]
    acc, vid = clip.split("/")
    cap = cv2.VideoCapture(str(tiny / "training" / "salmap_videos" / acc / f"{vid}.avi"))
    ok, frame = cap.read()
    assert ok and np.abs(frame[..., 0].astype(int) - frame[..., 2]).max() <= 2
    assert frame.max() > 200 and (frame[..., 0] < 10).mean() > 0.5


def test_same_arguments_give_identical_bytes(tiny: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    assert run_cli(str(again), *TINY, "--seed", "5").returncode == 0
    assert digest(again) == digest(tiny)
    other = tmp_path / "other"
    assert run_cli(str(other), *TINY, "--seed", "6").returncode == 0
    assert digest(other) != digest(tiny)


def test_non_empty_out_is_refused_on_one_line(tiny: Path) -> None:
    r = run_cli(str(tiny), *TINY)
    assert r.returncode == 2 and "use --force" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_force_replaces_a_benchmark(tmp_path: Path) -> None:
    out = tmp_path / "b"
    assert run_cli(str(out), *TINY).returncode == 0
    assert run_cli(str(out), *TINY, "--seed", "1", "--force").returncode == 0
    assert (out / "training" / "training.txt").read_text()
    (out / "junk.txt").write_text("x")  # a file synth did not write: a user's, kept (the command refuses)
    r = run_cli(str(out), *TINY, "--seed", "2", "--force")
    assert r.returncode == 2 and "junk.txt" in r.stderr and (out / "junk.txt").read_text() == "x"


@pytest.mark.parametrize("args", [["--seconds", "2"], ["--size", "12"], ["--splits", "1,2"],
                                  ["--accident-ratio", "1.5"], ["--near-miss-ratio", "2"],
                                  ["--sensor", "-1"], ["--passing", "-1"], ["--ground", "wet"],
                                  ["--shade", "-2"], ["--splits", "inf,1,1"], ["--splits", "0,0,0"],
                                  ["--clips", "100000000000"]])
def test_bad_options_are_one_line_errors(tmp_path: Path, args: list[str]) -> None:
    r = run_cli(str(tmp_path / "x"), *args)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_near_miss_ratio_sets_the_share_of_plain_drives() -> None:
    from drivex.synth import SynthConfig
    from drivex.synth.generate import plan_clips

    for ratio in (0.0, 0.5, 1.0):
        negatives = [p for p in plan_clips(SynthConfig(clips=400, near_miss_ratio=ratio)) if p.label == 0]
        share = sum(p.near_miss for p in negatives) / len(negatives)
        assert abs(share - ratio) < 0.08, (ratio, share)


def test_every_split_gets_both_labels() -> None:
    for clips in (3, 7, 40):
        plans = plan_clips(SynthConfig(clips=clips, seed=3))
        for split in SPLITS:
            labels = {p.label for p in plans if p.split == split}
            if sum(p.split == split for p in plans) >= 2:
                assert labels == {0, 1}


def test_near_misses_are_at_least_half_of_negatives() -> None:
    plans = plan_clips(SynthConfig(clips=200, seed=1))
    negatives = [p for p in plans if p.label == 0]
    assert sum(p.near_miss for p in negatives) >= len(negatives) / 2


def test_timing_and_gaze_on_small_benchmark(tmp_path: Path) -> None:
    cfg = SynthConfig(clips=10, seed=2, width=264, height=110)
    metas = generate(tmp_path / "b", cfg, progress=False)
    _check_timing(tmp_path / "b", cfg.fps)
    inside, total = gaze_on_hazard(tmp_path / "b", cfg.fps)
    assert total > 0 and inside / total >= 0.9
    assert {m.scenario for m in metas if m.label == 1} and any(m.near_miss for m in metas)


def _check_timing(root: Path, fps: int) -> None:
    for split in SPLITS:
        for clip, label, start, end, toa in read_split(root, split):
            acc, vid = clip.split("/")
            ann = json.loads((root / split / "annotations" / acc / f"{vid}.json").read_text())
            xy = np.loadtxt(root / split / "coordinate" / acc / f"{vid}_coordinate.txt", delimiter=",")
            assert xy.any(axis=1).sum() < len(xy)  # sparse by default
            if label == 1:
                assert start + 2 * fps <= toa <= end - fps // 2
                assert fps <= toa - ann["hazard_onset_frame"] <= 3 * fps
                assert ann["hazard_boxes"][toa] is not None
                assert ann["hazard_onset_frame"] < ann["distinct_frame"] <= toa
            elif ann["near_miss"]:
                assert ann["hazard_onset_frame"] < ann["distinct_frame"] <= ann["closest_frame"]
            else:
                assert ann["hazard_onset_frame"] is None and ann["distinct_frame"] is None


@pytest.mark.parametrize("seed", range(6))
def test_near_miss_follows_the_accident_curve_until_its_distinct_frame(seed: int) -> None:
    from drivex.synth.world import ABORT_RANGE, Timing, distinct_frame, progress_curve

    fps, onset, toa = 30, 40, 100
    accident, _, none = progress_curve(150, Timing(onset, toa, True), fps, np.random.default_rng(seed), False)
    near, closest, abort_s = progress_curve(150, Timing(onset, toa, False), fps, np.random.default_rng(seed), True)
    assert none is None and abort_s is not None
    split = distinct_frame(Timing(onset, toa, False), abort_s)
    np.testing.assert_allclose(near[:split], accident[:split])
    assert np.all(near[split + 1:closest + 1] < accident[split + 1:closest + 1])
    # an accident is dated where the earliest usual abort would show
    assert distinct_frame(Timing(onset, toa, True), None) == onset + int(np.ceil(ABORT_RANGE[0] * (toa - onset)))


@pytest.mark.slow
def test_done_when_clips_40_seed_3(tmp_path: Path) -> None:
    out = tmp_path / "b40"
    r = run_cli(str(out), "--clips", "40", "--seed", "3", "--quiet")
    assert r.returncode == 0, r.stderr
    for split in SPLITS:
        assert {row[1] for row in read_split(out, split)} == {0, 1}
    _check_timing(out, 30)
    inside, total = gaze_on_hazard(out)
    assert inside / total >= 0.9


def test_full_fixations_option(tmp_path: Path) -> None:
    out = tmp_path / "full"
    assert run_cli(str(out), *TINY, "--full-fixations").returncode == 0
    for path in out.rglob("*_coordinate.txt"):
        assert "0,0" not in path.read_text().splitlines()


def test_help_lists_knobs() -> None:
    r = run_cli("--help")
    for knob in ("--clips", "--seconds", "--fps", "--size", "--splits", "--seed", "--weather", "--light",
                 "--density", "--passing", "--shake", "--scene", "--sensor", "--ground", "--shade",
                 "--fixed-camera", "--accident-ratio", "--near-miss-ratio", "--full-fixations", "--force"):
        assert knob in r.stdout


# ------------------------------------------------------------------------------------------ the world's content
def _world(seed: int, scenario: str = "junction", label: int = 1, scene: str = "mix", frames: int = 120):
    from drivex.synth.world import build_world

    return build_world(scenario, label, label == 0, frames, 30, "clear", "day", 1.0, 1.0,
                       np.random.default_rng(seed), scene)


def test_a_crash_is_drawn_like_any_frame_no_flash_debris_or_cracks() -> None:
    """The renderer draws nothing because a clip is an accident: the same world relabelled as harmless
    gives the same pixels at and after contact (what remains is the hazard, the jolt and the stop)."""
    from dataclasses import replace

    from drivex.synth.camera import Camera
    from drivex.synth.render import Renderer

    world = _world(3, "rear_end")
    calm = replace(world, label=0, toa=-1)
    for sensor in (0.0, 1.0):
        frames = [Renderer(w, Camera(264, 110), np.random.default_rng(9), sensor) for w in (world, calm)]
        for t in range(world.toa - 1, min(world.toa + 8, world.frames)):
            assert np.array_equal(frames[0].frame(t), frames[1].frame(t)), t
    assert world.ego_v[-1] < 0.1 * world.ego_v[0]  # the ego car stops
    assert np.abs(world.shake[world.toa + 2]).max() > np.abs(world.shake[:world.toa]).max()  # the jolt


def test_two_wheelers_ride_in_traffic_and_as_hazards() -> None:
    from drivex.synth.world import TWO_WHEELERS

    hazards, traffic = set(), set()
    for seed in range(12):
        for scenario in ("cut_in", "junction", "rear_end", "oncoming", "pedestrian"):
            world = _world(seed, scenario)
            hazards.add(world.actors[world.hazard].kind)
            traffic |= {a.kind for a in world.actors[1:]}
    assert {"scooter", "motorcycle"} <= hazards and {"scooter", "motorcycle"} <= traffic
    assert set(TWO_WHEELERS) <= hazards | traffic


def test_scenes_hold_what_they_should() -> None:
    city = [_world(s, "pedestrian", scene="city") for s in range(8)]
    assert all(w.road.setting == "city" for w in city)
    parked = [p for w in city for p in w.props if p.kind in ("car", "truck", "scooter")]
    assert parked and sum(w.road.parking for w in city) >= 3
    for w in city:  # parked outside the lanes, none on the crossing
        for p in (p for p in w.props if p.kind in ("car", "truck", "scooter")):
            assert p.x > w.road.right_x or p.x < w.road.left_x
            assert abs(p.zw - w.road.crossing_z) > 6
    assert sum(p.kind == "building" for w in city for p in w.props) > 10 * len(city)
    highway = [_world(s, "cut_in", scene="highway") for s in range(6)]
    assert all(w.road.oncoming == 0 for w in highway)
    assert all(a.kind != "pedestrian" for w in highway for a in w.actors)
    assert min(w.ego_v[0] for w in highway) > max(w.ego_v[0] for w in city)
    with pytest.raises(ValueError, match="highway"):
        _world(0, "pedestrian", scene="highway")


def test_highway_scene_plans_only_highway_scenarios(tmp_path: Path) -> None:
    out = tmp_path / "hw"
    r = run_cli(str(out), *TINY, "--scene", "highway", "--clips", "6")
    assert r.returncode == 0, r.stderr
    anns = [json.loads(p.read_text()) for p in out.rglob("annotations/*/*.json")]
    assert len(anns) == 6 and {a["scene"] for a in anns} == {"highway"}
    assert {a["scenario"] for a in anns} <= {"rear_end", "cut_in"}


def test_scene_weights_set_the_shares_among_settings_that_host_the_scenario() -> None:
    from drivex.synth.world import draw_setting

    rng = np.random.default_rng(0)
    cut_in = [draw_setting("cut_in", "highway=3,city=1", rng) for _ in range(400)]
    assert set(cut_in) == {"highway", "city"} and 0.68 < cut_in.count("highway") / 400 < 0.82
    assert {draw_setting("pedestrian", "highway=3,city=1", rng) for _ in range(50)} == {"city"}  # no highway host
    with pytest.raises(ValueError, match="hosts"):
        draw_setting("pedestrian", "highway=1", rng)


def test_scene_weights_plan_only_hosted_scenarios_and_bad_weights_are_one_line(tmp_path: Path) -> None:
    out = tmp_path / "hw"
    assert run_cli(str(out), *TINY, "--scene", "highway=1,city=0").returncode == 0
    anns = [json.loads(p.read_text()) for p in out.rglob("annotations/*/*.json")]
    assert {a["scene"] for a in anns} == {"highway"} and {a["scenario"] for a in anns} <= {"rear_end", "cut_in"}
    for bad in ("highway=x", "motorway=1", "city=0,suburb=0", "freeway"):
        r = run_cli(str(tmp_path / bad), *TINY, "--scene", bad)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "scene" in r.stderr, bad
        assert not (tmp_path / bad).exists()


def test_camera_varies_per_clip_unless_fixed(tmp_path: Path) -> None:
    def cameras(out: Path, *extra: str) -> list[dict]:
        assert run_cli(str(out), *TINY, "--clips", "5", *extra).returncode == 0
        return [json.loads(p.read_text())["camera"] for p in sorted(out.rglob("annotations/*/*.json"))]

    varied = cameras(tmp_path / "v")
    assert len({c["hfov_deg"] for c in varied}) == 5 and len({c["height_m"] for c in varied}) == 5
    assert all(50 <= c["hfov_deg"] <= 100 and 1.15 <= c["height_m"] <= 1.6 for c in varied)
    fixed = cameras(tmp_path / "f", "--fixed-camera")
    assert all(c == {"hfov_deg": 64.0, "height_m": 1.35, "horizon": 0.42} for c in fixed)


def test_sensor_strength_zero_is_an_ideal_camera() -> None:
    from drivex.synth.sensor import SensorPipeline, make_sensor

    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (40, 60, 3), dtype=np.uint8)
    ideal = make_sensor("night", 10, 30, 0.0, rng)
    assert ideal.jpeg_quality == 80 and ideal.blur == 0 and ideal.noise == 0 and np.all(ideal.gain == 1)
    assert np.array_equal(SensorPipeline(ideal, (60, 40), rng).apply(img.copy(), 3), img)
    sensors = [make_sensor("night", 10, 30, 1.0, np.random.default_rng(s)) for s in range(20)]
    assert len({s.jpeg_quality for s in sensors}) > 5 and any(s.blur for s in sensors)
    assert sum(s.noise > 0 for s in sensors) >= 10
    assert any(abs(np.log(s.gain).mean()) > 0.05 for s in sensors)  # some clips are over- or under-exposed
    noisy = next(s for s in sensors if s.noise > 0)
    out = SensorPipeline(noisy, (60, 40), np.random.default_rng(1)).apply(img.copy(), 3)
    assert out.shape == img.shape and not np.array_equal(out, img)


def test_hazard_boxes_follow_the_drawn_hazard_with_a_varied_camera() -> None:
    """Annotation and pixels agree whatever the camera: the hazard (painted a unique colour) lies inside
    its annotated box, and nothing of that colour lies outside it."""
    from dataclasses import replace

    from drivex.synth.camera import actor_boxes, draw_camera
    from drivex.synth.render import Renderer

    for seed in range(3):
        world = _world(seed, "cut_in", frames=90)
        hazard = replace(world.actors[world.hazard], colour=(255.0, 0.0, 255.0))
        grey = [replace(a, colour=(90.0, 90.0, 90.0)) for a in world.actors[1:]]
        world = replace(world, actors=(hazard, *grey), props=())
        camera = draw_camera((396, 165), np.random.default_rng(seed))
        boxes = actor_boxes(world, camera)[world.hazard]
        renderer = Renderer(world, camera, np.random.default_rng(0), 0.0)
        for t in range(0, world.toa, 10):
            img = renderer.frame(t).astype(int)
            magenta = (img[..., 0] > 150) & (img[..., 2] > 150) & (img[..., 1] < 90)
            if np.isnan(boxes[t, 0]) or magenta.sum() < 5:
                continue
            ys, xs = np.nonzero(magenta)
            x1, y1, x2, y2 = boxes[t]
            assert x1 - 2 <= xs.min() and xs.max() <= x2 + 2 and y1 - 2 <= ys.min() and ys.max() <= y2 + 2, t


def test_passing_traffic_overtakes_in_side_lanes_and_leaves_the_clip_otherwise_alone() -> None:
    """Passers ride the same-direction side lanes faster or slower than the ego car, some enter the picture
    from beside the camera; the hazard stays first and untouched, and no passer comes near it."""
    from drivex.synth.world import passing_traffic

    added, overtaking, overtaken = 0, 0, 0
    for seed in range(20):
        world = _world(seed, "cut_in", label=seed % 2, scene="highway", frames=150)
        actors = passing_traffic(world, 2.0, np.random.default_rng(seed))
        assert actors[0] is world.actors[0]
        new = [a for a in actors if not any(a is b for b in world.actors)]
        kept = [a for a in actors if any(a is b for b in world.actors)]
        assert len(kept) + len(new) == len(actors) and len(kept) <= len(world.actors)
        road, hazard = world.road, world.actors[world.hazard]
        side_lanes = np.array([road.lane_x(k) for k in range(road.oncoming, road.lanes) if k != road.ego_lane])
        for a in new:
            assert np.abs(side_lanes - a.x[0]).min() <= 0.3 + 1e-9 and np.all(a.yaw == 0)
            assert not np.any((np.abs(a.x - hazard.x) < 2.6) & (np.abs(a.z - hazard.z) < 10))
            closing = np.diff(a.z[: world.toa if world.toa > 0 else None])
            overtaking += bool(np.all(closing > 0) and a.z[0] < 0 < a.z[-1])  # from behind the camera, ahead
            overtaken += bool(np.all(closing < 0) and a.z[0] > 0 > a.z[-1])  # drifts back past the camera
        added += len(new)
    assert added >= 20 and overtaking >= 5 and overtaken >= 2
    assert passing_traffic(world, 0.0, np.random.default_rng(0)) == world.actors


def test_passing_moving_ground_and_shade_keep_the_rest_of_each_clip(tmp_path: Path) -> None:
    """The knobs draw from their own random streams: the labels, timing and hazard boxes of every clip
    are those of the default world; only the pictures differ."""
    args = [*TINY, "--seed", "2", "--size", "264x110", "--weather", "clear", "--light", "day"]
    knobs = {"pass": ["--passing", "1.5"], "ground": ["--ground", "moving"], "shade": ["--shade", "4"]}
    for name, extra in (("plain", []), *knobs.items()):
        r = run_cli(str(tmp_path / name), *args, *extra)
        assert r.returncode == 0, r.stderr
    plain = digest(tmp_path / "plain")
    notes = [k for k in plain if k.endswith(".json") and "annotations" in k]
    assert notes
    for k in notes:
        want = json.loads((tmp_path / "plain" / k).read_text())
        assert all(json.loads((tmp_path / n / k).read_text()) == want for n in knobs)
    videos = [k for k in plain if k.startswith("training/rgb_videos")]
    for name in knobs:
        other = digest(tmp_path / name)
        assert any(plain[k] != other[k] for k in videos), name


def test_moving_ground_streams_towards_the_camera() -> None:
    """With ``ground_rng`` the road's grain moves with the distance travelled: the sky is untouched, and the
    road rows of two frames a step apart differ far more than with the grain fixed in the image."""
    from dataclasses import replace

    from drivex.synth.camera import Camera
    from drivex.synth.render import Renderer

    world = _world(4, "rear_end", label=0, scene="highway", frames=90)
    world = replace(world, actors=world.actors[:1], props=(), shake=np.zeros_like(world.shake))
    camera = Camera(396, 165)
    fixed = Renderer(world, camera, np.random.default_rng(0), 0.0)
    moving = Renderer(world, camera, np.random.default_rng(0), 0.0, ground_rng=np.random.default_rng(1))
    horizon = int(camera.cy)
    a, b = fixed.frame(20).astype(int), moving.frame(20).astype(int)
    assert np.array_equal(a[: horizon - 1], b[: horizon - 1]) and not np.array_equal(a[horizon + 5:], b[horizon + 5:])
    road = slice(int(camera.height_px * 0.8), int(camera.height_px * 0.95)), slice(150, 250)
    change = [np.abs(r.frame(25).astype(int)[road] - r.frame(20).astype(int)[road]).mean() for r in (fixed, moving)]
    assert change[1] > 3 * change[0] + 1.0, change


def test_shade_streams_past_with_the_road_and_needs_a_sun_for_shadows() -> None:
    """Shadows and surface changes lie on the road, fixed in the world: the sky is untouched, the shaded
    rows move between frames, the shadows darken by up to 75 % and come only where a sun casts them."""
    from dataclasses import replace

    from drivex.synth.camera import Camera
    from drivex.synth.render import Renderer

    world = _world(4, "rear_end", label=0, scene="highway", frames=150)
    world = replace(world, actors=world.actors[:1], props=(), shake=np.zeros_like(world.shake))
    camera = Camera(396, 165)
    plain = Renderer(world, camera, np.random.default_rng(0), 0.0)
    shaded = Renderer(world, camera, np.random.default_rng(0), 0.0, shade=(6.0, np.random.default_rng(3)))
    horizon = int(camera.cy)
    ratios = []
    for t in range(0, 150, 10):
        a, b = plain.frame(t).astype(float), shaded.frame(t).astype(float)
        assert np.array_equal(a[: horizon - 1], b[: horizon - 1])
        ratios.append((b[horizon + 2:] + 1) / (a[horizon + 2:] + 1))
    darker = [(r < 0.6).any(axis=(1, 2)) for r in ratios]  # rows a shadow darkens, frame by frame
    assert any(d.any() for d in darker) and min(r.min() for r in ratios) > 0.2
    assert len({tuple(np.flatnonzero(d)) for d in darker if d.any()}) > 3  # the shade moves in the picture
    night = Renderer(replace(world, light="night"), camera, np.random.default_rng(0), 0.0,
                     shade=(6.0, np.random.default_rng(3)))
    assert all(polys.shape[2] == 4 for polys, _, _ in night.shades)  # surface changes only, no shadows


def test_a_split_left_with_one_label_is_said(tmp_path) -> None:
    r = run_cli(str(tmp_path / "two"), "--clips", "2", "--seconds", "3", "--size", "160x68", "--fps", "10", "--quiet")
    assert r.returncode == 0, r.stderr
    said = [ln for ln in r.stderr.splitlines() if ln.startswith("drivex: warning:")]
    assert said and all("holds only" in ln and "both labels" in ln for ln in said)
    r = run_cli(str(tmp_path / "eight"), "--clips", "8", "--seconds", "3", "--size", "160x68", "--fps", "10",
                "--quiet", "--splits", "0.5,0.25,0.25")
    assert r.returncode == 0 and "holds only" not in r.stderr, r.stderr


def test_split_sizes_take_shares_of_any_finite_size():
    from drivex.synth.generate import split_sizes

    assert split_sizes(8, (1e308, 1e308, 1e308)) == split_sizes(8, (1, 1, 1)) and sum(split_sizes(8, (1, 1, 1))) == 8
    assert split_sizes(10, (7e-300, 1e-300, 2e-300)) == [7, 1, 2]
