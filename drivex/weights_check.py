"""Checks that loaded weights hold numbers: a NaN or infinite parameter is refused before any use.

Without this, a checkpoint of a training run that diverged loads silently, and every score it gives
is NaN (``explain`` reported "max score: nan" with exit status 0).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import torch

from drivex.errors import WeightsError

#: How many offending tensors a message names before "(and N more)".
_LISTED = 3


def floating_tensors(obj: Any, prefix: str = "") -> Iterator[tuple[str, torch.Tensor]]:
    """(dotted name, tensor) of every floating-point tensor in nested dicts, lists and tuples."""
    if isinstance(obj, torch.Tensor):
        if obj.is_floating_point() or obj.is_complex():
            yield prefix.rstrip("."), obj
    elif isinstance(obj, Mapping):
        for key, value in obj.items():
            yield from floating_tensors(value, f"{prefix}{key}.")
    elif isinstance(obj, Sequence) and not isinstance(obj, str | bytes):
        for i, value in enumerate(obj):
            yield from floating_tensors(value, f"{prefix}{i}.")


def nonfinite_tensors(obj: Any) -> list[str]:
    """Names of the floating-point tensors in ``obj`` that hold a NaN or an infinity."""
    return [name for name, t in floating_tensors(obj) if t.numel() and not bool(torch.isfinite(t).all())]


def require_finite(obj: Any, path: str | Path, what: str = "weights") -> None:
    """Raise :class:`WeightsError` naming ``path`` if any floating-point tensor of ``obj`` is not finite."""
    bad = nonfinite_tensors(obj)
    if not bad:
        return
    shown = ", ".join(bad[:_LISTED]) + (f" (and {len(bad) - _LISTED} more)" if len(bad) > _LISTED else "")
    raise WeightsError(f"{path}: {what} hold NaN or infinite values in {len(bad)} tensor(s): {shown} "
                       "(a diverged training run?); use another checkpoint")
