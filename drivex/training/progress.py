"""A small progress bar on stderr that shows running numbers (loss, reward) beside the count."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


class Progress:
    """``for x in Progress(items, "epoch 3"): ...; bar.set(loss=0.1)``. Silent when ``enabled`` is False.

    On a terminal the bar is redrawn in place; into a file or a pipe (a log, a batch job) it is written as a
    plain line every :attr:`LOG_EVERY_S` seconds and at the end, without carriage returns or escapes."""

    LOG_EVERY_S = 30.0

    def __init__(self, items: Iterable[T], label: str, total: int | None = None, enabled: bool = True):
        self.items = items
        self.label = label
        self.total = total if total is not None else (len(items) if hasattr(items, "__len__") else None)
        self.enabled = enabled
        self.values: dict[str, float] = {}
        self._tty = sys.stderr.isatty()
        self._last = 0.0 if self._tty else time.monotonic()
        self._logged: tuple | None = None  # (count, values) of the last line written into a log

    def set(self, **values: float) -> None:
        self.values.update(values)

    def _draw(self, done: int, start: float, final: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled or (not final and now - self._last < (0.2 if self._tty else self.LOG_EVERY_S)):
            return
        if final and not self._tty and self._logged == (done, tuple(self.values.items())):
            return  # a log's last line already says it
        self._last, self._logged = now, (done, tuple(self.values.items()))
        elapsed = now - start
        if self.total:
            frac = done / self.total
            bar = "#" * int(24 * frac) + "-" * (24 - int(24 * frac))
            eta = elapsed / frac - elapsed if frac > 0 else 0.0
            head = f"{self.label} [{bar}] {done}/{self.total} {elapsed:.0f}s<{eta:.0f}s"
        else:
            head = f"{self.label} {done} {elapsed:.0f}s"
        tail = " ".join(f"{k}={v:.4g}" for k, v in self.values.items())
        line = f"{head} {tail}".rstrip()
        sys.stderr.write(f"\r{line}\033[K" + ("\n" if final else "") if self._tty else line + "\n")
        sys.stderr.flush()

    def __iter__(self) -> Iterator[T]:
        start, done = time.monotonic(), 0
        for item in self.items:
            yield item
            done += 1
            self._draw(done, start)
        self._draw(done, start, final=True)
