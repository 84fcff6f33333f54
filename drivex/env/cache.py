"""Caches for work that does not depend on the agent's actions.

Bottom-up saliency and the feature volume depend only on the frame and the model weights, and the
letterboxed frame only on the video and the input shape. Keys include a fingerprint of the video file
(path, size, modification time) and, for bottom-up results, of the model's weights, so a changed model
or a replaced video never gets a stale entry. Both caches are LRU with a byte budget; the bottom-up
cache can also persist to disk as memory-mapped fp16 ``.npy`` files.
"""

from __future__ import annotations

import hashlib
import os
from collections import OrderedDict
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch

from drivex.io.atomic import atomic_path


def video_key(path: str | Path) -> str:
    """Identity of a video file: its resolved path, size and modification time."""
    p = Path(path).resolve()
    st = p.stat()
    return hashlib.sha1(f"{p}|{st.st_size}|{st.st_mtime_ns}".encode()).hexdigest()[:16]


class LRUStore:
    """An in-memory LRU mapping with a budget in bytes (values are numpy arrays or tuples of them)."""

    def __init__(self, max_bytes: int):
        self.max_bytes = int(max_bytes)
        self._items: OrderedDict[object, tuple[object, int]] = OrderedDict()
        self.bytes = 0
        self.hits = 0
        self.misses = 0

    def get(self, key: object):
        item = self._items.get(key)
        if item is None:
            self.misses += 1
            return None
        self.hits += 1
        self._items.move_to_end(key)
        return item[0]

    def put(self, key: object, value, nbytes: int) -> None:
        if nbytes > self.max_bytes:
            return
        if key in self._items:
            self.bytes -= self._items.pop(key)[1]
        self._items[key] = (value, nbytes)
        self.bytes += nbytes
        while self.bytes > self.max_bytes:
            _, (_, n) = self._items.popitem(last=False)
            self.bytes -= n

    def clear(self) -> None:
        self._items.clear()
        self.bytes = 0

    def __len__(self) -> int:
        return len(self._items)


class FrameCache:
    """Letterboxed uint8 frames (H, W, 3) keyed by (video, frame index, input shape, variant)."""

    def __init__(self, max_bytes: int = 2 << 30):
        self.store = LRUStore(max_bytes)

    def get_many(self, video: str | Path, indices: Sequence[int], input_shape: tuple[int, int],
                 load: Callable[[list[int]], list[np.ndarray]], variant: object = None) -> list[np.ndarray]:
        """Frames at ``indices``; the missing ones come from ``load(missing_indices)`` in one call.
        ``variant`` keeps other renderings of the same frames apart (a mirrored clip's)."""
        vkey = video_key(video)
        found = {i: self.store.get((vkey, i, input_shape, variant)) for i in indices}
        missing = [i for i, v in found.items() if v is None]
        if missing:
            for i, frame in zip(missing, load(missing), strict=True):
                self.store.put((vkey, i, input_shape, variant), frame, frame.nbytes)
                found[i] = frame
        return [found[i] for i in indices]


class BottomUpCache:
    """Cache of (S_bu normalised (1, h, w), V (C, h, w)) per (video, frame, model weights, input shape).

    Values are stored (and always returned) in ``dtype``; the environment rounds freshly computed
    bottom-up results to the same dtype, so a hit and a miss give bit-identical observations.
    """

    def __init__(self, max_bytes: int = 2 << 30, disk_dir: str | Path | None = None,
                 dtype: torch.dtype = torch.float16):
        self.memory = LRUStore(max_bytes)
        self.disk_dir = None if disk_dir is None else Path(disk_dir)
        self.dtype = dtype
        self._np_dtype = torch.empty(0, dtype=dtype).numpy().dtype
        self.model_key = ""

    def bind(self, model_key: str, input_shape: tuple[int, int]) -> None:
        """Serve entries of this model and input shape only (cheap when unchanged)."""
        key = f"{model_key}_{input_shape[0]}x{input_shape[1]}_{self._np_dtype}"
        if key != self.model_key:
            self.memory.clear()
            self.model_key = key

    def _disk_path(self, vkey: str, index: int) -> Path | None:
        if self.disk_dir is None:
            return None
        return self.disk_dir / self.model_key / vkey / f"{index:06d}.npy"

    def get(self, vkey: str, index: int) -> np.ndarray | None:
        """The stored (1 + C, h, w) array: saliency in channel 0, the volume after it."""
        assert self.model_key, "bind() the cache to a model first"
        value = self.memory.get((self.model_key, vkey, index))
        if value is not None:
            return value
        path = self._disk_path(vkey, index)
        if path is not None and path.exists():
            value = np.load(path, mmap_mode="r")
            self.memory.put((self.model_key, vkey, index), value, value.nbytes)
            return value
        return None

    def put(self, vkey: str, index: int, value: np.ndarray) -> None:
        value = np.ascontiguousarray(value, dtype=self._np_dtype)
        self.memory.put((self.model_key, vkey, index), value, value.nbytes)
        path = self._disk_path(vkey, index)
        if path is not None and not path.exists():
            with atomic_path(path) as tmp:
                np.save(tmp, value)

    def stats(self) -> dict[str, int]:
        return {"hits": self.memory.hits, "misses": self.memory.misses, "entries": len(self.memory),
                "bytes": self.memory.bytes, "disk": int(self.disk_dir is not None and os.path.isdir(self.disk_dir))}
