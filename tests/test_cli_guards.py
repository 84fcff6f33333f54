"""Guards a demanding user's mistakes run into: refused before any work, nothing they had overwritten.

Each case is the real CLI in a subprocess, as a user would run it: values a recipe's types let through but
training cannot use, folders and files that are not the command's own, an output that is also the input,
numbers that are not finite, a host the app cannot serve on, SIGTERM part-way, and the summaries and
metadata that must say what happened (damaged clips, another clip's annotations, corrupt annotations).
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from bad_inputs import write_avi, write_truncated
from test_bad_input import BUNDLED, assert_refused, drivex, good_dada


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("guards")


@pytest.fixture(scope="module")
def data(work) -> Path:
    return good_dada(work / "dada")


@pytest.fixture(scope="module")
def synth(work) -> Path:
    """A tiny `drivex synth` benchmark (annotations with hazard boxes)."""
    root = work / "synth"
    res = drivex("synth", root, "--clips", 8, "--seconds", 3, "--fps", 10, "--size", "160x80", "--seed", 3)
    assert res.returncode == 0, res.stderr[-800:]
    return root


BAD_VALUES = {
    "train.epochs=0": "train.epochs: must be at least 1",
    "td3.critic_lr=nan": "td3.critic_lr: must be a finite number",
    "sac.lr=-1": "sac.lr: a learning rate must be positive",
    "replay.capacity=0": "replay.capacity: must be at least 1",
    "train.device=bogus": "train.device: must be cpu",
    "env.fusion=bogus": "env.fusion: must be dynamic or static",
    "seed=-1": "seed: a seed must be 0 to 2**32 - 1",
    "train.device=cuda:99": "device cuda:99: this machine has",
    "env.rho=2": "env.rho: must lie in [0, 1]",
    "reward.lambda_fn=-1": "reward.lambda_fn: must be 0 or more",
    "td3.explore_noise_std=-0.1": "td3.explore_noise_std: must be 0 or more",
    "reward.score_threshold=1.5": "reward.score_threshold",
    "saliency.pretrain_loss=bogus": "saliency.pretrain_loss: must be one of",
    "state=drivex+hazard": "has no hazard boxes",  # a DADA layout has no synthetic annotations
}


@pytest.mark.parametrize("override", list(BAD_VALUES))
def test_train_refuses_values_it_cannot_use_before_writing(work, data, override):
    out = work / f"run-{override.split('=')[0]}"
    assert_refused(drivex("train", "--data", data, "--out", out, "--set", override), BAD_VALUES[override])
    assert not out.exists()


@pytest.mark.parametrize("mine", ["a: 1\n", "td3_lite"])
def test_train_does_not_take_a_users_recipe_yaml_for_a_run(work, data, mine):
    """A recipe.yaml marks a run only when a run wrote it (every section): a user's file of that name, a recipe
    of train/ included, is neither replaced nor resumed from."""
    folder = work / f"mine-recipe-{mine[:4]}"
    folder.mkdir()
    text = mine if mine != "td3_lite" else (Path(__file__).parents[1] / "train" / "td3_lite.yaml").read_text()
    (folder / "recipe.yaml").write_text(text)
    (folder / "notes.txt").write_text("precious\n")
    assert_refused(drivex("train", "--data", data, "--out", folder), "recipe.yaml that is not a drivex run's",
                   "--force")
    assert_refused(drivex("train", "--data", data, "--out", folder, "--resume"), "not a drivex run's")
    assert sorted(p.name for p in folder.iterdir()) == ["notes.txt", "recipe.yaml"]
    assert (folder / "recipe.yaml").read_text() == text


@pytest.mark.parametrize("command", ["train", "train-saliency"])
def test_training_will_not_write_into_a_folder_that_is_not_its_own(work, data, command):
    folder = work / f"mine-{command}"
    folder.mkdir()
    (folder / "recipe.yaml" if command == "train-saliency" else folder / "notes.txt").write_text("precious\n")
    args = ["train", "--data", data, "--out", folder] if command == "train" else ["train-saliency", data, "--out",
                                                                                   folder]
    assert_refused(drivex(*args), folder, "--force")
    assert sorted(p.name for p in folder.iterdir()) == ["recipe.yaml" if command == "train-saliency" else "notes.txt"]
    assert next(folder.iterdir()).read_text() == "precious\n"


def test_explain_will_not_write_over_its_input_or_a_file_of_another_kind(work):
    video = write_avi(work / "clip.avi")
    before = video.read_bytes()
    assert_refused(drivex("explain", video, "--rrd", video), "is also an input")
    notes = work / "notes.txt"
    notes.write_text("precious\n")
    assert_refused(drivex("explain", video, "--rrd", notes), "notes.txt", "--force")
    assert video.read_bytes() == before and notes.read_text() == "precious\n"
    assert_refused(drivex("explain", video, "--rrd", work), "is a directory")  # click says it first


def test_a_bad_device_is_input_not_a_bug(work):
    video = write_avi(work / "device.avi")
    assert_refused(drivex("explain", video, "--rrd", work / "d.rrd", "--device", "bogus"), "device", "bogus")
    assert not (work / "d.rrd").exists()


@pytest.mark.parametrize("args, option", [
    (["synth", "SCRATCH", "--seconds", "inf"], "--seconds"),
    (["synth", "SCRATCH", "--size", "100000x100000"], "size must be at most"),
    (["eval", "--results", "SCRATCH/r.npz", "--fps", "nan"], "--fps"),
    (["train-saliency", "DATA", "--out", "SCRATCH/g", "--lr", "-1"], "--lr"),
    (["bench", "explain-memory", "--seconds", "-5"], "--seconds"),
    (["demo", "SCRATCH/demo", "--clips", "6"], "--clips"),
])
def test_numbers_out_of_range_are_usage_errors(work, data, args, option):
    scratch = work / "scratch"
    res = drivex(*[a.replace("SCRATCH", str(scratch)).replace("DATA", str(data)) for a in args], timeout=60)
    assert_refused(res, option)
    assert not scratch.exists()


def test_the_app_refuses_a_host_it_cannot_serve_on():
    assert_refused(drivex("app", "--host", "999.1.1.1", "--port", "8097", timeout=60), "--host 999.1.1.1")


def test_bare_groups_print_their_help():
    for group in ([], ["data"], ["bench"]):
        res = drivex(*group)
        assert res.returncode == 0 and res.stdout.startswith(f"Usage: drivex {' '.join(group)}".rstrip())


def test_bench_synth_json_is_json_alone():
    res = drivex("bench", "synth", "--seconds", "0.1", "--json")
    assert res.returncode == 0, res.stderr[-800:]
    assert json.loads(res.stdout)["frames"] > 0


def test_sigterm_cleans_up_like_ctrl_c(work):
    out = work / "terminated"
    env = dict(os.environ, RERUN_ANALYTICS="0")
    proc = subprocess.Popen([sys.executable, "-m", "drivex.cli.main", "synth", str(out), "--clips", "40"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 90
    while not list(work.glob(".terminated*")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)  # until it is writing its temporary folder
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err[-800:]
    assert err.strip().splitlines()[-1] == "drivex: terminated" and "Traceback" not in err
    assert not out.exists() and not list(work.glob(".terminated*"))


def test_compare_with_out_leaves_the_runs_untouched(work, data):
    import shutil

    run = work / "bundled"
    shutil.copytree(BUNDLED, run)
    out = work / "cmp"
    res = drivex("compare", run, run, "--data", data, "--out", out, timeout=300)
    assert res.returncode == 0, res.stderr[-800:]
    assert not (run / "eval_testing").exists()
    for folder in ("bundled_testing", "bundled-2_testing"):
        assert (out / folder / "metrics.json").is_file()
    assert (out / "compare.md").is_file()


def test_eval_keeps_each_benchmarks_report_and_leaves_the_bundled_model_alone(work, data):
    import shutil

    before = sorted(p.name for p in BUNDLED.iterdir())
    for args in (("eval", BUNDLED, "--data", data), ("faithfulness", BUNDLED, "--data", data)):
        assert_refused(drivex(*args), "bundled model", "--out")
    for args in (("domain-fit", BUNDLED, "--data", data), ("state-bounds", BUNDLED, "--data", data)):
        assert_refused(drivex(*args), "bundled model", "copy it first")
    assert sorted(p.name for p in BUNDLED.iterdir()) == before
    run, imported = _copy_of_bundled(work / "copied", work / "trained-here"), _copy_of_bundled(work / "imported", None)
    res = drivex("eval", run, "--data", data, timeout=300)  # not the data it was trained on: named after it
    assert res.returncode == 0, res.stderr[-800:]
    assert (run / f"eval_{data.name}_testing" / "metrics.json").is_file() and not (run / "eval_testing").exists()
    namesake = work / "elsewhere" / data.name  # another benchmark of the same folder name keeps the first's report
    shutil.copytree(data, namesake)
    assert drivex("eval", run, "--data", namesake, "--json", timeout=300).returncode == 0
    assert sorted(p.name for p in run.glob("eval_*")) == [f"eval_{data.name}-2_testing", f"eval_{data.name}_testing"]
    for folder, root in ((f"eval_{data.name}_testing", data), (f"eval_{data.name}-2_testing", namesake)):
        source = json.loads((run / folder / "source.json").read_text())
        assert source["data"] == str(root.resolve()) and source["split"] == "testing"
    res = drivex("eval", imported, "--data", data, "--json", timeout=300)  # a run that does not say (imported)
    assert res.returncode == 0 and (imported / "eval_testing" / "metrics.json").is_file(), res.stderr[-800:]


def _copy_of_bundled(run: Path, trained_on: Path | None) -> Path:
    """A copy of the bundled model whose checkpoint says it was trained on ``trained_on`` (None: says nothing)."""
    import shutil

    import torch

    shutil.copytree(BUNDLED, run)
    checkpoint = torch.load(run / "agent_best.pt", weights_only=False)
    checkpoint["meta"].pop("data", None)
    if trained_on is not None:
        trained_on.mkdir(parents=True, exist_ok=True)
        checkpoint["meta"]["data"] = str(trained_on.resolve())
    torch.save(checkpoint, run / "agent_best.pt")
    return run


def test_data_info_reads_every_annotation(work, synth):
    import shutil

    broken = work / "synth-broken"
    shutil.copytree(synth, broken)
    ann = sorted((broken / "testing" / "annotations").rglob("*.json"))[0]
    ann.write_text("{not json")
    assert_refused(drivex("data", "info", broken), ann.name)
    res = drivex("data", "info", synth)
    assert res.returncode == 0 and "synthetic annotations" in res.stdout


def test_explain_refuses_another_clips_annotations(work, synth):
    clip = sorted((synth / "testing" / "rgb_videos").rglob("*.avi"))[0]
    other = write_avi(work / "other.avi", n=12, size_wh=(96, 54))
    assert_refused(drivex("explain", other, "--annotations", clip, "--rrd", work / "a.rrd"), "the annotations are clip")
    assert not (work / "a.rrd").exists()


def test_bulk_summary_gives_a_damaged_clips_real_duration(work):
    folder = work / "damaged"
    folder.mkdir()
    video = write_truncated(folder / "cut.avi", n=40)
    res = drivex("explain", folder, "--out", work / "bulk", "--quiet", timeout=300)
    assert res.returncode == 0, res.stderr[-800:]
    warning = [ln for ln in res.stderr.splitlines() if "frames its header promises decode" in ln]
    assert len(warning) == 1
    decoded = int(warning[0].split("only ")[1].split(" of")[0])
    with open(work / "bulk" / "summary.csv", newline="") as f:
        row = next(csv.DictReader(f))
    assert float(row["duration_s"]) == pytest.approx(decoded / 6.0, abs=0.01)  # write_avi: 6 fps
    assert decoded < 40 and video.exists()


def test_a_recipe_that_gives_a_key_twice_is_refused(work, data):
    recipe = work / "twice.yaml"
    recipe.write_text("learner: td3\ntrain:\n  epochs: 3\n  epochs: 5\n")
    out = work / "twice-run"
    assert_refused(drivex("train", "--config", recipe, "--data", data, "--out", out), "twice.yaml:4", "given twice")
    assert not out.exists()


@pytest.mark.parametrize("args, said", [
    (["--connect", "127.0.0.1:1"], "no Rerun viewer answers there"),
    (["--connect", "nowhere"], "give HOST:PORT"),
    (["--connect", "127.0.0.1:99999"], "not HOST:PORT"),
])
def test_explain_refuses_a_viewer_it_cannot_reach_before_the_work(work, args, said):
    video = write_avi(work / "viewer.avi")
    assert_refused(drivex("explain", video, *args, timeout=60), said)


def test_explain_spawn_needs_a_display(work):
    video = write_avi(work / "spawn.avi")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    res = subprocess.run([sys.executable, "-m", "drivex.cli.main", "explain", str(video), "--spawn"],
                         capture_output=True, text=True, timeout=60, env=dict(env, RERUN_ANALYTICS="0"))
    if sys.platform.startswith("linux"):
        assert_refused(res, "--spawn needs a display")


def test_app_annotations_go_with_a_video(work):
    assert_refused(drivex("app", BUNDLED, "--annotations", work, "--port", "8098", timeout=60), "--annotations")


# ------------------------------------------------------------------------- third sweep: numbers that lie ---

def _split_with(root: Path, tmp: Path, label: int) -> Path:
    """A copy of the synthetic benchmark ``root`` whose testing split keeps only clips of ``label``."""
    import shutil

    copy = tmp / f"only{label}"
    shutil.copytree(root, copy)
    listing = copy / "testing" / "testing.txt"
    lines = [ln for ln in listing.read_text().splitlines() if ln.split()[1] == str(label)]
    listing.write_text("".join(f"{ln}\n" for ln in lines))
    return copy


def test_results_files_that_are_not_what_they_seem_are_refused(work):
    import numpy as np

    def results(name: str, scores, toas) -> Path:
        np.savez(work / name, pred_scores=scores, gt_labels=np.array([1, 0]), toas=np.array(toas))
        return work / name

    npy = work / "scores.npy"
    np.save(npy, np.zeros((2, 4)))
    cases = {npy: "a single .npy array", BUNDLED / "agent_best.pt": "a PyTorch checkpoint",
             results("complex.npz", np.full((2, 4), 0.5 + 1j), [0.3, -1 / 6]): "must be real numbers",
             results("early.npz", np.full((2, 4), 0.5), [-5.0, -1 / 6]): "negative toa"}
    for path, said in cases.items():
        line = assert_refused(drivex("eval", "--results", path, "--fps", 6), path.name, said)
        assert len(line) < 300  # not every member of the archive
    assert_refused(drivex("eval-saliency", "--pred", npy, "--gt", npy), "a single .npy array")


def test_eval_says_when_a_protocol_would_mislead_and_refuses_options_it_would_ignore(work):
    import numpy as np

    odd = work / "odd-negatives.npz"  # harmless clips whose toa is not DRIVE's -1/fps
    np.savez(odd, pred_scores=np.linspace(0, 1, 24).reshape(4, 6), gt_labels=np.array([1, 0, 1, 0]),
             toas=np.array([0.5, -1.0, 0.4, 0.0]))
    res = drivex("eval", "--results", odd, "--fps", 6, "--json")
    assert res.returncode == 0 and "2 harmless clip(s) have a toa other than -1/fps" in res.stderr
    accidents = work / "accidents-only.npz"
    np.savez(accidents, pred_scores=np.zeros((2, 6)), gt_labels=np.array([1, 1]), toas=np.array([0.5, 0.4]))
    res = drivex("eval", "--results", accidents, "--fps", 6, "--protocol", "strict", "--json")
    assert res.returncode == 0 and "no harmless clip" in res.stderr
    for args, said in (((odd, "--fps", 6, "--data", work), "--data goes with a RUN"),
                       ((odd, "--fps", 6, "--split", "validation", "--faithfulness", 2), "--split and --faithfulness")):
        assert_refused(drivex("eval", "--results", *args), said)
    assert_refused(drivex("eval", BUNDLED, "--data", work, "--fps", 6), "--fps goes with --results")


def test_eval_refuses_clips_that_step_at_different_rates(work):
    import shutil

    dad = work / "dad-mixed"
    for split in ("training", "testing"):
        for k in range(2):  # two of each label: training can hold one of each out for validation
            write_avi(dad / split / "positive" / f"00000{k}.avi", n=100, fps=30)
            write_avi(dad / split / "negative" / f"00001{k}.MP4", n=100, fps=20)  # any video ending, any case
    run = work / "mixed-run"
    shutil.copytree(BUNDLED, run)
    line = assert_refused(drivex("eval", run, "--data", dad, "--out", work / "mixed-eval", timeout=300),
                          "different rates", "30 fps", "20 fps")
    assert "the videos of each frame rate apart" in line and not (work / "mixed-eval").exists()
    assert_refused(drivex("train", "--data", dad, "--out", work / "mixed-train", "--set",  # before any training
                          f"saliency.weights={BUNDLED / 'saliency.pt'}"), "different rates")
    assert not (work / "mixed-train").exists()


def test_oracle_and_eval_refuse_what_they_cannot_answer(work, synth):
    import shutil

    plain = _split_with(synth, work, 0)
    assert_refused(drivex("oracle", plain), "no accident clip")
    res = drivex("oracle", _split_with(synth, work, 1), "--json")  # no harmless clip: metrics undefined, JSON null
    assert res.returncode == 0, res.stderr[-800:]

    def no_nan(token: str):
        raise AssertionError(f"{token} in the JSON")

    json.loads(res.stdout, parse_constant=no_nan)
    for target, said in (("strict.far=0.1", "is not PROTOCOL.METRIC=VALUE"), ("drive.ap=nan", "not a finite number")):
        assert_refused(drivex("oracle", synth, "--target", target), said)
    cut = work / "cut-boxes"  # an annotation whose boxes stop part-way
    shutil.copytree(synth, cut)
    ann = next((cut / "testing" / "annotations").rglob("*.json"))
    doc = json.loads(ann.read_text())
    doc["hazard_boxes"] = doc["hazard_boxes"][:5]
    ann.write_text(json.dumps(doc))
    for args in (("data", "info", cut), ("oracle", cut)):
        assert_refused(drivex(*args), ann.name, "hazard_boxes holds 5 entries")


def test_synth_never_deletes_what_is_not_a_benchmark(work, data):
    """--force replaces a benchmark, never the footage it reads, a file or a folder of someone's files."""
    tiny = ["--clips", 2, "--seconds", 3, "--fps", 10, "--size", "64x32", "--splits", "0,0,1", "--quiet"]
    footage = work / "footage"
    video = write_avi(footage / "my_drive.avi", n=40, fps=10.0)
    before = video.read_bytes()
    assert_refused(drivex("synth", footage, "--backgrounds", footage, *tiny, "--force"), "--backgrounds")
    notes = work / "synth-notes.txt"
    notes.write_text("precious\n")
    assert_refused(drivex("synth", notes, *tiny, "--force"), notes, "is a file")
    mine = work / "synth-mine"
    (mine / "sub").mkdir(parents=True)
    (mine / "sub" / "photo.jpg").write_text("precious\n")
    assert_refused(drivex("synth", mine, *tiny, "--force"), mine, "no drivex synth benchmark")
    assert_refused(drivex("synth", mine, *tiny), mine, "no drivex synth benchmark")  # no vain hint at --force
    link = work / "synth-link"
    link.symlink_to(mine)
    assert_refused(drivex("synth", link, *tiny, "--force"), "symbolic link")
    assert_refused(drivex("synth", notes / "bench", *tiny), "is a file, not a folder")
    listed = sorted(p.name for p in data.rglob("*"))
    assert_refused(drivex("synth", data, *tiny, "--force"), "no drivex synth benchmark")  # a dataset, same layout
    assert sorted(p.name for p in data.rglob("*")) == listed
    assert_refused(drivex("synth", work / "synth-seed", *tiny, "--seed", -5), "--seed")
    assert video.read_bytes() == before and notes.read_text() == "precious\n"
    assert (mine / "sub" / "photo.jpg").read_text() == "precious\n"
    bench = work / "synth-again"
    assert drivex("synth", bench, *tiny).returncode == 0
    res = drivex("synth", bench, *tiny, "--seed", 1, "--force")  # a benchmark is what --force may replace
    assert res.returncode == 0, res.stderr[-800:]
    (bench / "my_notes.txt").write_text("precious\n")  # ... but not what a user put in it
    (bench / "testing" / "eval").mkdir()
    (bench / "testing" / "eval" / "report.md").write_text("precious\n")
    assert_refused(drivex("synth", bench, *tiny, "--seed", 2, "--force"), "did not write", "my_notes.txt",
                   "testing/eval/report.md")
    assert (bench / "my_notes.txt").read_text() == "precious\n"
    assert (bench / "testing" / "eval" / "report.md").read_text() == "precious\n"


def test_eval_results_keep_a_folder_of_other_files_and_name_the_file_at_fault(work):
    import numpy as np

    path = work / "r-ok.npz"
    np.savez(path, pred_scores=np.full((2, 6), 0.4), gt_labels=np.array([1, 0]), toas=np.array([0.5, -1 / 6]))
    mine = work / "eval-mine"
    mine.mkdir()
    (mine / "report.md").write_text("precious\n")
    assert_refused(drivex("eval", "--results", path, "--fps", 6, "--out", mine), mine, "report.md but no metrics.json")
    assert [p.name for p in mine.iterdir()] == ["report.md"] and (mine / "report.md").read_text() == "precious\n"
    again = work / "eval-again"
    again.mkdir()
    (again / "notes.txt").write_text("precious\n")  # files of other names stay beside it
    for _ in range(2):  # its own evaluation it replaces
        res = drivex("eval", "--results", path, "--fps", 6, "--out", again)
        assert res.returncode == 0, res.stderr[-800:]
    assert (again / "notes.txt").read_text() == "precious\n" and (again / "metrics.json").exists()
    late = work / "r-late.npz"
    np.savez(late, pred_scores=np.full((2, 6), 0.4), gt_labels=np.array([1, 0]), toas=np.array([100.0, -1 / 6]))
    assert_refused(drivex("eval", "--results", late, "--fps", 6), late.name, "at or after its last step")


def test_data_info_decode_reads_each_clips_last_frame(work, synth):
    import shutil

    damaged = work / "synth-damaged"
    shutil.copytree(synth, damaged)
    videos = sorted((damaged / "testing" / "rgb_videos").rglob("*.avi"))
    video = videos[0]
    video.write_bytes(video.read_bytes()[:video.stat().st_size // 2])
    assert_refused(drivex("data", "info", damaged, "--decode"), video.name, "truncated")
    res = drivex("data", "info", damaged)  # headers, lines and annotations only
    assert res.returncode == 0, res.stderr[-800:]
    other = videos[-1]  # a second damaged clip is named in the same line, not after the first is mended
    other.write_bytes(other.read_bytes()[:other.stat().st_size // 3])
    line = assert_refused(drivex("data", "info", damaged, "--decode"), "2 of", "do not decode to their last frame",
                          f"{other.parent.name}/{other.stem}", "truncated")
    assert f"{video.parent.name}/{video.stem}" in line


def test_explain_says_when_a_video_is_not_what_the_model_reads(work):
    """One warning each: a step rate far from the run's, under a second of steps, a crop that keeps little."""
    folder = work / "unlike"
    write_avi(folder / "slow.avi", n=12, fps=1.0)  # 1 step/s, where the bundled model steps at 6
    write_avi(folder / "short.avi", n=4)  # 4 steps
    write_avi(folder / "portrait.avi", n=12, size_wh=(54, 96))  # 9:16 cut to 2.4:1 keeps under a quarter
    res = drivex("explain", folder, "--out", work / "unlike-out", "--quiet", timeout=300)
    assert res.returncode == 0, res.stderr[-800:]
    warned = [ln for ln in res.stderr.splitlines() if ln.startswith("drivex: warning:")]
    assert sum("slow.avi" in ln and "steps/s" in ln for ln in warned) == 1, warned
    assert sum("short.avi" in ln and "only 4 steps" in ln for ln in warned) == 1, warned
    assert sum("portrait.avi" in ln and "--fit pad" in ln for ln in warned) == 1, warned
    assert not any("slow.avi" in ln and "--fit pad" in ln for ln in warned)  # 16:9-like footage is not warned


def test_bulk_explain_force_keeps_a_summary_it_did_not_write(work):
    video = write_avi(work / "bulk-src" / "clip.avi")
    mine = work / "bulk-mine"
    mine.mkdir()
    (mine / "summary.csv").write_text("precious\n")
    assert_refused(drivex("explain", video, "--out", mine, "--force", "--quiet"), mine, "no summary.json")
    assert (mine / "summary.csv").read_text() == "precious\n"


def test_eval_results_keep_out_of_a_runs_evaluation_and_refuse_run_options(work):
    """--results --out into a run's evaluation would leave its source.json and results.npz beside other metrics;
    its own results.npz may be scored there again. --fit and --mirror play a RUN's clips: with --results no."""
    import numpy as np

    folder = work / "run-eval"
    folder.mkdir()
    own = folder / "results.npz"
    np.savez(own, pred_scores=np.full((2, 6), 0.4), gt_labels=np.array([1, 0]), toas=np.array([0.5, -1 / 6]))
    (folder / "source.json").write_text(json.dumps({"data": str(work), "split": "testing"}))
    other = work / "other.npz"
    np.savez(other, pred_scores=np.full((2, 6), 0.9), gt_labels=np.array([1, 0]), toas=np.array([0.5, -1 / 6]))
    assert_refused(drivex("eval", "--results", other, "--fps", 6, "--out", folder), folder, "holds a run's evaluation")
    assert sorted(p.name for p in folder.iterdir()) == ["results.npz", "source.json"]
    res = drivex("eval", "--results", own, "--fps", 6, "--out", folder)
    assert res.returncode == 0, res.stderr[-800:]
    for extra in (("--mirror",), ("--fit", "pad")):
        assert_refused(drivex("eval", "--results", other, "--fps", 6, *extra), extra[0], "goes with a RUN")


def test_eval_saliency_refuses_a_negative_ground_truth_and_warns_about_odd_predictions(work):
    import numpy as np

    maps = np.random.default_rng(0).random((3, 8, 8))
    gt, pred, negative, empty = (work / f"sal-{n}.npz" for n in ("gt", "pred", "negative", "empty"))
    np.savez(gt, maps=maps)
    np.savez(pred, maps=maps[::-1])
    np.savez(negative, maps=-maps)
    zeros = maps.copy()
    zeros[1] = 0
    np.savez(empty, maps=zeros)
    assert_refused(drivex("eval-saliency", "--pred", pred, "--gt", negative), negative.name,
                   "3 ground-truth map(s) have negative")
    res = drivex("eval-saliency", "--pred", negative, "--gt", gt)  # a log-density or z-score: CC and NSS hold
    assert res.returncode == 0 and "3 predicted map(s) have negative values" in res.stderr, res.stderr[-800:]
    resized = maps.copy()
    resized[0, 0, 0] = -1e-9  # what a bicubic resize of a map of zeros can leave: not negative in this sense
    np.savez(pred, maps=resized)
    res = drivex("eval-saliency", "--pred", pred, "--gt", gt)
    assert res.returncode == 0 and "negative" not in res.stderr, res.stderr[-800:]
    res = drivex("eval-saliency", "--pred", empty, "--gt", gt, "--json")
    assert res.returncode == 0, res.stderr[-800:]
    warned = [ln for ln in res.stderr.splitlines() if "all zero" in ln]
    assert len(warned) == 1 and "1 predicted map(s)" in warned[0] and "uniform" in warned[0]
    json.loads(res.stdout)


def test_no_output_goes_into_the_packages_own_files(work, data):
    """The bundled model's folder (and the recipes beside it) is part of the installation: every output given
    there, a file or a folder, old or new, is refused before anything is written."""
    import numpy as np

    results = work / "pkg-results.npz"
    np.savez(results, pred_scores=np.full((2, 6), 0.4), gt_labels=np.array([1, 0]), toas=np.array([0.5, -1 / 6]))
    video = write_avi(work / "pkg-video.avi", n=30, fps=10.0)
    assets = BUNDLED.parent
    before = sorted(p.relative_to(assets) for p in assets.rglob("*"))
    cases = [("eval", "--results", results, "--fps", 6, "--out", BUNDLED),
             ("oracle", data, "--out", BUNDLED / "oracle.md"),
             ("explain", video, "--rrd", BUNDLED / "x.rrd"),
             ("explain", video, "--out", BUNDLED / "clips"),
             ("synth", assets / "bench", "--clips", 2, "--seconds", 3, "--fps", 10, "--size", "64x32", "--quiet"),
             ("import-drive", "--sac", results, "--out", assets / "recipes", "--force")]
    try:
        for args in cases:
            assert_refused(drivex(*args), "lies in drivex's own files")
    finally:
        added = [p for p in assets.rglob("*") if p.relative_to(assets) not in before]
        for p in sorted(added, reverse=True):  # a failure here must not leave the package changed
            p.rmdir() if p.is_dir() else p.unlink()
    assert not added
