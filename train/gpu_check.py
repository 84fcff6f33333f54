"""The GPU figures of issue 13, measured in one process (run by train/gpu_check.sh; a few minutes on one GPU).

Prints, for DRIVE's MLNet at 480x640 on the GPU:
  - explain steps/s (a DRIVE-format run: MLNet + SAC, seeded random weights) in fp32 eager and under
    bf16 / fp16 autocast with channels-last, and each one's speed-up over fp32;
  - environment steps/s (batch 5, bottom-up cache off) in the same precisions.
The short td3_mlnet training run is started by the shell script. Steps are timed after a warm-up
(cuDNN autotuning, first-call allocations) with torch.cuda.synchronize() around the timed region.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import torch


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def explain_steps_per_s(run: Path, video: Path, precision: str, warmup_steps: int = 16, device: str = "cuda") -> float:
    from drivex.explain.runner import VideoExplainer
    from drivex.runs import load_run

    agent = load_run(run, device=device, precision=precision)
    times = []
    for _ in VideoExplainer(agent, video):
        _sync(device)
        times.append(time.perf_counter())
    steady = times[warmup_steps:]
    return (len(steady) - 1) / (steady[-1] - steady[0])


def env_steps_per_s(data: Path, precision: str, batch_size: int = 5, device: str = "cuda") -> float:
    from drivex.attention.saliency import build_saliency_model
    from drivex.data.datasets import open_dataset
    from drivex.env.dashcam import DashcamEnv, EnvConfig
    from drivex.env.observer import AttentionObserver

    torch.manual_seed(0)
    model = build_saliency_model("mlnet", (480, 640))
    observer = AttentionObserver(model, model.input_shape, precision=precision).to(device)
    clips = list(open_dataset(data, "training"))[:batch_size * 2]
    env = DashcamEnv(clips, observer, EnvConfig(batch_size=batch_size), device=device)
    gen = torch.Generator().manual_seed(0)
    result = 0.0
    for _ in range(2):  # the first pass warms up
        steps, start = 0, time.perf_counter()
        for lo in range(0, len(clips), batch_size):
            batch = clips[lo:lo + batch_size]
            env.reset(options={"clips": batch})
            for _ in range(max(c.num_steps for c in batch)):
                env.step((torch.rand(len(batch), 3, generator=gen) * 2 - 1).to(device))
                steps += 1
        _sync(device)
        result = steps / (time.perf_counter() - start)
    return result


def main(work: Path) -> dict:
    from drivex.bench_all import drive_format_run, moving_video
    from drivex.precision import resolve_precision
    from drivex.synth import SynthConfig, generate

    if not torch.cuda.is_available():
        sys.exit("gpu_check: no CUDA GPU visible to torch")
    torch.backends.cudnn.benchmark = True
    reduced = resolve_precision("auto", "cuda")
    precisions = ["fp32", reduced] + (["fp16"] if reduced == "bf16" else [])
    out: dict = {"gpu": torch.cuda.get_device_name(0), "torch": torch.__version__, "auto": reduced}
    run = drive_format_run(work / "drive_run")
    video = moving_video(work / "v.avi", 20.0)  # 120 steps at the default interval
    data = work / "bench"
    generate(data, SynthConfig(clips=12, seconds=4.0, seed=0), progress=False)
    for key, fn in (("explain_steps_per_s", lambda p: explain_steps_per_s(run, video, p)),
                    ("env_steps_per_s", lambda p: env_steps_per_s(data, p))):
        out[key] = {p: fn(p) for p in precisions}
        for p in precisions[1:]:
            out[key][f"{p}_over_fp32"] = out[key][p] / out[key]["fp32"]
        print(f"{key}: " + ", ".join(f"{k} {v:.2f}" for k, v in out[key].items()), flush=True)
    return out


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        print(json.dumps(main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tmp))))
