"""`drivex import-drive`: DRIVE's released files as a drivex run that reproduces DRIVE's actions."""

import os
import pickle
import subprocess
import sys

import numpy as np
import pytest
import torch
from conftest import FIXTURES
from test_drive_compat_mlnet import drive_recipe_weights

from drivex.agents import zero_lstm_state
from drivex.runs import load_run

CHECKPOINT = FIXTURES / "drive_sac_checkpoint.pt"


def drivex(*args):
    return subprocess.run([sys.executable, "-m", "drivex.cli.main", *map(str, args)], capture_output=True, text=True,
                          env=dict(os.environ, RERUN_ANALYTICS="0"))


@pytest.fixture(scope="module")
def imported(tmp_path_factory, drive_compat):
    """A run imported from the fixture's SAC checkpoint and an mlnet_25.pth-format file."""
    tmp = tmp_path_factory.mktemp("drive")
    manifest = drive_compat["mlnet"]["state_dict_manifest"]
    torch.save({"model": drive_recipe_weights(manifest, drive_compat["mlnet"]["weight_base_seed"])},
               tmp / "mlnet_25.pth")
    res = drivex("import-drive", "--mlnet", tmp / "mlnet_25.pth", "--sac", CHECKPOINT, "--out", tmp / "run")
    assert res.returncode == 0, res.stderr
    return tmp / "run"


def test_imported_run_reproduces_drive_actions(imported, drive_compat):
    expected = drive_compat["sac_policies"]
    run = load_run(imported)
    assert run.recipe.learner == "sac" and run.input_shape == (480, 640) and run.step_fps == 6.0
    states = torch.from_numpy(np.random.default_rng(expected["states_seed"]).standard_normal((4, 128))
                              .astype(np.float32))
    action1, lstm = run.learner.act(states, zero_lstm_state(4, 64), explore=False)
    action2, _ = run.learner.act(states, lstm, explore=False)
    np.testing.assert_allclose(action1[:, :1].numpy(), expected["eval_action_acc_step1"], atol=1e-5)
    np.testing.assert_allclose(action1[:, 1:].numpy(), expected["eval_action_fix"], atol=1e-5)
    np.testing.assert_allclose(action2[:, :1].numpy(), expected["eval_action_acc_step2"], atol=1e-5)


def test_import_without_mlnet_is_agent_only(tmp_path):
    res = drivex("import-drive", "--sac", CHECKPOINT, "--out", tmp_path / "run")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "run" / "agent_best.pt").exists() and not (tmp_path / "run" / "saliency.pt").exists()
    with pytest.raises(Exception, match="--mlnet"):
        load_run(tmp_path / "run")


def test_foreign_global_is_refused_with_one_line(tmp_path):
    class Exploit:
        def __reduce__(self):
            return (os.system, ("echo pwned",))

    evil = tmp_path / "evil.pt"
    torch.save({"policy_acc_model": {}, "policy_fix_model": {}, "configs": Exploit()}, evil)
    res = drivex("import-drive", "--sac", evil, "--out", tmp_path / "run")
    assert res.returncode == 2 and "system" in res.stderr and res.stderr.count("\n") == 1
    assert "pwned" not in res.stdout and not (tmp_path / "run").exists()
    legacy = tmp_path / "evil.pkl"
    legacy.write_bytes(pickle.dumps({"configs": Exploit()}))
    assert drivex("import-drive", "--sac", legacy, "--out", tmp_path / "run").returncode == 2


@pytest.mark.parametrize("acc, fix, named", [
    (5, "x", "policy_acc_model holds a 'int'"),
    ({"w": torch.zeros(2)}, {"b": 3}, "policy_fix_model holds a 'dict'"),
])
def test_policies_that_are_not_state_dicts_are_one_line(tmp_path, acc, fix, named):
    bad = tmp_path / "bad.pt"
    torch.save({"policy_acc_model": acc, "policy_fix_model": fix}, bad)
    res = drivex("import-drive", "--sac", bad, "--out", tmp_path / "run")
    assert res.returncode == 2 and "not a DRIVE SAC checkpoint" in res.stderr and named in res.stderr
    assert res.stderr.count("\n") == 1 and not (tmp_path / "run").exists()


def test_existing_output_is_kept(imported):
    before = (imported / "agent_best.pt").read_bytes()
    res = drivex("import-drive", "--sac", CHECKPOINT, "--out", imported)
    assert res.returncode == 2 and "--force" in res.stderr
    assert (imported / "agent_best.pt").read_bytes() == before


def test_force_replaces_the_runs_model_and_history(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    for name, text in (("metrics.jsonl", "{}\n"), ("train.rrd", "old"), ("state_last.pt", "old"), ("notes.md", "mine")):
        (run / name).write_text(text)
    res = drivex("import-drive", "--sac", CHECKPOINT, "--out", run, "--force")
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in run.iterdir()) == ["agent_best.pt", "agent_last.pt", "notes.md", "recipe.yaml"]
