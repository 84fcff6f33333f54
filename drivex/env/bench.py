"""Environment step cost with the bottom-up cache off, cold and warm, measured in one run.

An uncached step pays its share of the bottom-up pass plus the foveation and the top-down pass; with
a warm cache only the latter two remain. Reported: ms per step (episode time / steps, reset included)
and the ratio warm / uncached, the figure the issue asks to be at most 0.55.
"""

from __future__ import annotations

import time
from pathlib import Path

import torch

from drivex.attention.saliency import build_saliency_model
from drivex.data.datasets import open_dataset
from drivex.env.cache import BottomUpCache, FrameCache
from drivex.env.dashcam import DashcamEnv, EnvConfig
from drivex.env.observer import AttentionObserver


def _ms_per_step(env: DashcamEnv, batches: list, seed: int = 0) -> float:
    gen = torch.Generator().manual_seed(seed)
    steps, start = 0, time.perf_counter()
    for clips in batches:
        env.reset(options={"clips": clips})
        for _ in range(max(c.num_steps for c in clips)):
            env.step(torch.rand(len(clips), 3, generator=gen) * 2 - 1)
            steps += 1
    return 1000.0 * (time.perf_counter() - start) / steps


@torch.no_grad()
def bench_env(data: Path, model: str = "lite", batch_size: int = 5, n_batches: int = 2, repeats: int = 3) -> dict:
    """ms per env step: no cache, cold cache (first epoch), warm cache; medians of ``repeats`` passes."""
    clips = list(open_dataset(data, "training"))[: batch_size * n_batches]
    batches = [clips[i:i + batch_size] for i in range(0, len(clips), batch_size)]
    net = build_saliency_model(model)
    observer = AttentionObserver(net, net.input_shape)
    # Frames are cached in both settings, so the comparison isolates the bottom-up cache.
    frames = FrameCache()
    plain = DashcamEnv(clips, observer, EnvConfig(batch_size=batch_size), frame_cache=frames)
    _ms_per_step(plain, batches)  # warm-up: decode frames, build kernels
    uncached = sorted(_ms_per_step(plain, batches) for _ in range(repeats))[repeats // 2]
    cached_env = DashcamEnv(clips, observer, EnvConfig(batch_size=batch_size), frame_cache=frames,
                            bottom_up_cache=BottomUpCache())
    cold = _ms_per_step(cached_env, batches)
    warm = sorted(_ms_per_step(cached_env, batches) for _ in range(repeats))[repeats // 2]
    return {"model": model, "input_shape": list(net.input_shape), "batch_size": batch_size,
            "threads": torch.get_num_threads(), "ms_per_step_uncached": uncached, "ms_per_step_cold_cache": cold,
            "ms_per_step_warm_cache": warm, "warm_over_uncached": warm / uncached}


def format_env_bench(r: dict) -> str:
    return (f"env step ({r['model']} {r['input_shape'][0]}x{r['input_shape'][1]}, batch {r['batch_size']}, "
            f"{r['threads']} threads): uncached {r['ms_per_step_uncached']:.1f} ms, cold cache "
            f"{r['ms_per_step_cold_cache']:.1f} ms, warm cache {r['ms_per_step_warm_cache']:.1f} ms "
            f"-> warm/uncached = {r['warm_over_uncached']:.2f} (target <= 0.55)")
