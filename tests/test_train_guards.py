"""`drivex train` refuses, before it writes anything, what would replace a run or could never train: a folder
holding a run of any kind (the bundled model, a copy of it, an imported one), a `--resume` with nothing to resume,
a device the machine lacks and recipe values training cannot use."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
import torch
from test_bad_input import BUNDLED, assert_refused
from train_fixture import TINY, drivex, tiny_bench


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    return tiny_bench(tmp_path_factory.mktemp("guards") / "d")


def _digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha1(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def train(data: Path, out: Path, *extra: object):
    return drivex("train", "--data", data, "--out", out, *TINY, "--quiet", *extra, timeout=300)


def test_a_run_without_resume_state_is_not_trained_over(data, tmp_path):
    """A copied, imported or trimmed run has agents and no state_last.pt: neither a plain train nor --resume
    replaces them; --force does, as it says."""
    copy = tmp_path / "copy"
    copy.mkdir()
    for name in ("agent_best.pt", "recipe.yaml"):
        shutil.copy(BUNDLED / name, copy / name)
    before = _digest(copy)
    assert_refused(train(data, copy), copy, "already holds a run (agent_best.pt)", "--force")
    # the run's own recipe is what --resume would load; it must be refused before that recipe is compared
    assert_refused(drivex("train", "--data", data, "--out", copy, "--resume", "--quiet", timeout=300), copy,
                   "no state_last.pt to resume from")
    assert _digest(copy) == before


def test_the_bundled_model_is_never_trained_into(data):
    before = _digest(BUNDLED)
    for extra in ((), ("--resume",), ("--force",)):
        assert_refused(drivex("train", "--data", data, "--out", BUNDLED, "--quiet", *extra, timeout=300),
                       "bundled model", "give another --out")
    assert _digest(BUNDLED) == before


def test_resume_refuses_a_folder_of_other_files(data, tmp_path):
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "mine.txt").write_text("precious\n")
    assert_refused(train(data, notes, "--resume"), notes, "holds files (mine.txt) but no drivex run to resume")
    assert [p.name for p in notes.iterdir()] == ["mine.txt"]


@pytest.mark.parametrize("override, said", [
    ("train.device=cuda:3", "device cuda:3: this machine has"),
    ("env.rho=2", "env.rho: must lie in [0, 1]"),
    ("reward.lambda_fn=-1", "reward.lambda_fn: must be 0 or more"),
    ("td3.explore_noise_std=-0.1", "td3.explore_noise_std: must be 0 or more"),
    ("reward.score_threshold=1.5", "reward.score_threshold"),
    ("saliency.pretrain_loss=bogus", "saliency.pretrain_loss: must be one of"),
    ("state=drivex+hazard", "has no hazard boxes"),  # the DADA-layout fixture has no synthetic annotations
])
def test_values_training_cannot_use_are_refused_before_anything_is_written(data, tmp_path, override, said):
    if override.startswith("train.device") and torch.cuda.device_count() > 3:
        pytest.skip("this machine has a cuda:3")
    out = tmp_path / "run"
    assert_refused(train(data, out, "--set", override), said)
    assert not out.exists()
