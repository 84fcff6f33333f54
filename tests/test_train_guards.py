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


@pytest.fixture
def bundled(tmp_path, monkeypatch) -> Path:
    """A copy of the bundled model that drivex takes for it: a guard that failed would write into the copy,
    never into the installation's own folder."""
    import drivex.explain.runner

    copy = shutil.copytree(BUNDLED, tmp_path / "default_run")
    monkeypatch.setattr(drivex.explain.runner, "BUNDLED_RUN", copy)
    return copy


def _in_process(command, *args: object) -> str:
    """The message of the DrivexError that ``command`` (a click command) raises."""
    from click.testing import CliRunner

    from drivex.errors import DrivexError

    res = CliRunner().invoke(command, [str(a) for a in args])
    assert isinstance(res.exception, DrivexError), res.output
    return str(res.exception)


def test_the_bundled_model_is_never_trained_into(data, bundled):
    from test_bad_input import DRIVE_SAC

    from drivex.cli.import_drive import import_drive
    from drivex.cli.saliency import train_saliency
    from drivex.cli.train import train as train_cmd

    before = _digest(bundled)
    for extra in ((), ("--resume",), ("--force",)):
        said = _in_process(train_cmd, "--data", data, "--out", bundled, "--quiet", *extra)
        assert "bundled model" in said and "give another --out" in said
        assert "bundled model" in _in_process(train_saliency, data, "--out", bundled, "--epochs", 1, *extra)
    for extra in ((), ("--force",)):
        assert "bundled model" in _in_process(import_drive, "--sac", DRIVE_SAC, "--out", bundled, *extra)
    assert _digest(bundled) == before


def test_a_run_killed_inside_its_first_epoch_resumes_from_the_beginning(data, tmp_path):
    """Each epoch writes its agents before its resume state: a kill between the two leaves agents of epoch 1 and
    no state_last.pt, which --resume starts afresh (the agents of a later epoch, or imported ones, it refuses)."""
    run = tmp_path / "killed"
    res = train(data, run, "--set", "train.epochs=1", "--set", "train.log_rerun=false")
    assert res.returncode == 0, res.stderr[-800:]
    (run / "state_last.pt").unlink()
    (run / "metrics.jsonl").unlink()
    assert_refused(train(data, run, "--set", "train.epochs=1"), "already holds a run", "--resume")
    res = drivex("train", "--data", data, "--out", run, "--resume", "--quiet", timeout=300)
    assert res.returncode == 0 and "no finished epoch yet" in res.stderr, res.stderr[-800:]
    assert (run / "state_last.pt").is_file()


def test_resume_refuses_a_folder_of_other_files(data, tmp_path):
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "mine.txt").write_text("precious\n")
    assert_refused(train(data, notes, "--resume"), notes, "holds files (mine.txt) but no drivex run to resume")
    assert [p.name for p in notes.iterdir()] == ["mine.txt"]


def test_train_saliency_resumes_only_a_run(data, tmp_path):
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "mine.txt").write_text("precious\n")
    assert_refused(drivex("train-saliency", data, "--out", notes, "--resume", timeout=300), notes,
                   "holds files but no drivex saliency run")
    assert [p.name for p in notes.iterdir()] == ["mine.txt"]


def test_force_checks_what_it_will_train_before_it_removes_the_old_run(data, tmp_path):
    """--force removes the old G and detector only after the checks, and checks as if they were gone: a hazard state
    on data without hazard boxes is refused with the old run's files still there."""
    old = tmp_path / "old"
    old.mkdir()
    for name in ("recipe.yaml", "hazard.pt", "saliency.pt", "state_last.pt"):
        (old / name).write_text("an earlier run's\n")
    before = _digest(old)
    assert_refused(train(data, old, "--force", "--set", "state=drivex+hazard"), "has no hazard boxes")
    assert _digest(old) == before
