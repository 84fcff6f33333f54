"""Saved predictions in DRIVE's ``results.npz`` layout, loaded and validated.

DRIVE's test script saves ``np.savez(results, pred_scores=(N, T), gt_labels=(N,), pred_fixations=(N, T, 2),
gt_fixations=(N, T, 2), toas=(N,), vids=...)``; ``toas`` are seconds, ``-1/fps`` for non-accident clips,
fixations are model-input pixels with a true (0, 0) meaning "no fixation". drivex writes the same layout,
so results made by either code are scored by one implementation.
"""

from __future__ import annotations

import warnings
import zipfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.lib.npyio import NpzFile

from drivex.errors import DataError, some_of
from drivex.io.atomic import atomic_path

REQUIRED_KEYS = ("pred_scores", "gt_labels", "toas")
FIXATION_KEYS = ("pred_fixations", "gt_fixations")
T = TypeVar("T")


@dataclass(frozen=True)
class EvalResults:
    """Per-step predictions of N clips of T steps, with their ground truth.

    Shapes: ``scores`` (N, T) as stored (DRIVE keeps float32); ``labels`` (N,) int in {0, 1};
    ``toa_s`` (N,) float64 seconds; ``pred_fixations`` / ``gt_fixations`` (N, T, 2) (x, y) or None
    (DAD has no fixations); ``vids`` (N, ...) clip identifiers or None; ``input_hw`` the model input
    (H, W) the fixations are in (drivex stores it; DRIVE's files lack it and mean its 480x640).
    """

    scores: np.ndarray
    labels: np.ndarray
    toa_s: np.ndarray
    pred_fixations: np.ndarray | None = None
    gt_fixations: np.ndarray | None = None
    vids: np.ndarray | None = None
    input_hw: tuple[int, int] | None = None

    @property
    def n_clips(self) -> int:
        return int(self.scores.shape[0])

    @property
    def n_steps(self) -> int:
        return int(self.scores.shape[1])

    @property
    def is_accident(self) -> np.ndarray:
        """(N,) bool; DRIVE tests ``label > 0``."""
        return self.labels > 0

    @property
    def has_fixations(self) -> bool:
        return self.pred_fixations is not None and self.gt_fixations is not None

    def with_predictions(self, scores: np.ndarray, pred_fixations: np.ndarray | None) -> EvalResults:
        """The same clips and ground truth with other predictions (used by the baselines)."""
        return EvalResults(scores, self.labels, self.toa_s, pred_fixations, self.gt_fixations, self.vids,
                           self.input_hw)


def validate(results: EvalResults, source: str | Path | None = None) -> EvalResults:
    """Check shapes and values; raise :class:`DataError` naming ``source`` on the first problem."""
    scores, labels, toa = results.scores, results.labels, results.toa_s
    _check(scores.ndim == 2 and scores.size > 0, f"pred_scores must be a non-empty (N, T) array, got shape "
           f"{scores.shape}", source)
    _check(np.issubdtype(scores.dtype, np.number) and not np.issubdtype(scores.dtype, np.complexfloating),
           f"pred_scores must be real numbers, got {scores.dtype}", source)
    n = scores.shape[0]
    for name, arr in (("gt_labels", labels), ("toas", toa)):
        _check(arr.shape == (n,), f"{name} must have shape ({n},) to match pred_scores {scores.shape}, "
               f"got {arr.shape}", source)
    _check(bool(np.isfinite(scores).all()), f"pred_scores has {int((~np.isfinite(scores)).sum())} NaN or "
           "infinite values", source)
    _check(bool(np.isfinite(toa).all()), "toas has NaN or infinite values", source)
    outside = int(((scores < 0) | (scores > 1)).sum())
    if outside:  # the ranking metrics still hold, the 0.5-threshold ones (R@0.5, mTTA@0.5) assume a probability
        warnings.warn(f"{source or 'pred_scores'}: {outside} scores lie outside [0, 1] (range {scores.min():.3g} to "
                      f"{scores.max():.3g}); the @0.5 metrics assume probabilities", stacklevel=2)
    _check(bool(np.isin(labels, (0, 1)).all()), "gt_labels must be 0 or 1", source)
    _check(bool(labels.any()), "no accident clip (every gt_labels is 0): AP and recall are undefined", source)
    early = np.flatnonzero((labels == 1) & (toa < 0))
    if early.size:
        _check(False, f"toas: {early.size} accident clip(s) have a negative toa (the first: clip {int(early[0])}); "
               "an accident's toa is its time of contact in seconds, 0 or later", source)
    for name, arr in (("pred_fixations", results.pred_fixations), ("gt_fixations", results.gt_fixations)):
        if arr is not None:
            _check(arr.shape == (*scores.shape, 2), f"{name} must have shape {(*scores.shape, 2)}, "
                   f"got {arr.shape}", source)
            _check(bool(np.isfinite(arr).all()), f"{name} has NaN or infinite values", source)
    _check((results.pred_fixations is None) == (results.gt_fixations is None),
           "pred_fixations and gt_fixations must be given together", source)
    if results.vids is not None:
        _check(len(results.vids) == n, f"vids has {len(results.vids)} entries for {n} clips", source)
    return results


def require_npz_file(path: Path, what: str = "file") -> None:
    """:class:`DataError` unless ``path`` is a file (a folder and a missing path are told apart)."""
    if path.is_dir():
        raise DataError(f"is a folder; give the {what} (.npz)", path)
    if not path.is_file():
        raise DataError(f"{what} not found", path)


def unreadable_npz(e: Exception) -> str:
    """What to say of a file ``np.load`` could not read as an archive of arrays."""
    if isinstance(e, ValueError) and "pickled" in str(e):  # numpy's words for "not an .npz or .npy at all"
        return "not an .npz archive of arrays (is it another kind of file?)"
    return f"not a readable .npz file ({type(e).__name__}: {e})"


def read_npz(path: str | Path, what: str = "file", read: Callable[[NpzFile], T] | None = None) -> T | dict[str, Any]:
    """``read(npz)`` of the archive at ``path`` (default: every array by name), or :class:`DataError` naming
    it: not a file, not an archive (a single ``.npy`` array, a zip of other files such as a PyTorch
    checkpoint), or unreadable."""
    path = Path(path)
    require_npz_file(path, what)
    try:
        loaded = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as e:
        raise DataError(unreadable_npz(e), path) from None
    if not isinstance(loaded, NpzFile):
        raise DataError("a single .npy array, not an .npz archive of named arrays", path)
    with loaded as npz:
        members = npz.zip.namelist()
        if members and not any(name.endswith(".npy") for name in members):
            raise DataError("not an .npz archive of arrays (a zip of other files: a PyTorch checkpoint?)", path)
        try:
            return read(npz) if read is not None else {key: npz[key] for key in npz.files}
        except (zipfile.BadZipFile, ValueError, OSError, EOFError) as e:
            raise DataError(unreadable_npz(e), path) from None


def names_found(arrays: Iterable[str], most: int = 8) -> str:
    """The arrays an archive holds, for an error line: at most ``most`` names, then how many more."""
    names = sorted(arrays)
    if not names:
        return "none"
    return some_of(names, most)


def load_results(path: str | Path) -> EvalResults:
    """Read and validate a DRIVE-layout ``results.npz``. Raises :class:`DataError` if malformed."""
    path = Path(path)
    arrays, vids = read_npz(path, "results file", lambda npz: (
        {key: npz[key] for key in npz.files if key != "vids"}, _optional_vids(npz)))
    missing = [k for k in REQUIRED_KEYS if k not in arrays]
    if missing:
        raise DataError(f"missing array(s) {', '.join(missing)}; found {names_found(arrays)}", path)
    results = EvalResults(
        scores=arrays["pred_scores"],
        labels=_as_labels(arrays["gt_labels"], path),
        toa_s=_as_float(arrays["toas"], "toas", path),
        pred_fixations=arrays.get("pred_fixations"),
        gt_fixations=arrays.get("gt_fixations"),
        vids=vids,
        input_hw=_optional_input_hw(arrays.get("input_hw"), path),
    )
    return validate(results, path)


def save_results(path: str | Path, results: EvalResults) -> None:
    """Write ``results`` atomically in DRIVE's layout (readable by DRIVE's own test script)."""
    arrays = {"pred_scores": results.scores, "gt_labels": results.labels, "toas": results.toa_s}
    if results.has_fixations:
        arrays.update(pred_fixations=results.pred_fixations, gt_fixations=results.gt_fixations)
    arrays["vids"] = results.vids if results.vids is not None else np.arange(results.n_clips)
    if results.input_hw is not None:
        arrays["input_hw"] = np.asarray(results.input_hw, dtype=np.int64)
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(tmp, **arrays)


def _optional_vids(npz: np.lib.npyio.NpzFile) -> np.ndarray | None:
    # vids are only labels for plots; an object array (pickled) is not worth refusing the file for.
    if "vids" not in npz.files:
        return None
    try:
        return npz["vids"]
    except ValueError:
        return None


def _optional_input_hw(arr: np.ndarray | None, path: Path) -> tuple[int, int] | None:
    if arr is None:
        return None
    if arr.shape != (2,) or not np.issubdtype(arr.dtype, np.integer) or (arr <= 0).any():
        raise DataError(f"input_hw must be two positive integers (H, W), got {arr.tolist()}", path)
    return int(arr[0]), int(arr[1])


def _as_labels(arr: np.ndarray, path: Path) -> np.ndarray:
    arr = _as_float(arr, "gt_labels", path)
    if not np.isfinite(arr).all() or not np.equal(arr, np.round(arr)).all():
        raise DataError("gt_labels must be integers 0 or 1", path)
    return arr.astype(np.int64)


def _as_float(arr: np.ndarray, name: str, path: Path) -> np.ndarray:
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise DataError(f"{name} must be numeric, got dtype {arr.dtype}", path)
    # float64 so that foa = int(toa * fps) is the float64 product SPEC §7 asks for.
    return np.asarray(arr, dtype=np.float64).reshape(arr.shape)


def _check(ok: bool, message: str, source: str | Path | None) -> None:
    if not ok:
        raise DataError(message, source)
