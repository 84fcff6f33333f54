"""Read DRIVE's SAC agent checkpoints (``sac_epoch_NN.pt``) without running arbitrary pickled code.

DRIVE saves ``{'policy_acc_model': state_dict, 'policy_fix_model': state_dict, 'configs': EasyDict}``.
``torch.load(weights_only=True)`` refuses the EasyDict, and ``weights_only=False`` would execute any
global a tampered file names. :func:`load_drive_checkpoint` unpickles with an allow-list: the globals
torch needs to rebuild tensors, ``collections.OrderedDict``, and ``easydict.EasyDict``, which becomes a
plain ``dict`` (easydict need not be installed). Any other global is refused with a one-line
:class:`~drivex.errors.WeightsError` that names it.
"""

from __future__ import annotations

import pickle
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from drivex.agents.config import NetworkConfig
from drivex.agents.networks import AccidentPolicy, ActorCritic, FixationPolicy
from drivex.errors import WeightsError
from drivex.weights_check import require_finite

_STORAGE_NAMES = {"FloatStorage", "DoubleStorage", "HalfStorage", "BFloat16Storage", "LongStorage",
                  "IntStorage", "ShortStorage", "CharStorage", "ByteStorage", "BoolStorage", "UntypedStorage"}
_TENSOR_GLOBALS = {
    ("collections", "OrderedDict"),
    ("torch._utils", "_rebuild_tensor"),
    ("torch._utils", "_rebuild_tensor_v2"),
    ("torch._utils", "_rebuild_parameter"),
    ("torch._utils", "_rebuild_parameter_with_state"),
    ("torch", "Size"),
} | {("torch", name) for name in _STORAGE_NAMES}


class _EasyDictStandIn(dict):
    """What ``easydict.EasyDict`` unpickles into; turned into a plain dict right after loading."""

    def __setstate__(self, state: Any) -> None:
        # EasyDict pickles its attributes a second time as instance state; the dict items suffice
        pass


class RestrictedUnpickler(pickle.Unpickler):
    """An Unpickler that resolves only tensor-rebuilding globals and maps easydict.EasyDict to a dict."""

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("easydict", "EasyDict"):
            return _EasyDictStandIn
        if (module, name) in _TENSOR_GLOBALS:
            return super().find_class(module, name)
        raise WeightsError(f"refusing to load global '{module}.{name}' from a DRIVE checkpoint "
                           "(only tensors, OrderedDict and easydict.EasyDict are allowed)")


def _restricted_load(file: Any, **kwargs: Any) -> Any:
    return RestrictedUnpickler(file, **kwargs).load()


#: A module-like object for ``torch.load(..., pickle_module=...)``: torch subclasses its ``Unpickler``.
restricted_pickle = types.SimpleNamespace(__name__="drivex_restricted_pickle", Unpickler=RestrictedUnpickler,
                                          load=_restricted_load)


def _plain(obj: Any) -> Any:
    """Recursively turn the EasyDict stand-ins (and any nested containers) into plain dicts/lists."""
    if isinstance(obj, _EasyDictStandIn):
        return {key: _plain(value) for key, value in obj.items()}
    if isinstance(obj, dict) and not isinstance(obj, Tensor):
        return type(obj)((key, _plain(value)) for key, value in obj.items())
    if isinstance(obj, list):
        return [_plain(value) for value in obj]
    if isinstance(obj, tuple):
        return tuple(_plain(value) for value in obj)
    return obj


@dataclass(frozen=True)
class DriveCheckpoint:
    """The contents of a DRIVE SAC checkpoint."""

    accident_state_dict: dict[str, Tensor]
    """DRIVE's ``policy_acc_model``: the accident policy's state dict."""
    fixation_state_dict: dict[str, Tensor]
    """DRIVE's ``policy_fix_model``: the fixation policy's state dict."""
    configs: dict[str, Any]
    """DRIVE's run configuration (its EasyDict, as plain nested dicts)."""


def load_drive_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> DriveCheckpoint:
    """Load DRIVE's ``sac_epoch_NN.pt`` safely; raises WeightsError on a missing, foreign or unsafe file."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: DRIVE checkpoint not found")
    try:
        raw = torch.load(path, map_location=map_location, pickle_module=restricted_pickle, weights_only=False)
    except WeightsError as error:
        raise WeightsError(f"{path}: {error}") from None
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError) as error:
        raise WeightsError(f"{path}: not a readable torch checkpoint ({str(error).splitlines()[0]})") from None
    if not isinstance(raw, dict):
        raise WeightsError(f"{path}: expected a dict checkpoint, got {type(raw).__name__}")
    missing = [key for key in ("policy_acc_model", "policy_fix_model") if key not in raw]
    if missing:
        raise WeightsError(f"{path}: not a DRIVE SAC checkpoint (missing {', '.join(missing)})")
    for key in ("policy_acc_model", "policy_fix_model"):
        held = raw[key]
        named_tensors = isinstance(held, dict) and all(isinstance(k, str) and isinstance(v, Tensor)
                                                       for k, v in held.items())
        if not named_tensors:
            raise WeightsError(f"{path}: not a DRIVE SAC checkpoint ({key} holds a {type(held).__name__!r}, "
                               "not a state dict of named tensors)")
    require_finite({key: raw[key] for key in ("policy_acc_model", "policy_fix_model")}, path, "DRIVE's policy weights")
    return DriveCheckpoint(accident_state_dict=dict(raw["policy_acc_model"]),
                           fixation_state_dict=dict(raw["policy_fix_model"]),
                           configs=_plain(raw.get("configs", {})) or {})


def _load_into(module: torch.nn.Module, state_dict: dict[str, Tensor], what: str) -> None:
    try:
        module.load_state_dict(state_dict, strict=True)
    except RuntimeError as error:
        detail = " ".join(str(error).split())
        raise WeightsError(f"DRIVE {what} weights do not fit drivex's policy: {detail[:300]}") from None


def network_config_from_drive(checkpoint: DriveCheckpoint) -> NetworkConfig:
    """drivex network sizes from the shapes of DRIVE's accident policy weights (untied encoders)."""
    weights = checkpoint.accident_state_dict
    try:
        dim_latent, dim_state = weights["state_encoder.encoder.0.weight"].shape
        hidden = weights["linear1.weight"].shape[0]
    except KeyError as error:
        raise WeightsError(f"DRIVE accident policy lacks {error}; only the RAE ('rae') agents are supported") \
            from None
    return NetworkConfig(dim_state=int(dim_state), dim_latent=int(dim_latent), hidden=int(hidden),
                         tie_encoder=False)


def drive_sac_policies(checkpoint: DriveCheckpoint) -> tuple[AccidentPolicy, FixationPolicy]:
    """DRIVE's two Gaussian policies as drivex modules in eval mode, each with its own encoder copy."""
    config = network_config_from_drive(checkpoint)
    accident = AccidentPolicy(config, gaussian=True)
    fixation = FixationPolicy(config, gaussian=True)
    _load_into(accident, checkpoint.accident_state_dict, "accident")
    _load_into(fixation, checkpoint.fixation_state_dict, "fixation")
    return accident.eval(), fixation.eval()


def load_drive_policies(networks: ActorCritic, checkpoint: DriveCheckpoint) -> None:
    """Load DRIVE's two policies into a Gaussian :class:`ActorCritic` (e.g. ``SAC(...).networks``).

    A tied encoder can only take a checkpoint whose two encoders are equal (true of DRIVE's own training
    runs, which tie them); otherwise build the networks with ``NetworkConfig(tie_encoder=False)``.
    """
    if not (networks.accident.gaussian and networks.fixation.gaussian):
        raise WeightsError("DRIVE's SAC policies need Gaussian heads (the 'sac' learner), not deterministic ones")
    if networks.config.tie_encoder:
        prefix = "state_encoder.encoder."
        for name, weight in checkpoint.accident_state_dict.items():
            other = checkpoint.fixation_state_dict.get(name)
            if name.startswith(prefix) and (other is None or not torch.equal(weight, other)):
                raise WeightsError(f"DRIVE's two policies have different '{name}', so they cannot share "
                                   "drivex's tied encoder; use NetworkConfig(tie_encoder=False)")
    _load_into(networks.accident, checkpoint.accident_state_dict, "accident")
    _load_into(networks.fixation, checkpoint.fixation_state_dict, "fixation")
