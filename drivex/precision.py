"""Reduced precision for the saliency model G: which one a machine runs natively, and the autocast for it.

G (MLNet's VGG-16 at 480x640 above all) is where the time goes; the agent's networks are small MLPs
on a 128-d state and gain nothing. So only G's forward passes run under autocast, in channels-last
layout, and their outputs come back as float32: fusion, state, fovea and the learner stay fp32, and
training keeps fp32 master weights (autocast never casts parameters in place).

``auto`` picks bf16 on a CPU that has AMX or AVX512-BF16 (oneDNN then runs bf16 convolutions
natively; elsewhere it emulates them and they are slower than fp32, so ``auto`` keeps fp32), bf16 on a
GPU that supports it and fp16 on other GPUs. The fovea stays fp32 under every setting: its pyramid
is a chain of matrix products that bf16 would make both slower on CPU and visibly less exact.
"""

from __future__ import annotations

import contextlib
import functools
import re
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from drivex.errors import DrivexError

if TYPE_CHECKING:
    import torch

# torch is imported inside the functions: the CLI takes PRECISIONS from here for its --precision
# choices, and `drivex CMD --help` should not pay for torch.

PRECISIONS = ("auto", "fp32", "bf16", "fp16")
"""Names accepted by ``--precision`` and ``train.precision``."""

#: What a --device or train.device may say (``cuda:N`` picks a GPU).
DEVICE_PATTERN = re.compile(r"cpu|cuda(:\d+)?|mps")


def check_device(device: str) -> str:
    """``device`` itself if this machine can run on it, else :class:`DrivexError` in one line (torch's own
    error for a misspelt or absent device is a RuntimeError deep inside the first tensor move)."""
    if not DEVICE_PATTERN.fullmatch(device):
        raise DrivexError(f"device must be cpu, cuda, cuda:N or mps, got {device!r}")
    if device.startswith("cuda"):
        import torch

        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        index = int(device.partition(":")[2] or 0)
        if index >= count:
            raise DrivexError(f"device {device}: this machine has {count or 'no'} CUDA device{'s' * (count != 1)}")
    elif device == "mps":
        import torch

        if not torch.backends.mps.is_available():
            raise DrivexError("device mps: this machine (or this torch build) has no Apple MPS device")
    return device


def _cpu_flags(path: str = "/proc/cpuinfo") -> set[str]:
    try:
        text = Path(path).read_text()
    except OSError:
        return set()
    for line in text.splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


@functools.cache
def cpu_bf16_native() -> bool:
    """True when this CPU computes bf16 convolutions in hardware (AMX tiles or AVX512-BF16) through oneDNN."""
    import torch

    if not torch.backends.mkldnn.is_available():
        return False
    amx = getattr(torch.cpu, "_is_amx_tile_supported", None)
    if amx is not None and amx():
        return True
    return bool({"avx512_bf16", "amx_bf16"} & _cpu_flags())


def resolve_precision(precision: str, device: str | torch.device = "cpu") -> str:
    """``auto`` -> the fastest safe precision on ``device``; the others are checked and returned as given.

    fp16 is refused on CPU: PyTorch's CPU kernels have no fast fp16 path and its range is not needed there.
    """
    import torch

    if precision not in PRECISIONS:
        raise DrivexError(f"unknown precision {precision!r} (choose from {', '.join(PRECISIONS)})")
    kind = torch.device(device).type
    if precision == "auto":
        if kind == "cuda":
            return "bf16" if torch.cuda.is_bf16_supported() else "fp16"
        return "bf16" if kind == "cpu" and cpu_bf16_native() else "fp32"
    if precision == "fp16" and kind == "cpu":
        raise DrivexError("fp16 is for GPUs; on CPU use bf16 (or auto)")
    return precision


def autocast(precision: str, device: str | torch.device = "cpu") -> contextlib.AbstractContextManager:
    """The autocast context of a resolved precision (a no-op for fp32)."""
    import torch

    if precision == "fp32":
        return contextlib.nullcontext()
    dtype = {"bf16": torch.bfloat16, "fp16": torch.float16}[precision]
    return torch.autocast(torch.device(device).type, dtype=dtype)


def prepare_model(model: torch.nn.Module, precision: str) -> torch.nn.Module:
    """Channels-last weights for reduced precision (oneDNN's and cuDNN's fast layout); fp32 is left as is."""
    import torch

    if precision != "fp32":
        model.to(memory_format=torch.channels_last)
    return model


def run_model(model: Callable, x: torch.Tensor, precision: str) -> tuple[torch.Tensor, ...]:
    """``model(x)`` under ``precision``'s autocast, the outputs as float32 (B, ...) tensors."""
    import torch

    if precision == "fp32":
        return model(x)
    with autocast(precision, x.device):
        outputs = model(x.contiguous(memory_format=torch.channels_last))
    return tuple(o.float() for o in outputs)
