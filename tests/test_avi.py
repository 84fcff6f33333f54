import numpy as np

from drivex.io.avi import MjpegAviWriter
from drivex.io.video import VideoReader, probe


def _frames(n):
    return [np.full((40, 64, 3), (10 * k) % 250, np.uint8) for k in range(n)]


def test_round_trip_colour_and_gray(tmp_path):
    with MjpegAviWriter(tmp_path / "c.avi", 25, (64, 40)) as w:
        for f in _frames(12):
            w.write(f)
    info = probe(tmp_path / "c.avi")
    assert (info.width, info.height, info.fps, info.frame_count, info.fourcc) == (64, 40, 25.0, 12, "MJPG")
    for frame in VideoReader(tmp_path / "c.avi", start=1, interval=4):  # seeks: every frame is a key frame
        assert abs(frame.rgb.mean() - (10 * frame.index) % 250) < 3
    with MjpegAviWriter(tmp_path / "g.avi", 30, (64, 40)) as w:
        for f in _frames(5):
            w.write(f[..., 0])
    decoded = [f.rgb for f in VideoReader(tmp_path / "g.avi")]
    assert len(decoded) == 5 and decoded[3].shape == (40, 64, 3)
    assert np.abs(decoded[3][..., 0].astype(int) - decoded[3][..., 2]).max() <= 1


def test_deterministic_bytes(tmp_path):
    for name in ("a.avi", "b.avi"):
        with MjpegAviWriter(tmp_path / name, 30, (64, 40)) as w:
            for f in _frames(4):
                w.write(f)
    assert (tmp_path / "a.avi").read_bytes() == (tmp_path / "b.avi").read_bytes()
