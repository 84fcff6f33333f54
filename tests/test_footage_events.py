"""train/footage_events.py: benign footage with a stop, a bump or a collision's signature written in."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from dada_fixture import read_all_frames

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "train"))
import footage_events  # noqa: E402


def frames_of(path: Path) -> list[np.ndarray]:
    return [f.astype(np.float32) for f in read_all_frames(path)]


@pytest.fixture
def drive(tmp_path) -> Path:
    """A 50-frame 25-fps drive whose frames all differ, with detail to shake."""
    path = tmp_path / "clips" / "drive.avi"
    path.parent.mkdir()
    yy, xx = np.mgrid[0:48, 0:96]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (96, 48))
    for k in range(50):
        writer.write(np.dstack([(8 * xx + 20 * k) % 256, (8 * yy) % 256, np.full_like(xx, 5 * k)]).astype(np.uint8))
    writer.release()
    return path


def test_each_event_has_its_length_and_leaves_the_rest_of_the_clip(drive, tmp_path):
    assert footage_events.main([str(drive.parent), str(tmp_path / "out")]) == 0
    src = frames_of(drive)
    got = {e: frames_of(tmp_path / "out" / e / "drive.avi") for e in footage_events.EVENTS}
    # stop: 112 frames of braking (from the first frame on: 50 frames hold too little of it to wait for 40 %),
    # then 25 held still; the braking plays the clip ever slower and ends on its last frame
    assert len(got["stop"]) == 1 + 112 + 25
    assert np.abs(got["stop"][0] - src[0]).mean() < 3  # JPEG aside
    assert np.abs(got["stop"][112] - src[-1]).mean() < 3
    held = np.array([np.abs(a - b).mean() for a, b in zip(got["stop"][-25:-1], got["stop"][-24:], strict=True)])
    assert held.max() < 8  # standing still: noise and a hair of shake
    # bump: the same 50 frames, four of them shaken
    moved = [np.abs(a - b).mean() for a, b in zip(got["bump"], src, strict=True)]
    assert len(got["bump"]) == 50 and sum(m > 3 for m in moved) <= 4 and max(moved) > 3
    # crash / jolt / loom: contact at 31 (0.6 x 50, but after the 30 frames of the 1.2 s loom), then a second
    for event in ("crash", "jolt", "loom"):
        assert len(got[event]) == 31 + 25
    assert np.abs(got["jolt"][25] - src[25]).mean() < 3 and np.abs(got["crash"][25] - src[25]).mean() > 3
    jolt = np.abs(got["crash"][31] - got["crash"][30]).mean()
    still = np.abs(got["loom"][-1] - got["loom"][-2]).mean()
    assert jolt > 2 * still


def test_refuses_an_output_folder_with_files_and_an_unknown_event(drive, tmp_path, capsys):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "mine.txt").write_text("keep")
    with pytest.raises(SystemExit):
        footage_events.main([str(drive), str(tmp_path / "out")])
    assert "not an empty folder" in capsys.readouterr().err and (tmp_path / "out" / "mine.txt").exists()
    with pytest.raises(SystemExit):
        footage_events.main([str(drive), str(tmp_path / "new"), "--events", "stop,fire"])
    assert "--events" in capsys.readouterr().err
    (drive.parent / "more").mkdir()
    (drive.parent / "more" / "drive.avi").write_bytes(drive.read_bytes())
    with pytest.raises(SystemExit):
        footage_events.main([str(drive.parent), str(tmp_path / "new")])
    assert "several videos named drive" in capsys.readouterr().err


def test_each_clip_and_event_draws_its_own_noise(drive, tmp_path):
    """Adding an event or a clip leaves the others' copies as they were."""
    footage_events.main([str(drive), str(tmp_path / "a"), "--events", "bump"])
    footage_events.main([str(drive), str(tmp_path / "b"), "--events", "stop,bump"])
    assert (tmp_path / "a" / "bump" / "drive.avi").read_bytes() == (tmp_path / "b" / "bump" / "drive.avi").read_bytes()
