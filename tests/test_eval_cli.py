"""`drivex eval`, `eval-saliency` and `compare` run as the user runs them, in a subprocess."""

import json
import subprocess
import sys

import numpy as np
import pytest

FPS = "6"


def run(*args):
    return subprocess.run([sys.executable, "-m", "drivex.cli.main", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def drive_layout(n=8, t=12, seed=0):
    """Arrays in DRIVE's results.npz layout (float32 scores and toas, -1/fps for negatives)."""
    rng = np.random.default_rng(seed)
    labels = np.arange(n) % 2
    toa_steps = rng.integers(3, t - 2, n)
    scores = rng.random((n, t)) * 0.5
    for i in np.flatnonzero(labels):
        scores[i, toa_steps[i] - 2:] += 0.5
    gt_fix = np.where(rng.random((n, t, 1)) < 0.5, rng.integers(1, 480, (n, t, 2)), 0)
    return dict(pred_scores=scores.astype(np.float32), gt_labels=labels,
                pred_fixations=rng.integers(0, 480, (n, t, 2)).astype(np.float32),
                gt_fixations=gt_fix.astype(np.float32),
                toas=np.where(labels > 0, toa_steps / 6, -1 / 6).astype(np.float32),
                vids=np.stack([np.ones(n, int), np.arange(n)], 1))


@pytest.fixture
def results_npz(tmp_path):
    path = tmp_path / "results.npz"
    np.savez(path, **drive_layout())
    return path


def test_eval_prints_both_protocols_with_baselines(results_npz):
    res = run("eval", "--results", results_npz, "--fps", FPS)
    assert res.returncode == 0, res.stderr
    for text in ("DRIVE protocol", "Classic protocol", "Strict protocol", "recall before contact", "mTTA@0.5",
                 "TTA@R80", "v-AUC", "random", "all positive", "all negative"):
        assert text in res.stdout


def test_eval_json_schema(results_npz):
    res = run("eval", "--results", results_npz, "--fps", FPS, "--json")
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert set(data) == {"drive", "classic", "strict"}
    assert set(data["drive"]) == {"mtta_at_05", "ap", "precision_at_05", "recall_at_05", "v_auc", "f_auc",
                                  "fixation_distance", "fixation_distance_480x640"}
    assert set(data["classic"]) == {"ap", "mtta", "tta_r80", "precision_at_05", "recall_at_05", "tta_at_05"}
    assert set(data["strict"]) == {"far_bound", "threshold", "far", "recall", "mtta"}
    # DRIVE's results.npz has no input size: its fixations are at DRIVE's own 480x640
    assert data["drive"]["fixation_distance_480x640"] == data["drive"]["fixation_distance"]
    only = json.loads(run("eval", "--results", results_npz, "--fps", FPS, "--json", "--protocol", "drive").stdout)
    assert set(only) == {"drive"} and only["drive"] == data["drive"]


def test_eval_matches_the_library(results_npz):
    from drivex.metrics.evaluation import evaluate
    from drivex.metrics.results import load_results

    expected = evaluate(load_results(results_npz), 6.0, baselines=()).metrics_dict()
    data = json.loads(run("eval", "--results", results_npz, "--fps", FPS, "--json").stdout)
    assert data == expected


def test_eval_out_writes_report(results_npz, tmp_path):
    out = tmp_path / "report"
    res = run("eval", "--results", results_npz, "--fps", FPS, "--out", out, "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads((out / "metrics.json").read_text()) == json.loads(res.stdout)
    md = (out / "report.md").read_text()
    for png in ("pr_curve_drive.png", "pr_curve_classic.png", "tta_recall.png", "score_timelines.png",
                "fixation_errors.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({png})" in md
    (out / "my_plot.png").write_bytes(b"mine")
    res = run("eval", "--results", results_npz, "--fps", FPS, "--out", out, "--protocol", "drive")
    assert res.returncode == 0, res.stderr
    # the folder holds this evaluation alone: no figure of the classic one it replaced, the user's file kept
    assert {p.name for p in out.glob("*.png")} == {"pr_curve_drive.png", "score_timelines.png",
                                                  "fixation_errors.png", "my_plot.png"}


def _without(key):
    arrays = drive_layout()
    del arrays[key]
    return arrays


def _with(**change):
    arrays = drive_layout()
    arrays.update(change)
    return arrays


@pytest.mark.parametrize("arrays, message", [
    (_without("pred_scores"), "missing array(s) pred_scores"),
    (_without("toas"), "missing array(s) toas"),
    (_with(gt_labels=np.zeros(7, int)), "gt_labels must have shape (8,)"),
    (_with(pred_fixations=np.zeros((8, 3, 2))), "pred_fixations must have shape"),
    (_with(pred_scores=np.full((8, 12), np.nan, np.float32)), "NaN"),
    (_with(gt_labels=np.zeros(8, int)), "no accident clip"),
])
def test_malformed_results_give_one_line_errors(tmp_path, arrays, message):
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    res = run("eval", "--results", path, "--fps", FPS)
    assert res.returncode == 2
    assert message in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_not_an_npz_and_missing_options(tmp_path):
    text = tmp_path / "notes.npz"
    text.write_text("hello")
    for args in (["--results", text, "--fps", FPS], ["--results", tmp_path / "none.npz", "--fps", FPS],
                 ["--fps", FPS], ["--results", text, "--fps", "0"]):
        res = run("eval", *args)
        assert res.returncode == 2, args
        assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_eval_saliency(tmp_path):
    gt = np.zeros((2, 8, 8))
    gt[0, 2, 2] = gt[1, 5, 6] = 1.0
    np.savez(tmp_path / "gt.npz", maps=gt)
    np.savez(tmp_path / "pred.npz", anything=gt.copy())
    np.savez(tmp_path / "fix.npz", fixations=np.array([[[2, 2], [-1, -1]], [[6, 5], [-1, -1]]]))
    res = run("eval-saliency", "--pred", tmp_path / "pred.npz", "--gt", tmp_path / "gt.npz", "--json")
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert data["n"] == 2 and data["nss"] is None
    assert data["sim"] == pytest.approx(1.0) and data["cc"] == pytest.approx(1.0)
    assert data["kld"] == pytest.approx(0.0, abs=1e-9)
    res = run("eval-saliency", "--pred", tmp_path / "pred.npz", "--gt", tmp_path / "gt.npz",
              "--fixations", tmp_path / "fix.npz", "--json")
    assert json.loads(res.stdout)["nss"] == pytest.approx(np.sqrt(63))  # one hot pixel of 64
    np.savez(tmp_path / "padding.npz", fixations=np.full((2, 2, 2), -1))  # no fixation at all: said, not "nan"
    res = run("eval-saliency", "--pred", tmp_path / "pred.npz", "--gt", tmp_path / "gt.npz",
              "--fixations", tmp_path / "padding.npz")
    assert res.returncode == 0 and "NSS n/a (no fixation in --fixations" in res.stdout and "nan" not in res.stdout
    np.savez(tmp_path / "two.npz", a=gt, b=gt)
    bad = run("eval-saliency", "--pred", tmp_path / "two.npz", "--gt", tmp_path / "gt.npz")
    assert bad.returncode == 2 and "exactly one array" in bad.stderr
    gt[1] = 0.0  # a frame with no attention at all: the metrics against it are undefined
    np.savez(tmp_path / "blank.npz", maps=gt)
    bad = run("eval-saliency", "--pred", tmp_path / "pred.npz", "--gt", tmp_path / "blank.npz")
    assert bad.returncode == 2 and "hold no attention" in bad.stderr and "index 1" in bad.stderr


def test_compare_metrics_files(tmp_path, results_npz):
    from drivex.metrics.evaluation import evaluate
    from drivex.metrics.results import load_results

    metrics = evaluate(load_results(results_npz), 6.0, baselines=()).metrics_dict()
    a, b = tmp_path / "td3" / "metrics.json", tmp_path / "sac" / "metrics.json"
    for path in (a, b):
        path.parent.mkdir()
        path.write_text(json.dumps(metrics))
    res = run("compare", "--metrics", a, b, "--out", tmp_path / "cmp")
    assert res.returncode == 0, res.stderr
    assert "| metric | td3 | sac |" in res.stdout
    table = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert table["runs"] == ["td3", "sac"]
    assert {"protocol": "drive", "metric": "ap"}.items() <= table["rows"][1].items()
    assert table["rows"][1]["values"] == {"td3": metrics["drive"]["ap"], "sac": metrics["drive"]["ap"]}
    named = run("compare", "--metrics", a, b, "--names", "TD3,SAC")
    assert "| metric | TD3 | SAC |" in named.stdout
    bad = run("compare", "--metrics", a, b, "--names", "one")
    assert bad.returncode == 2 and "2 metrics files" in bad.stderr
    twice = run("compare", "--metrics", a, b, a, "--names", "TD3,TD3,SAC")  # one run would count twice in the mean
    assert twice.returncode == 2 and "given twice" in twice.stderr
    c = tmp_path / "td3_seed1" / "metrics.json"  # another run of the same figures
    c.parent.mkdir()
    c.write_text(json.dumps(metrics))
    grouped = run("compare", "--metrics", a, b, c, "--names", "TD3,SAC,TD3", "--json")
    table = json.loads(grouped.stdout)
    assert table["runs"] == ["TD3", "SAC"] and table["runs_per_column"] == {"TD3": 2, "SAC": 1}
    ap = metrics["drive"]["ap"]
    assert table["rows"][1]["spread"] == {"TD3": {"min": ap, "max": ap, "n": 2}}
    metrics["drive"]["ap"] = "0.9"  # hand-edited: a table showing n/a would hide it
    b.write_text(json.dumps(metrics))
    bad = run("compare", "--metrics", a, b)
    assert bad.returncode == 2 and "'drive.ap' must be a number or null, got \"0.9\"" in bad.stderr


def test_protocol_choices_are_every_protocol_and_all():
    from drivex.cli.evaluate import PROTOCOL_CHOICES
    from drivex.metrics.evaluation import PROTOCOLS

    assert PROTOCOL_CHOICES == (*PROTOCOLS, "all")  # the CLI keeps a literal copy to start fast


def test_eval_keeps_the_runs_step_rate_on_video_of_another_frame_rate():
    """As `drivex explain` does: a run trained at 6 steps/s steps every 3 frames of 20-fps DAD video (not the
    recipe's 5, which would give 4 steps/s); at 30 fps nothing changes, nor for a run that does not say."""
    from types import SimpleNamespace

    from drivex.run_eval import _step_rate_interval

    run = SimpleNamespace(meta={"step_fps": 6.0}, step_fps=6.0)
    assert _step_rate_interval(run, SimpleNamespace(fps=20.0, interval=5)) == 3
    assert _step_rate_interval(run, SimpleNamespace(fps=30.0, interval=5)) is None
    assert _step_rate_interval(SimpleNamespace(meta={}, step_fps=6.0), SimpleNamespace(fps=20.0, interval=5)) is None


def test_default_folders_keep_each_checkpoint_and_way_of_playing_apart(tmp_path):
    """Without --out, another checkpoint than agent_best.pt, --fit pad and --mirror each get their own folder, so
    that no evaluation of a run replaces another."""
    from types import SimpleNamespace

    from drivex.run_eval import default_out

    run = tmp_path / "run"
    def agent(name):
        return SimpleNamespace(path=run, meta={}, checkpoint=run / name)

    names = [default_out(agent("agent_best.pt"), 1, tmp_path / "d", "testing").name,
             default_out(agent("agent_last.pt"), 1, tmp_path / "d", "testing").name,
             default_out(agent("agent_epoch3.pt"), 1, tmp_path / "d", "testing", "pad", True).name,
             default_out(agent("agent_best.pt"), 2, tmp_path / "d", "testing", "crop", True).name]
    assert names == ["eval_testing", "eval_testing_last", "eval_testing_epoch3_pad_mirror",
                     "eval_testing_ensemble2_mirror"]


def test_eval_out_refuses_a_runs_folder(results_npz, tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "agent_best.pt").write_bytes(b"weights")
    res = run("eval", "--results", results_npz, "--fps", FPS, "--out", folder)
    assert res.returncode == 2 and "is a run's folder" in res.stderr and "Traceback" not in res.stderr
    assert sorted(p.name for p in folder.iterdir()) == ["agent_best.pt"]
