"""`drivex train` and `train-saliency` refuse, before they write anything, what would replace a run: a folder
holding a run of any kind (the bundled model, a copy of it, an imported one) and a `--resume` with nothing of
theirs to resume. (Recipe values training cannot use: tests/test_cli_guards.py.)"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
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


def test_train_saliency_keeps_out_of_the_bundled_model_and_resumes_only_a_run(data, tmp_path):
    before = _digest(BUNDLED)
    for extra in ((), ("--force",), ("--resume",)):
        assert_refused(drivex("train-saliency", data, "--out", BUNDLED, "--epochs", 1, *extra, timeout=300),
                       "bundled model")
    assert _digest(BUNDLED) == before
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "mine.txt").write_text("precious\n")
    assert_refused(drivex("train-saliency", data, "--out", notes, "--resume", timeout=300), notes,
                   "holds files but no drivex saliency run")
    assert [p.name for p in notes.iterdir()] == ["mine.txt"]
