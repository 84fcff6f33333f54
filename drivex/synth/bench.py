"""Speed benchmark of the generator: render + MJPG encode of the dashcam and attention videos."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import cv2

from drivex.synth.config import SCENARIOS, SynthConfig
from drivex.synth.generate import ClipPlan, make_clip


def bench_synth(seconds: float = 20.0, size: tuple[int, int] = (792, 330), clip_seconds: float = 5.0,
                verbose: bool = True, **knobs) -> dict:
    """Generate clips (cycling scenarios, labels and the weather/light mix) for about ``seconds`` of wall time
    in this process with one OpenCV thread, and return frames per second.

    ``fps_wall`` is frames over wall time, ``fps_cpu`` frames over this process's CPU time: on a shared
    machine the latter is the per-core figure (the wall clock also counts time other processes took).
    Everything a clip costs is included: simulation, gaze, rendering, encoding both videos, writing files.
    ``knobs`` are further :class:`SynthConfig` fields (e.g. ``ground="moving"``, ``passing=1.0``).
    """
    cv2.setNumThreads(1)
    cfg = SynthConfig(seconds=clip_seconds, width=size[0], height=size[1], **knobs)
    names = list(SCENARIOS.values())
    frames = clips = 0
    with tempfile.TemporaryDirectory() as tmp:
        wall0, cpu0 = time.perf_counter(), time.process_time()
        while time.perf_counter() - wall0 < seconds or clips == 0:
            plan = ClipPlan(clips, "training", clips % 2, clips % 4 == 2, names[clips % len(names)], f"{clips:03d}")
            make_clip(cfg, plan, Path(tmp))
            frames += cfg.frames
            clips += 1
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    result = {"frames": frames, "clips": clips, "size": f"{size[0]}x{size[1]}", "wall_s": round(wall, 3),
              "cpu_s": round(cpu, 3), "fps_wall": round(frames / wall, 1), "fps_cpu": round(frames / cpu, 1)}
    if verbose:
        print(f"synth: {frames} frames ({clips} clips, {result['size']}) in {wall:.2f} s wall / {cpu:.2f} s CPU: "
              f"{result['fps_wall']} frames/s wall, {result['fps_cpu']} frames/s per core (CPU time)")
    return result


if __name__ == "__main__":
    bench_synth()
