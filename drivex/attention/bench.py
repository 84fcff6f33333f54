"""Speed and cost of the observation model: ms per forward and GFLOPs of each saliency model at
its default input (batch 1 and 5), and ms per foveation. Printed by ``drivex bench``.

Timings are medians over a few runs after a warm-up (the first calls build oneDNN kernels), on
the current torch thread setting; FLOPs are counted, not timed.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import torch

from drivex.attention.flops import count_flops
from drivex.attention.fovea import Fovea
from drivex.attention.saliency import SALIENCY_MODELS, build_saliency_model


def _median_ms(fn: Callable[[], object], repeats: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000.0 * sorted(times)[len(times) // 2]


@torch.no_grad()
def bench_attention(models: tuple[str, ...] = tuple(SALIENCY_MODELS), batches: tuple[int, ...] = (1, 5),
                    repeats: int = 3, seed: int = 0) -> dict:
    """``{name: {"input_shape", "gflops_per_frame", "ms_batch1", "gflops_batch1", ..., "fovea_ms_batch1", ...},
    "threads": n}`` for each model in ``models`` at its default input shape."""
    gen = torch.Generator().manual_seed(seed)
    result: dict = {"threads": torch.get_num_threads()}
    for name in models:
        model = build_saliency_model(name).eval()
        fovea = Fovea(model.input_shape)
        entry: dict = {"input_shape": list(model.input_shape)}
        for batch in batches:
            frames = torch.randn(batch, 3, *model.input_shape, generator=gen)
            fixation = torch.tensor([[model.input_shape[1] / 3, model.input_shape[0] / 2]]).repeat(batch, 1)
            # VGG at 480x640 takes seconds a frame on CPU: fewer repeats keep the bench short.
            reps = 1 if name == "mlnet" and batch > 1 else repeats
            entry[f"ms_batch{batch}"] = _median_ms(lambda m=model, x=frames: m(x), reps,
                                                   warmup=1 if name == "mlnet" else 2)
            entry[f"gflops_batch{batch}"] = count_flops(model, frames) / 1e9
            entry[f"fovea_ms_batch{batch}"] = _median_ms(
                lambda f=fovea, x=frames, p=fixation: f(x, p), repeats)
        entry["gflops_per_frame"] = entry[f"gflops_batch{batches[0]}"] / batches[0]
        result[name] = entry
    return result


def format_bench(result: dict) -> str:
    """Human-readable lines of :func:`bench_attention`'s result."""
    lines = [f"attention (torch threads: {result['threads']})"]
    for name, entry in result.items():
        if name == "threads":
            continue
        h, w = entry["input_shape"]
        cols = [f"{name:>6} {h}x{w}: {entry['gflops_per_frame']:.2f} GFLOPs/frame"]
        cols += [f"b{k[len('ms_batch'):]} {v:.1f} ms" for k, v in entry.items() if k.startswith("ms_batch")]
        cols += [f"fovea b{k[len('fovea_ms_batch'):]} {v:.1f} ms" for k, v in entry.items()
                 if k.startswith("fovea_ms_batch")]
        lines.append(", ".join(cols))
    return "\n".join(lines)
