"""`drivex train`'s recipes, validation splits and learner comparison, on a tiny benchmark (no shared run)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from train_fixture import TINY, drivex, tiny_bench

from drivex.training.recipe import load_recipe


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    return tiny_bench(tmp_path_factory.mktemp("bench") / "d")


@pytest.mark.parametrize("override, message", [
    ("train.epochs=ten", "train.epochs: expected an integer"),
    ("train.nope=1", "unknown key train.nope"),
    ("learner=ppo", "learner must be one of"),
    ("flow=dense", "flow must be one of frame, picture"),
])
def test_bad_recipe_values(tiny_data, tmp_path, override, message):
    res = drivex("train", "--data", tiny_data, "--out", tmp_path / "r", "--set", override)
    assert res.returncode == 2 and message in res.stderr and "Traceback" not in res.stderr


def test_recipes_in_train_folder_load():
    recipes = sorted((Path(__file__).parents[1] / "train").glob("*.yaml"))
    assert {p.stem for p in recipes} >= {"td3_lite", "sac_lite", "sl_lite", "td3_mlnet", "sac_mlnet"}
    for path in recipes:
        load_recipe(path)


@pytest.mark.slow
def test_compare_learners_script_groups_seeds(tiny_data, tmp_path):
    script = Path(__file__).resolve().parents[1] / "train" / "compare_learners.sh"
    env = dict(os.environ, RERUN_ANALYTICS="0", SEEDS="0 1",
               PATH=os.path.dirname(sys.executable) + os.pathsep + os.environ["PATH"])
    res = subprocess.run(["bash", str(script), str(tiny_data), str(tmp_path), "--set", "train.epochs=1", *TINY,
                          "--quiet"], capture_output=True, text=True, env=env)
    assert res.returncode == 0, res.stderr[-2000:]
    for learner in ("td3", "sac", "sl"):
        for seed in (0, 1):
            recipe = yaml.safe_load((tmp_path / f"{learner}_s{seed}" / "recipe.yaml").read_text())
            assert recipe["seed"] == seed
            if learner != "td3":  # G comes from the TD3 run of the same seed
                assert recipe["saliency"]["weights"] == str(tmp_path / f"td3_s{seed}" / "saliency.pt")
    table = json.loads((tmp_path / "compare.json").read_text())
    assert table["runs"] == ["TD3", "SAC", "SL"] and table["runs_per_column"] == {"TD3": 2, "SAC": 2, "SL": 2}
    assert "(mean of 2, min-max)" in (tmp_path / "compare.md").read_text()


def test_hold_out_is_stratified_and_repeatable(tiny_data):
    import copy

    from drivex.data.datasets import open_dataset
    from drivex.training.agent import hold_out

    clips = [copy.copy(c) for _ in range(5) for c in open_dataset(tiny_data, "training")]  # 15 of each label
    kept, held = hold_out(clips, 0.1, seed=3)
    assert len(kept) + len(held) == 30 and sorted(c.label for c in held) == [0, 0, 1, 1]
    assert [id(c) for c in hold_out(clips, 0.1, seed=3)[1]] == [id(c) for c in held]
    assert {id(c) for c in kept}.isdisjoint(id(c) for c in held)
    with pytest.raises(Exception, match="too few to hold one out"):
        hold_out(clips[:3], 0.1, seed=0)  # one clip of label 1


def test_held_out_validation_is_the_same_at_every_interval(tiny_data, tmp_path):
    import shutil

    from drivex.training.agent import training_and_validation

    root = tmp_path / "no_val"
    shutil.copytree(tiny_data, root)
    shutil.rmtree(root / "validation")
    recipe = load_recipe(None, ["seed=5"])
    ids = []
    for interval in (5, 10):
        train, val, held = training_and_validation(root, recipe, interval)
        assert held and sorted(c.label for c in val) == [0, 1] and len(train) == 4
        ids.append([(c.clip_id, c.start) for c in val])
    assert ids[0] == ids[1]
    limited = load_recipe(None, ["seed=5", "train.max_val_clips=1", "train.max_train_clips=2"])
    train, val, _ = training_and_validation(root, limited, 5)
    assert len(val) == 1 and len(train) == 2


def test_unknown_selection_rule_is_one_line(tiny_data, tmp_path):
    res = drivex("train", "--data", tiny_data, "--out", tmp_path / "x", "--set", "train.select=luck", *TINY)
    assert res.returncode == 2 and "train.select must be one of ap, accident_loss, average" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not (tmp_path / "x").exists()


@pytest.mark.slow
def test_ensemble_script_trains_members_on_one_g_and_scores_them_together(tiny_data, tmp_path):
    script = Path(__file__).resolve().parents[1] / "train" / "ensemble.sh"
    env = dict(os.environ, RERUN_ANALYTICS="0", MEMBERS="2", SEED="4", EPOCHS="1",
               PATH=os.path.dirname(sys.executable) + os.pathsep + os.environ["PATH"])
    res = subprocess.run(["bash", str(script), str(tiny_data), str(tmp_path), *TINY, "--quiet"],
                         capture_output=True, text=True, env=env)
    assert res.returncode == 0, res.stderr[-2000:]
    for k in (0, 1):
        recipe = yaml.safe_load((tmp_path / f"m{k}" / "recipe.yaml").read_text())
        assert recipe["seed"] == 4 + k and recipe["train"]["epochs"] == 1
        assert recipe["saliency"]["weights"] == (None if k == 0 else str(tmp_path / "m0" / "saliency.pt"))
    assert json.loads((tmp_path / "eval_testing" / "metrics.json").read_text())["ensemble"] == {"members": 2}
    for bad in (dict(MEMBERS="1"), dict(EPOCHS="x")):
        res = subprocess.run(["bash", str(script), str(tiny_data), str(tmp_path / "bad")], capture_output=True,
                             text=True, env=dict(env, **bad))
        assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1


def test_committed_labels_on_data_that_cannot_say_warn(tiny_data, tmp_path):
    """A DADA-layout benchmark has no distinct_frame: td3_committed trains as td3_lite there, and says so."""
    from drivex.training.preflight import check_training_inputs

    recipe = load_recipe(Path(__file__).parents[1] / "train" / "td3_committed.yaml",
                         ["saliency.input_shape=[96,160]"])
    assert recipe.td3.aux.committed and recipe.reward.committed
    assert not load_recipe(None).td3.aux.committed and not load_recipe(None).reward.committed
    with pytest.warns(UserWarning, match="td3.aux.committed and reward.committed: no training clip .* says when its "
                                         "accident is committed"):
        check_training_inputs(recipe, tiny_data, tmp_path / "run")


def test_settings_a_run_would_not_read_are_named():
    """Another learner's section, or hazard: without the hazard part, set away from its defaults, is unused:
    `drivex train` warns with its fields (a run's own recipe.yaml, which holds every section at its defaults,
    does not)."""
    from drivex.training.preflight import unused_settings

    here = Path(__file__).parents[1] / "train"
    for path in sorted(here.glob("*.yaml")):
        assert unused_settings(load_recipe(path)) == {}, path.name
    assert unused_settings(load_recipe(None)) == {}
    moved = unused_settings(load_recipe(here / "td3_lite.yaml", ["learner=sac", "hazard.epochs=3"]))
    assert set(moved) == {"td3", "hazard"} and "hazard.epochs" in moved["hazard"]
    assert all(k.startswith("td3.") for k in moved["td3"]) and moved["td3"]
    assert unused_settings(load_recipe(here / "td3_hazard.yaml")) == {}


def test_train_warns_of_another_learners_settings(tiny_data, tmp_path):
    """The warning reaches the terminal as one line before anything else is checked or written."""
    res = drivex("train", "--config", Path(__file__).parents[1] / "train" / "td3_lite.yaml", "--data",
                 tmp_path / "missing", "--out", tmp_path / "r", "--set", "learner=sac")
    assert res.returncode != 0 and "Traceback" not in res.stderr, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 2 and "so the td3 section is not used" in lines[0] and "the learner is sac" in lines[0]
    assert not (tmp_path / "r").exists()


def test_validation_of_one_kind_of_clip_warns_that_its_ap_cannot_pick(tmp_path):
    """A validation split of harmless clips only (a tiny benchmark's): its AP is the same every epoch."""
    from dada_fixture import make_dada

    from drivex.training.preflight import check_training_inputs

    lines = [f"{1 + i % 2}/{i:03d} {i % 2} 0 29 {20 if i % 2 else -1}" for i in range(6)]
    data = make_dada(tmp_path / "d", {"training": lines, "validation": [lines[0], lines[2]], "testing": lines[:4]},
                     n_frames=30, size_wh=(132, 55))
    recipe = load_recipe(None, ["saliency.input_shape=[96,160]"])
    with pytest.warns(UserWarning, match="validation clips hold no accident clip, so their AP cannot rank the epochs"):
        check_training_inputs(recipe, data, tmp_path / "run")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the loss can rank them
        check_training_inputs(load_recipe(None, ["saliency.input_shape=[96,160]", "train.select=accident_loss"]),
                              data, tmp_path / "run")
