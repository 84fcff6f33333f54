"""What a video's container says about its frame timing, read from the headers without decoding.

drivex steps through a video at a fixed rate (frame k is at ``k / fps``), so it needs a rate the
container states and the same interval between every two frames. OpenCV hides both problems: an AVI
without a rate is read at FFmpeg's guess of 25 fps, and a variable-frame-rate MP4 at its average rate,
so every time (first alarm, time to accident) would be silently wrong. Two containers are checked:

- AVI (RIFF): the video stream header's ``dwRate / dwScale`` (and the main header's
  ``dwMicroSecPerFrame``); all zero means no frame rate.
- MP4 / MOV (ISO BMFF): the video track's ``stts`` (decoding time to sample) table; more than one
  sample duration means a variable frame rate.

Other containers (MKV, WebM, ...) are not parsed; OpenCV's frame rate is taken as it is.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from drivex.errors import VideoError

_MP4_CONTAINERS = {b"trak", b"mdia", b"minf", b"stbl"}
_MAX_MOOV_BYTES = 256 << 20
"""A movie box larger than this is not read (it would be hours of video); its timing is not checked."""


@dataclass(frozen=True)
class ContainerTiming:
    """Frame timing as the container states it."""

    has_rate: bool = True
    """False when the container gives no frame rate at all."""
    frame_gap_range_s: tuple[float, float] | None = None
    """(shortest, longest) interval between frames when they differ (variable frame rate), else None."""


def read_timing(path: Path) -> ContainerTiming:
    """The timing of ``path`` from its headers; an unknown or unparsable container gives the default."""
    try:
        with open(path, "rb") as f:
            head = f.read(12)
            if head[:4] == b"RIFF" and head[8:12] == b"AVI ":
                return _avi_timing(f)
            if head[4:8] in (b"ftyp", b"moov", b"mdat", b"free", b"wide", b"skip"):
                return _mp4_timing(f)
    except (OSError, struct.error, ValueError):
        pass  # a damaged header is the decoder's to report
    return ContainerTiming()


def check_timing(path: Path) -> None:
    """Raise :class:`VideoError` for a video without a frame rate or with a variable one."""
    timing = read_timing(path)
    if not timing.has_rate:
        raise VideoError(f"{path}: the container gives no frame rate; re-encode it at a constant rate "
                         "(e.g. ffmpeg -i IN -r 30 OUT.mp4)")
    if timing.frame_gap_range_s is not None:
        lo, hi = timing.frame_gap_range_s
        raise VideoError(f"{path}: variable frame rate (frames {lo * 1e3:.0f} to {hi * 1e3:.0f} ms apart); drivex "
                         "needs a constant rate: re-encode it (e.g. ffmpeg -i IN -r 30 OUT.mp4)")


def _avi_timing(f: BinaryIO) -> ContainerTiming:
    header = f.read(64 << 10)  # hdrl comes first and is small
    avih = header.find(b"avih")
    strh = header.find(b"strh")
    while strh >= 0 and header[strh + 8:strh + 12] != b"vids":  # the video stream's header
        strh = header.find(b"strh", strh + 4)
    if avih < 0 or strh < 0:
        return ContainerTiming()
    (usec_per_frame,) = struct.unpack("<I", header[avih + 8:avih + 12])
    scale, rate = struct.unpack("<II", header[strh + 28:strh + 36])
    return ContainerTiming(has_rate=(scale > 0 and rate > 0) or usec_per_frame > 0)


def _boxes(data: bytes):
    pos = 0
    while pos + 8 <= len(data):
        size, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = pos + 8
        if size == 1:
            (size,) = struct.unpack(">Q", data[pos + 8:pos + 16])
            body = pos + 16
        elif size == 0:
            size = len(data) - pos
        if size < body - pos:
            return
        yield kind, data[body:pos + size]
        pos += size


def _find_moov(f: BinaryIO) -> bytes | None:
    f.seek(0)
    while True:
        header = f.read(8)
        if len(header) < 8:
            return None
        size, kind = struct.unpack(">I4s", header)
        header_len = 8
        if size == 1:
            (size,) = struct.unpack(">Q", f.read(8))
            header_len = 16
        if kind == b"moov":
            length = (size - header_len) if size else _MAX_MOOV_BYTES
            return f.read(length) if length <= _MAX_MOOV_BYTES else None
        if size < header_len:
            return None
        f.seek(size - header_len, 1)


def _video_stts(trak: bytes) -> tuple[int, bytes] | None:
    """(time scale, stts payload) of a video track, None for other tracks."""
    mdia = next((b for k, b in _boxes(trak) if k == b"mdia"), None)
    if mdia is None:
        return None
    boxes = dict(_boxes(mdia))
    hdlr, mdhd = boxes.get(b"hdlr"), boxes.get(b"mdhd")
    if hdlr is None or mdhd is None or hdlr[8:12] != b"vide":
        return None
    timescale = struct.unpack(">I", mdhd[12:16] if mdhd[0] == 0 else mdhd[20:24])[0]
    stbl = dict(_boxes(dict(_boxes(boxes.get(b"minf", b""))).get(b"stbl", b"")))
    stts = stbl.get(b"stts")
    return None if stts is None or timescale == 0 else (timescale, stts)


def _mp4_timing(f: BinaryIO) -> ContainerTiming:
    moov = _find_moov(f)
    if moov is None:
        return ContainerTiming()
    for kind, trak in _boxes(moov):
        found = _video_stts(trak) if kind == b"trak" else None
        if found is None:
            continue
        timescale, stts = found
        (count,) = struct.unpack(">I", stts[4:8])
        entries = [struct.unpack(">II", stts[8 + 8 * i:16 + 8 * i]) for i in range(min(count, (len(stts) - 8) // 8))]
        # The last sample's duration is often cut or padded by the muxer: it says nothing about the rate.
        if entries and entries[-1][0] == 1:
            entries = entries[:-1]
        elif entries:
            entries[-1] = (entries[-1][0] - 1, entries[-1][1])
        deltas = {d for n, d in entries if n > 0 and d > 0}
        if not deltas:
            return ContainerTiming(has_rate=bool(entries) or count > 0)
        lo, hi = min(deltas), max(deltas)
        if hi > lo * 1.01 + 1:  # a tick of rounding (29.97 fps in a 1000 Hz scale) is constant
            return ContainerTiming(frame_gap_range_s=(lo / timescale, hi / timescale))
        return ContainerTiming()
    return ContainerTiming()
