import warnings

import cv2
import numpy as np
import pytest
from conftest import DAMAGED_REAL, REAL_CLIP, SHARED_REAL
from dada_fixture import write_video

from drivex.errors import TruncatedVideoWarning, VideoError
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


def _chopped(src, dst, keep: float):
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * keep)])
    return dst


def _read_partial(path, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        frames = list(VideoReader(path, partial_ok=True, **kw))
    return frames, [w for w in caught if issubclass(w.category, TruncatedVideoWarning)]


@pytest.mark.skipif(not SHARED_REAL.is_dir(), reason="../shared/data/real is not beside the repository")
@pytest.mark.parametrize("name, promised, decodes", DAMAGED_REAL)
def test_damaged_real_clip_is_read_up_to_its_last_good_frame(name, promised, decodes):
    path = SHARED_REAL / name
    assert probe(path).frame_count == promised
    with pytest.raises(VideoError, match=f"cannot decode frame {decodes} of {promised}"):
        list(VideoReader(path))
    for interval in (1, 4):
        frames, warned = _read_partial(path, interval=interval)
        assert [f.index for f in frames] == list(range(0, decodes, interval))
        assert len(warned) == 1
        assert f"only {decodes} of the {promised} frames" in str(warned[0].message)


def test_chopped_mjpg_keeps_its_good_frames_and_counts_them_exactly(tmp_path):
    whole = tmp_path / "whole.avi"
    write_video(whole, 40)
    cut = _chopped(whole, tmp_path / "cut.avi", 0.6)
    frames, warned = _read_partial(cut)
    good = len(frames)
    assert 0 < good < 40 and len(warned) == 1
    assert f"only {good} of the 40 frames" in str(warned[0].message)
    for f in frames:  # the frames before the damage are the right ones, not garbage
        assert abs(int(f.rgb.mean()) - 8 * f.index % 256) <= 2, f.index
    # Stepping over frames seeks in MJPG; the count is still the exact number of frames that decode.
    seeked, warned = _read_partial(cut, start=1, interval=7)
    assert [f.index for f in seeked] == list(range(1, good, 7)) and len(warned) == 1
    assert f"only {good} of the 40 frames" in str(warned[0].message)


def test_chopped_mp4_stops_cleanly_and_ffmpeg_stays_quiet(tmp_path, capfd):
    cut = _chopped(REAL_CLIP, tmp_path / "cut.mp4", 1 / 3)  # moov atom at the front: the index survives
    frames, warned = _read_partial(cut, interval=5)
    assert frames and frames[-1].index < 220 and len(warned) == 1
    # The moov atom at the end (as OpenCV writes mp4): nothing to read, one clean error.
    src = tmp_path / "tail_index.mp4"
    writer = cv2.VideoWriter(str(src), cv2.VideoWriter_fourcc(*"mp4v"), 10, (64, 48))
    for k in range(20):
        writer.write(np.full((48, 64, 3), 10 * k, np.uint8))
    writer.release()
    with pytest.raises(VideoError, match="cannot decode"):
        probe(_chopped(src, tmp_path / "no_index.mp4", 0.7))
    err = capfd.readouterr().err
    assert "@ 0x" not in err and "moov" not in err and "NAL" not in err, err


def test_partial_reading_still_raises_when_nothing_decodes(tmp_path):
    whole = tmp_path / "whole.avi"
    write_video(whole, 40)
    cut = _chopped(whole, tmp_path / "cut.avi", 0.6)
    good = len(_read_partial(cut)[0])
    with pytest.raises(VideoError, match=f"cannot decode frame {good}"):
        list(VideoReader(cut, start=good, partial_ok=True))


def test_an_mpeg_program_stream_is_read_to_its_last_frame(tmp_path):
    """OpenCV estimates an .mpg's frame count (55 for these 60 frames); every frame is counted and read."""
    path = tmp_path / "drive.mpg"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"PIM1"), 30.0, (96, 54))
    assert writer.isOpened()
    for i in range(60):
        frame = np.zeros((54, 96, 3), np.uint8)
        frame[:, (3 * i) % 96] = 255
        writer.write(frame)
    writer.release()
    assert probe(path).frame_count == 60
    assert [f.index for f in VideoReader(path, interval=10)] == [0, 10, 20, 30, 40, 50]
    assert next(read_frames(path, [59])).index == 59
