"""State bounds: keep the agent's inputs inside the range its training showed (``RUN/state_bounds.npz``).

A network trained on synthetic clips has never seen the values real footage can give its inputs
(optical flow of roadside trees rushing past at highway speed, say), and an MLP extrapolates linearly
outside its training range, so a few such inputs can push the accident score to 1 on a harmless clip.
Winsorising each state dimension to the central part of its training distribution (the ``q``-th and
``100 - q``-th percentiles) leaves what training covered as it was and turns "further out than anything
seen" into "as far as anything seen". It acts at inference only (eval, explain, the app, faithfulness);
the networks are unchanged, and a run without the file acts exactly as before.

``drivex state-bounds RUN --data DATA`` fits the file from the run's own rollouts on its training clips.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from drivex.errors import WeightsError
from drivex.io.atomic import atomic_path

STATE_BOUNDS = "state_bounds.npz"
#: Default percentile: each dimension is clipped to its 5th and 95th percentile on the training clips.
DEFAULT_PERCENTILE = 5.0


@dataclass(frozen=True)
class StateBounds:
    """Per-dimension lower and upper bounds (each (S,)) of the state, and how they were fitted."""

    lo: np.ndarray
    hi: np.ndarray
    percentile: float
    n_states: int

    @property
    def dim(self) -> int:
        return int(self.lo.shape[0])

    def clamp(self, state: Tensor) -> Tensor:
        """(B, S) -> (B, S), each dimension clipped to [lo, hi]."""
        lo = torch.as_tensor(self.lo, device=state.device, dtype=state.dtype)
        hi = torch.as_tensor(self.hi, device=state.device, dtype=state.dtype)
        return torch.maximum(torch.minimum(state, hi), lo)

    def save(self, path: str | Path) -> None:
        with atomic_path(Path(path), suffix=".npz") as tmp:
            np.savez(tmp, lo=self.lo, hi=self.hi, percentile=np.float64(self.percentile), n_states=self.n_states)


def fit_state_bounds(states: np.ndarray, percentile: float = DEFAULT_PERCENTILE) -> StateBounds:
    """(N, S) training states -> their ``percentile``-th and ``100 - percentile``-th percentiles."""
    states = np.asarray(states, np.float64)
    if states.ndim != 2 or len(states) < 2:
        raise ValueError(f"need at least two states (N, S) to fit bounds, got shape {states.shape}")
    if not 0.0 <= percentile < 50.0:
        raise ValueError(f"percentile must be in [0, 50), got {percentile}")
    lo, hi = np.percentile(states, [percentile, 100.0 - percentile], axis=0)
    return StateBounds(lo.astype(np.float32), hi.astype(np.float32), float(percentile), int(len(states)))


def load_state_bounds(path: str | Path) -> StateBounds | None:
    """The bounds in ``path``, or None when there is no such file."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            bounds = StateBounds(z["lo"].astype(np.float32), z["hi"].astype(np.float32),
                                 float(z["percentile"]), int(z["n_states"]))
    except Exception as e:  # a damaged or foreign file: say which, never a traceback
        raise WeightsError(f"{path}: not a state-bounds file ({type(e).__name__})") from None
    if bounds.lo.ndim != 1 or bounds.lo.shape != bounds.hi.shape or not np.all(np.isfinite(bounds.lo)) \
            or not np.all(np.isfinite(bounds.hi)) or np.any(bounds.lo > bounds.hi):
        raise WeightsError(f"{path}: not a state-bounds file (bounds must be finite, 1-D and lo <= hi)")
    return bounds
