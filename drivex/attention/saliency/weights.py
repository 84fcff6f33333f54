"""Saliency weight files: loading with one-line errors, saving atomically, fingerprinting.

Accepted files, all read with ``torch.load(weights_only=True)`` so no pickled code ever runs:
- a drivex checkpoint ``{'model': state_dict, 'meta': {...}}``;
- DRIVE's ``mlnet_25.pth``, ``{'model': state_dict}``;
- a bare state dict; for models with a VGG backbone (``backbone_prefix``), a torchvision VGG-16
  ImageNet state dict, whose ``features.*`` fill the backbone (its ``classifier.*`` is ignored).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import torch
from torch import nn

from drivex.errors import WeightsError
from drivex.io.atomic import atomic_path
from drivex.weights_check import require_finite

#: How many offending names a message lists before "(and N more)".
_LISTED = 3

#: Keys of a torchvision VGG-16 file that MLNet has no use for.
_IGNORED_BACKBONE_PREFIXES = ("classifier.",)


def _names(names: list[str]) -> str:
    shown = ", ".join(names[:_LISTED])
    return shown + (f" (and {len(names) - _LISTED} more)" if len(names) > _LISTED else "")


#: First bytes of the two torch.save formats: a zip archive, or a (legacy) pickle stream.
_TORCH_MAGIC = (b"PK\x03\x04", b"\x80")


def _read(path: Path) -> Any:
    if not path.is_file():
        raise WeightsError(f"{path}: no such weight file")
    with open(path, "rb") as f:
        head = f.read(4)
    if not head.startswith(_TORCH_MAGIC):
        raise WeightsError(f"{path}: not a torch weight file")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for foreign files; all mean the same here
        if "Unsupported global" in str(exc) or "GLOBAL" in str(exc):
            raise WeightsError(f"{path}: refused, it holds pickled objects other than tensors "
                               "(unsafe to load)") from None
        raise WeightsError(f"{path}: not a torch weight file ({type(exc).__name__})") from None


def _state_dict_of(obj: Any, name: str) -> tuple[dict[str, torch.Tensor], dict[str, Any], bool]:
    """Split a loaded file into (state dict, meta, whether it was a bare state dict)."""
    meta: dict[str, Any] = {}
    if isinstance(obj, dict) and "model" in obj and "optimiser" in obj and "meta" not in obj:
        raise WeightsError(f"{name}: a training state (what `train-saliency --resume` reads), not a weight file: "
                           "give best.pt or last.pt from its folder")
    bare = not (isinstance(obj, dict) and "model" in obj)
    if not bare:
        meta = obj.get("meta") or {}
        obj = obj["model"]
    if not isinstance(obj, dict) or not obj or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise WeightsError(f"{name}: not a saliency checkpoint (expected {{'model': state_dict}} "
                           "or a state dict of tensors)")
    return dict(obj), dict(meta) if isinstance(meta, dict) else {}, bare


def _is_backbone_only(model: nn.Module, state: dict[str, torch.Tensor], bare: bool) -> bool:
    # Only a bare state dict can be a torchvision backbone file; a checkpoint ({'model': ...})
    # that lacks the head is a broken checkpoint and must say so.
    prefix = getattr(model, "backbone_prefix", None)
    return bare and prefix is not None and all(k.startswith((prefix, *_IGNORED_BACKBONE_PREFIXES)) for k in state)


def _check(model: nn.Module, state: dict[str, torch.Tensor], name: str, backbone_only: bool) -> None:
    expected = model.state_dict()
    if backbone_only:
        prefix = model.backbone_prefix
        expected = {k: v for k, v in expected.items() if k.startswith(prefix)}
        state = {k: v for k, v in state.items() if k.startswith(prefix)}
    problems = []
    missing = [k for k in expected if k not in state]
    if missing:
        problems.append(f"missing keys {_names(missing)}")
    unexpected = [k for k in state if k not in expected]
    if unexpected:
        problems.append(f"unexpected keys {_names(unexpected)}")
    wrong = [f"{k} {tuple(state[k].shape)} vs model {tuple(v.shape)}"
             for k, v in expected.items() if k in state and state[k].shape != v.shape]
    if wrong:
        hint = ""
        if any(w.startswith("prior ") for w in wrong):
            hint = " (the prior's size follows the input shape: build the model for the file's input)"
        problems.append(f"wrong shapes {_names(wrong)}{hint}")
    if problems:
        raise WeightsError(f"{name}: " + "; ".join(problems))


def load_saliency_weights(model: nn.Module, path: str | Path) -> dict[str, Any]:
    """Load a weight file into ``model`` in place; return the checkpoint's ``meta`` (may be empty).

    Raises :class:`WeightsError` (one line, naming the file and the problem) for a missing or
    foreign file, an unsafe pickle, another model's checkpoint, missing/unexpected keys or wrong
    shapes. A VGG-16 backbone file fills only the backbone and leaves the head as it is.
    """
    path = Path(path)
    state, meta, bare = _state_dict_of(_read(path), str(path))
    require_finite(state, path, "saliency weights")
    saved_name = meta.get("name")
    own_name = getattr(model, "name", None)
    if saved_name is not None and own_name is not None and saved_name != own_name:
        raise WeightsError(f"{path}: a {saved_name!r} checkpoint, not {own_name!r}")
    trained_hw, built_hw = meta.get("input_shape"), getattr(model, "input_shape", None)
    prior = model.state_dict().get("prior")
    if (trained_hw and built_hw and tuple(trained_hw) != tuple(built_hw) and "prior" in state and prior is not None
            and state["prior"].shape != prior.shape):
        raise WeightsError(f"{path}: trained for a {trained_hw[0]}x{trained_hw[1]} input, the model is built for "
                           f"{built_hw[0]}x{built_hw[1]} (its prior's size follows the input): build it for the "
                           "file's input")
    backbone_only = _is_backbone_only(model, state, bare)
    _check(model, state, str(path), backbone_only)
    if backbone_only:
        state = {k: v for k, v in state.items() if k.startswith(model.backbone_prefix)}
    model.load_state_dict(state, strict=not backbone_only)
    return meta


def save_saliency_weights(model: nn.Module, path: str | Path, meta: dict[str, Any] | None = None) -> None:
    """Write ``{'model': state_dict, 'meta': {...}}`` atomically; meta gets name, input shape, fingerprint."""
    full_meta = {"name": getattr(model, "name", type(model).__name__),
                 "input_shape": list(getattr(model, "input_shape", ())),
                 "fingerprint": weights_fingerprint(model), **(meta or {})}
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    with atomic_path(path) as tmp:
        torch.save({"model": state, "meta": full_meta}, tmp)


def weights_fingerprint(model: nn.Module) -> str:
    """A stable hex digest of the model's name and every parameter and buffer (name, dtype, shape, bytes).

    Any change to any weight changes it, so a cache keyed on it never serves maps of old weights.
    Independent of device and memory layout.
    """
    digest = hashlib.sha256(str(getattr(model, "name", type(model).__name__)).encode())
    for key, tensor in sorted(model.state_dict().items()):
        t = tensor.detach().cpu().contiguous()
        digest.update(f"{key}|{t.dtype}|{tuple(t.shape)}|".encode())
        digest.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return digest.hexdigest()[:20]


def read_saliency_meta(path: str | Path) -> dict[str, Any]:
    """The ``meta`` of a weight file (empty for DRIVE's ``mlnet_25.pth`` or a bare state dict)."""
    path = Path(path)
    return _state_dict_of(_read(path), str(path))[1]
