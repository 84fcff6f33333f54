"""Weight averaging over epochs (stochastic weight averaging, Izmailov et al. 2018).

`train.average_from: K` keeps the running mean of the agent's networks as they stand at the end of
epochs K, K+1, ...; `drivex train` validates it every epoch (``val_average/*``) and writes it as
``agent_average.pt``, and ``train.select: average`` makes it the run's ``agent_best.pt``. One averaged
agent instead of one epoch picked by a dozen validation clips: on the synthetic benchmark neighbouring
epochs differ as much as training seeds do (docs/experiments.md, "Averaging the epochs").
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import torch
from torch import Tensor, nn


class WeightAverage:
    """Running mean of a module's floating-point weights and buffers, one :meth:`update` at a time.

    Integer buffers (counters) take the latest value. The mean is an incremental one,
    m_n = m_{n-1} + (w_n - m_{n-1}) / n, in the weights' own dtype.
    """

    def __init__(self) -> None:
        self.count = 0
        self.mean: dict[str, Tensor] | None = None

    def update(self, module: nn.Module) -> None:
        """Add the module's current weights to the mean."""
        self.count += 1
        state = module.state_dict()
        if self.mean is None:
            self.mean = {k: v.detach().clone() for k, v in state.items()}
            return
        with torch.no_grad():
            for k, v in state.items():
                if torch.is_floating_point(v):
                    self.mean[k].add_(v.detach() - self.mean[k], alpha=1.0 / self.count)
                else:
                    self.mean[k].copy_(v)

    @contextmanager
    def swapped_into(self, module: nn.Module) -> Iterator[nn.Module]:
        """Within the block the module holds the mean; its own weights come back afterwards."""
        if self.mean is None:
            raise RuntimeError("WeightAverage: nothing averaged yet")
        own = {k: v.detach().clone() for k, v in module.state_dict().items()}
        module.load_state_dict(self.mean)
        try:
            yield module
        finally:
            module.load_state_dict(own)

    def state_dict(self) -> dict[str, Any]:
        return {"count": self.count, "mean": self.mean}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.count = int(state["count"])
        self.mean = None if state["mean"] is None else {k: v.clone() for k, v in state["mean"].items()}
