"""`--mirror`: footage flipped left-right before the model sees it (left-hand traffic for a right-hand model)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from drivex.data.preprocess import mirror_box, mirror_point
from drivex.explain.runner import BUNDLED_RUN, explain_video


def test_mirrored_points_and_boxes():
    assert mirror_point((10.0, 5.0), 100) == (90.0, 5.0) and mirror_point(None, 100) is None
    assert mirror_point(mirror_point((37.5, 2.0), 100), 100) == (37.5, 2.0)
    assert mirror_point((0.0, 1.0), 100) == (99.0, 1.0)  # the left edge stays inside the frame
    assert mirror_box((10.0, 2.0, 30.0, 8.0), 100) == (70.0, 2.0, 90.0, 8.0) and mirror_box(None, 100) is None


def _write_lossless(path, frames, fps=6.0):
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*"FFV1"), fps, (w, h))
    assert writer.isOpened(), path
    for f in frames:
        writer.write(np.ascontiguousarray(f))
    writer.release()


@pytest.mark.skipif(not (BUNDLED_RUN / "agent_best.pt").exists(), reason="no bundled model")
def test_a_mirrored_video_explained_with_mirror_is_the_video_explained_as_it_is(tmp_path):
    rng = np.random.default_rng(0)
    frames = []
    for k in range(10):  # not symmetric: grain on the left, a square crossing from the left
        f = np.full((96, 160, 3), 60, np.uint8)
        f[:, :60] = rng.integers(0, 255, size=(96, 60, 3), dtype=np.uint8)
        f[30:54, 20 + 12 * k:44 + 12 * k] = (250, 200, 40)
        frames.append(f)
    _write_lossless(tmp_path / "road.mkv", frames)
    _write_lossless(tmp_path / "mirrored.mkv", [f[:, ::-1] for f in frames])
    as_is = list(explain_video(tmp_path / "road.mkv", precision="fp32"))
    flipped = list(explain_video(tmp_path / "mirrored.mkv", precision="fp32", mirror=True))
    plain = list(explain_video(tmp_path / "mirrored.mkv", precision="fp32"))
    assert len(as_is) == len(flipped) == 10
    np.testing.assert_array_equal(flipped[3].frame, as_is[3].frame)  # the agent sees the original picture
    np.testing.assert_allclose([r.score for r in flipped], [r.score for r in as_is], atol=1e-5)
    np.testing.assert_allclose([r.fixation_video_xy for r in flipped], [r.fixation_video_xy for r in as_is],
                               atol=1e-3)
    np.testing.assert_allclose(flipped[5].fused, as_is[5].fused, atol=1e-5)
    assert not np.allclose([r.fixation_video_xy for r in plain], [r.fixation_video_xy for r in as_is], atol=1.0)
