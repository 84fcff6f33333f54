"""Importing DRIVE's released models (``mlnet_25.pth``, ``sac_epoch_NN.pt``) as a drivex run.

DRIVE's SAC checkpoint holds the two policies only (no critic), so the imported run can act, be
evaluated and explain, but training it further starts its critic from scratch.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from drivex.agents import SAC
from drivex.agents.drive_checkpoint import load_drive_checkpoint, load_drive_policies, network_config_from_drive
from drivex.attention.saliency import build_saliency_model, load_saliency_weights, save_saliency_weights
from drivex.errors import DrivexError
from drivex.runs import BEST, LAST, RECIPE, SALIENCY, learner_config_for, save_agent, save_recipe
from drivex.training.recipe import EnvSection, Recipe, SaliencySection

#: DRIVE's published setting (sac_ae_mlnet.yml) where its checkpoint says nothing.
DRIVE_INPUT_SHAPE = (480, 640)
DRIVE_IMAGE_SHAPE = (330, 792)
DRIVE_STEP_FPS = 6.0
"""DADA-2000's 30 fps sampled every 5 frames."""


def _shape(configs: dict, key: str, default: tuple[int, int]) -> tuple[int, int]:
    value = (configs.get("ENV") or {}).get(key)
    return (int(value[0]), int(value[1])) if isinstance(value, list | tuple) and len(value) == 2 else default


def import_drive_run(sac: Path, out: Path, mlnet: Path | None = None, force: bool = False) -> list[Path]:
    """Write ``out/{recipe.yaml, agent_best.pt, agent_last.pt[, saliency.pt]}``; returns the files written."""
    from drivex.explain.runner import refuse_bundled
    from drivex.io.writable import require_output_folder

    refuse_bundled(out, "importing into it", "give another --out")
    require_output_folder(out)
    if out.exists() and any(out.iterdir()) and not force:
        raise DrivexError(f"{out}: exists and is not empty; pass --force to overwrite")
    checkpoint = load_drive_checkpoint(sac)
    input_shape = _shape(checkpoint.configs, "input_shape", DRIVE_INPUT_SHAPE)
    image_shape = _shape(checkpoint.configs, "image_shape", DRIVE_IMAGE_SHAPE)
    model = None
    if mlnet is not None:
        model = build_saliency_model("mlnet", input_shape)
        load_saliency_weights(model, mlnet)
    base = Recipe()
    recipe = dataclasses.replace(
        base, learner="sac",
        saliency=SaliencySection(model="mlnet", input_shape=input_shape, weights=str(mlnet) if mlnet else None,
                                 pretrain_epochs=0),
        env=EnvSection(batch_size=5, interval=5, fusion="dynamic", margin=0.5, rho=0.97),
        sac=dataclasses.replace(base.sac, network=network_config_from_drive(checkpoint)))
    learner = SAC(learner_config_for(recipe, image_shape, input_shape))
    load_drive_policies(learner.networks, checkpoint)
    if force and out.is_dir():  # what is there of an earlier run must not mix with the imported one
        from drivex.training.agent import HELD_OUT, METRICS, clear_run

        clear_run(out)
        for name in (METRICS, "train.rrd", HELD_OUT):  # the old run's training history, which nothing rewrites
            (out / name).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / RECIPE, out / BEST, out / LAST]
    save_recipe(out / RECIPE, recipe)
    meta = {"epoch": 0, "image_hw": list(image_shape), "learner": "sac", "source": str(sac), "val": {},
            "step_fps": DRIVE_STEP_FPS}
    for name in (BEST, LAST):
        save_agent(out / name, learner, meta)
    if model is not None:
        save_saliency_weights(model, out / SALIENCY, meta={"source": str(mlnet)})
        written.append(out / SALIENCY)
    return written
