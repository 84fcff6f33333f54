"""What the `drivex train` tests share: the small recipe overrides, the CLI in a subprocess and a
six-clip benchmark (three accidents, three normal clips, 30 frames each)."""

import os
import subprocess
import sys
from pathlib import Path

from dada_fixture import make_dada

TINY = ["--set", "saliency.input_shape=[96,160]", "--set", "saliency.pretrain_epochs=1", "--set",
        "replay.batch_size=16", "--set", "env.batch_size=3", "--set", "train.threads=1"]
"""Overrides that make any recipe train in seconds."""


def drivex(*args, **kw) -> subprocess.CompletedProcess:
    """``drivex ARGS`` in a subprocess, as a user runs it (text output captured)."""
    env = dict(os.environ, RERUN_ANALYTICS="0")
    return subprocess.run([sys.executable, "-m", "drivex.cli.main", *map(str, args)], capture_output=True, text=True,
                          env=env, **kw)


def small_synth(path: Path, clips: int, splits: str) -> Path:
    """A ``drivex synth`` benchmark at ``path``: ``clips`` clips of 3 s, 160x68 at 10 fps (hazard boxes
    included), split by ``splits`` ("training,validation,testing" shares)."""
    res = drivex("synth", path, "--clips", clips, "--seconds", 3, "--size", "160x68", "--fps", 10, "--splits",
                 splits, "--quiet")
    assert res.returncode == 0, res.stderr
    return path


def tiny_bench(root: Path) -> Path:
    """The six-clip DADA-layout benchmark under ``root`` (training: all six; validation, testing: four)."""
    lines = [f"{1 + i % 2}/{i:03d} {i % 2} 0 29 {20 if i % 2 else -1}" for i in range(6)]
    return make_dada(root, {"training": lines, "validation": lines[:4], "testing": lines[:4]},
                     n_frames=30, size_wh=(132, 55))
