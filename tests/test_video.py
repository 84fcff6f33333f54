import numpy as np
import pytest
from conftest import REAL_CLIP
from dada_fixture import write_video

from drivex.errors import VideoError
from drivex.io.video import VideoReader, probe, read_frames


def test_real_mp4_probe_and_stream():
    info = probe(REAL_CLIP)
    assert (info.width, info.height, info.fps, info.frame_count) == (960, 540, 25.0, 221)
    reader = VideoReader(REAL_CLIP, start=10, interval=50)
    frames = list(reader)
    assert [f.index for f in frames] == [10, 60, 110, 160, 210] == list(reader.indices)
    assert frames[0].rgb.shape == (540, 960, 3) and frames[0].rgb.dtype == np.uint8
    assert frames[1].time_s == pytest.approx(60 / 25)


def test_skipping_decodes_the_same_frames_as_reading_all():
    everything = {f.index: f.rgb for f in VideoReader(REAL_CLIP, stop=40)}
    for f in read_frames(REAL_CLIP, [0, 7, 33, 40]):
        assert np.array_equal(f.rgb, everything[f.index])


def test_mjpg_seek_gives_the_right_frame(tmp_path):
    path = tmp_path / "v.avi"
    write_video(path, 40)
    for f in VideoReader(path, start=3, interval=9):
        assert abs(int(f.rgb.mean()) - 8 * f.index % 256) <= 2, f.index


def test_rgb_order(tmp_path):
    import cv2

    path = tmp_path / "red.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (32, 16))
    for _ in range(3):
        w.write(np.dstack([np.zeros((16, 32)), np.zeros((16, 32)), np.full((16, 32), 255)]).astype(np.uint8))
    w.release()
    rgb = next(iter(VideoReader(path))).rgb
    assert rgb[..., 0].mean() > 200 and rgb[..., 2].mean() < 50


@pytest.mark.parametrize("setup, message", [
    (lambda p: None, "no such video file"),
    (lambda p: p.write_bytes(b""), "empty"),
    (lambda p: p.write_bytes(b"not a video at all" * 100), "cannot decode"),
])
def test_bad_files_give_clear_errors(tmp_path, setup, message):
    path = tmp_path / "bad.mp4"
    setup(path)
    with pytest.raises(VideoError, match=message):
        probe(path)


def test_truncated_video_raises_when_reaching_missing_frames(tmp_path):
    path = tmp_path / "cut.mp4"
    data = REAL_CLIP.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    with pytest.raises(VideoError, match="truncated|cannot decode|no frames"):
        for _ in VideoReader(path):
            pass


def test_out_of_range_start(tmp_path):
    with pytest.raises(VideoError, match="outside"):
        VideoReader(REAL_CLIP, start=500)
    with pytest.raises(VideoError, match="outside"):
        VideoReader(REAL_CLIP, start=10, stop=5)
