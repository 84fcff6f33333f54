"""Training curves (losses, entropy temperature, validation metrics) to ``RUN/train.rrd``.

Names are namespaced like cleanrl's: the learners' losses go under ``losses/``, the rest under
``charts/`` unless the caller already wrote a namespace (``"val/AP"``). Timeline ``step`` (update or
environment step, whatever the caller counts). The file appears under its name only on a clean close.
"""

from __future__ import annotations

import contextlib
import math
import re
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType

import rerun as rr

from drivex.io.atomic import atomic_path
from viewers.blueprint import training_blueprint

APP_ID = "drivex_train"
LOSS_NAMES = frozenset({"critic", "actor", "policy_accident", "policy_fixation", "autoencoder", "alpha"})
"""Bare names that go under ``losses/``."""

_UNSAFE = re.compile(r"[^A-Za-z0-9_\-./@]")


def series_path(name: str) -> str:
    """Entity path of one curve: ``"critic"`` -> ``"losses/critic"``, ``"val/AP"`` unchanged."""
    name = _UNSAFE.sub("_", name.strip().strip("/"))
    if not name:
        raise ValueError("empty series name")
    if "/" in name:
        return name
    return f"losses/{name}" if name in LOSS_NAMES else f"charts/{name}"


class TrainingCurveLogger:
    """``log_scalars(step, {"critic": 0.3, "val/AP": 0.6})`` per step; ``close()`` (or ``with``) at the end.

    ``path`` is the ``.rrd`` file, or a run folder, in which case the file is ``path/train.rrd``.
    Non-finite values are skipped (a NaN loss shows as a gap, not a broken axis). The blueprint (one view
    per curve, a tab per namespace) is sent on close, once every curve's name is known.
    """

    def __init__(self, path: str | Path):
        path = Path(path)
        if path.is_dir() or path.suffix != ".rrd":
            path = path / "train.rrd"
        self.path = path
        self._stack = contextlib.ExitStack()
        tmp = self._stack.enter_context(atomic_path(self.path))
        self.rec = rr.RecordingStream(APP_ID)
        self.rec.save(str(tmp))
        self.rec.send_recording_name(self.path.parent.name or "train")
        self._series: dict[str, None] = {}  # insertion-ordered set
        self._closed = False

    @property
    def series(self) -> list[str]:
        """Entity paths of the curves logged so far, in first-seen order."""
        return list(self._series)

    def log_scalars(self, step: int, values: Mapping[str, float]) -> None:
        """Log one value per curve at ``step``."""
        if self._closed:
            raise RuntimeError("TrainingCurveLogger is closed")
        self.rec.set_time("step", sequence=int(step))
        for name, value in values.items():
            v = float(value)
            if not math.isfinite(v):
                continue
            path = series_path(name)
            if path not in self._series:
                self.rec.log(path, rr.SeriesLines(names=path.split("/", 1)[-1], widths=1.5), static=True)
                self._series[path] = None
            self.rec.log(path, rr.Scalars(v))

    def close(self, _exc: BaseException | None = None) -> None:
        """Send the blueprint, flush, and move the file into place (only without error)."""
        if self._closed:
            return
        self._closed = True
        try:
            if _exc is None:
                self.rec.send_blueprint(training_blueprint(self._series), make_active=True, make_default=True)
            self.rec.flush()
            self.rec.disconnect()
        finally:
            if _exc is None:
                self._stack.close()
            else:
                self._stack.__exit__(type(_exc), _exc, _exc.__traceback__)

    def __enter__(self) -> TrainingCurveLogger:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close(exc)
