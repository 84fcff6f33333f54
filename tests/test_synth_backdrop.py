"""`drivex synth --backgrounds`: synthetic hazards drawn over real footage, annotated as the synthetic world."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from dada_fixture import read_all_frames

from drivex.errors import DrivexError
from drivex.synth import SynthConfig, generate
from drivex.synth.backdrop import (
    Backdrop,
    BackdropRenderer,
    backdrop_frames,
    find_backdrops,
    footage_frames,
    footage_times,
    probe_backdrops,
)

SIZE = (160, 68)


def write_video(path: Path, seconds: float, fps: int = 10, size: tuple[int, int] = (192, 108)) -> Path:
    """A 16:9 'road' video: sky above, grey road below with a bright stripe that streams down the frame."""
    w, h = size
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    rng = np.random.default_rng(0)
    for t in range(int(round(seconds * fps))):
        img = np.empty((h, w, 3), np.uint8)
        img[: h // 2] = (200, 150, 90)
        img[h // 2:] = (90, 90, 90)
        y = h // 2 + (4 * t) % (h // 2)
        img[y:y + 3, w // 2 - 2:w // 2 + 2] = 230
        img = cv2.add(img, rng.integers(0, 6, img.shape, dtype=np.uint8))
        out.write(img)
    out.release()
    return path


@pytest.fixture(scope="module")
def composite(tmp_path_factory) -> tuple[Path, Path, SynthConfig]:
    root = tmp_path_factory.mktemp("backdrop")
    videos = [write_video(root / "drive.avi", seconds=6.0), write_video(root / "other.avi", seconds=5.5)]
    cfg = SynthConfig(clips=4, seconds=5, fps=10, width=SIZE[0], height=SIZE[1], splits=(0, 0, 1), seed=3,
                      scene="highway", weather="clear", light="day", shake=0.0, near_miss_ratio=1.0,
                      backgrounds=tuple(str(v) for v in videos), horizon=0.45, hfov=70.0)
    generate(root / "bench", cfg, progress=False)
    return root / "bench", videos, cfg


def test_clips_are_the_footage_with_the_hazard_drawn_in(composite) -> None:
    bench, videos, cfg = composite
    annotations = sorted((bench / "testing" / "annotations").rglob("*.json"))
    assert len(annotations) == 4
    labels, used = set(), []
    backdrops = {b.path.name: b for b in probe_backdrops(videos, cfg.seconds)}
    for path in annotations:
        ann = json.loads(path.read_text())
        labels.add(ann["label"])
        used.append(ann["background"]["video"])
        backdrop = backdrops[ann["background"]["video"]]
        assert ann["camera"]["horizon"] == 0.45 and ann["camera"]["hfov_deg"] == 70.0
        frames = read_all_frames(bench / "testing" / "rgb_videos" / path.parent.name / f"{path.stem}.avi")
        assert len(frames) == cfg.frames and frames[0].shape == (SIZE[1], SIZE[0], 3)
        footage = backdrop_frames(backdrop, ann["background"]["frames"], SIZE)
        if ann["label"] == 1:  # the footage halts with the simulated car after contact
            after = ann["background"]["frames"][ann["toa_frame"] + 4:]
            assert len(after) >= 3 and len(set(after)) == 1, (path, ann["toa_frame"], after)
        for t, box in enumerate(ann["hazard_boxes"]):
            diff = np.abs(frames[t].astype(int) - footage[t].astype(int)).mean(axis=2)
            outside = np.ones(diff.shape, bool)
            if box is not None:
                x0, y0, x1, y1 = box
                outside[max(0, y0 - 2):y1 + 3, max(0, x0 - 2):x1 + 3] = False
                inside = diff[y0:y1 + 1, x0:x1 + 1]
                if (x1 - x0) * (y1 - y0) > 200:  # a hazard of some size shows where its box says
                    assert inside.mean() > 8, (path, t)
            assert diff[outside].mean() < 4, (path, t)  # everything else is the footage (JPEG aside)
    assert labels == {0, 1} and sorted(used) == ["drive.avi", "drive.avi", "other.avi", "other.avi"]


class _StillRenderer:
    """What BackdropRenderer needs of a Renderer: offsets, no actors, no dip."""

    def __init__(self, offsets):
        self.offsets = np.asarray(offsets)

    def draw_actors(self, img, t) -> None:
        pass

    def dip(self, img, t):
        return img


def test_the_footage_shakes_with_the_clip() -> None:
    picture = np.random.default_rng(0).integers(0, 255, (SIZE[1], SIZE[0], 3), dtype=np.uint8)
    source = BackdropRenderer(_StillRenderer([[0, 0], [3, -2]]), [picture, picture])
    assert np.array_equal(source.frame(0), picture)
    moved = source.frame(1)  # 3 px right, 2 px up, edges repeated
    assert np.array_equal(moved[:-2, 3:], picture[2:, :-3])
    assert np.array_equal(moved[:, :3], moved[:, 3:4].repeat(3, axis=1))


def test_same_config_same_bytes(composite, tmp_path) -> None:
    bench, _, cfg = composite
    generate(tmp_path / "again", cfg, progress=False)

    def digest(root: Path) -> dict[str, str]:
        return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted(root.rglob("*")) if p.is_file()}

    assert digest(tmp_path / "again") == digest(bench)


def test_footage_is_cut_to_the_aspect_and_sampled_at_the_clip_rate(tmp_path) -> None:
    video = write_video(tmp_path / "wide.avi", seconds=2.0, fps=10)
    backdrop = Backdrop(video, 10.0, 20)
    indices = footage_frames(backdrop, 0.5 + np.arange(10) / 20)  # 20 fps from 10 fps: each frame twice
    assert indices == [5, 5, 6, 6, 7, 7, 8, 8, 9, 9]
    pictures = backdrop_frames(backdrop, indices, SIZE)
    assert len(pictures) == 10 and pictures[0].shape == (SIZE[1], SIZE[0], 3)
    assert np.array_equal(pictures[0], pictures[1]) and not np.array_equal(pictures[1], pictures[2])


def test_footage_halts_with_the_simulated_car() -> None:
    fps, v0 = 10, 12.0
    v = np.where(np.arange(30) > 20, v0 * np.exp(-(np.arange(30) - 20) / 1.2), v0)  # a crash's stop at frame 20
    s = np.concatenate([[0.0], np.cumsum(v[:-1]) / fps])
    times = footage_times(s, v)
    assert np.allclose(times[:21], np.arange(21) / fps)  # cruising: the footage's own pace
    assert np.all(np.diff(times[21:]) < 0.1) and times[-1] - times[25] < 0.05  # then it slows to a halt


def test_short_or_missing_footage_is_refused(tmp_path) -> None:
    short = write_video(tmp_path / "short.avi", seconds=1.0)
    long = write_video(tmp_path / "long.avi", seconds=3.5)
    with pytest.warns(UserWarning, match="skipping 1 video shorter than a clip.*short.avi"):
        assert [b.path.name for b in probe_backdrops([short, long], 3.0)] == ["long.avi"]
    with pytest.raises(DrivexError, match="no video is at least a clip long"), pytest.warns(UserWarning):
        probe_backdrops([short], 3.0)
    with pytest.raises(DrivexError, match="no such file or folder"):
        find_backdrops(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DrivexError, match="no videos in it"):
        find_backdrops(tmp_path / "empty")
    (tmp_path / "._long.avi").write_bytes(b"\x00\x05\x16\x07")  # what copying to a FAT card leaves
    assert [p.name for p in find_backdrops(tmp_path)] == ["long.avi", "short.avi"]
    broken = tmp_path / "broken.mp4"
    broken.write_text("not a video")
    with pytest.warns(UserWarning, match="skipping 1 video that does not decode: .*broken.mp4"):
        assert [b.path.name for b in probe_backdrops([broken, long], 3.0)] == ["long.avi"]
    with pytest.raises(DrivexError, match="broken.mp4"):
        probe_backdrops([broken], 3.0)
    with pytest.raises(DrivexError, match="horizon must be between"):
        SynthConfig(backgrounds=(str(long),), horizon=0.95)


def test_long_footage_is_warned_about(tmp_path, monkeypatch) -> None:
    import drivex.synth.backdrop as backdrop

    video = write_video(tmp_path / "drive.avi", seconds=3.5)
    monkeypatch.setattr(backdrop, "LONG_BACKDROP_S", 3.0)
    with pytest.warns(UserWarning, match="drive.avi is longer than 0.05 minutes; each clip decodes"):
        assert len(probe_backdrops([video], 3.0)) == 1


def test_cli_errors_are_one_line(tmp_path) -> None:
    short = write_video(tmp_path / "short.avi", seconds=1.0)
    for source in (tmp_path / "missing", short):
        r = subprocess.run([sys.executable, "-m", "drivex.cli.main", "synth", str(tmp_path / "out"), "--clips", "2",
                            "--seconds", "3", "--size", "160x68", "--quiet", "--backgrounds", str(source)],
                           capture_output=True, text=True)
        assert r.returncode != 0
        errors = [line for line in r.stderr.splitlines() if not line.startswith("drivex: warning:")]
        assert len(errors) == 1 and errors[0].startswith("drivex: error:"), r.stderr
        assert "Traceback" not in r.stderr
        assert not (tmp_path / "out").exists()


def test_options_for_the_synthetic_road_are_refused_with_backgrounds(tmp_path) -> None:
    for knob in ({"passing": 1.0}, {"ground": "moving"}, {"shade": 2.0}):
        with pytest.raises(DrivexError, match="already holds"):
            SynthConfig(backgrounds=("drive.avi",), **knob)
        SynthConfig(**knob)  # fine without footage


def test_cli_makes_a_benchmark_over_a_folder_of_footage(tmp_path) -> None:
    footage = tmp_path / "footage"
    footage.mkdir()
    write_video(footage / "a.avi", seconds=3.5)
    write_video(footage / "b.avi", seconds=1.0)
    r = subprocess.run([sys.executable, "-m", "drivex.cli.main", "synth", str(tmp_path / "out"), "--clips", "2",
                        "--seconds", "3", "--fps", "10", "--size", "160x68", "--splits", "0,0,1", "--quiet",
                        "--scene", "highway", "--backgrounds", str(footage), "--horizon", "0.5"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "wrote 2 clips (1 accident" in r.stdout
    assert "skipping 1 video shorter than a clip (3 s): b.avi (1.0 s)" in r.stderr
    annotations = (tmp_path / "out").rglob("annotations/*/*.json")
    videos = {json.loads(p.read_text())["background"]["video"] for p in annotations}
    assert videos == {"a.avi"}
