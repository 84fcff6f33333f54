"""End-to-end: `drivex train` on a tiny benchmark, then eval / explain / compare / resume on its run."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from train_fixture import TINY, drivex, tiny_bench

from drivex.runs import load_run
from drivex.training.recipe import load_recipe


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    return tiny_bench(tmp_path_factory.mktemp("bench") / "d")


@pytest.fixture(scope="module")
def trained(tiny_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "td3"
    res = drivex("train", "--data", tiny_data, "--out", out, "--set", "train.epochs=2", *TINY, "--quiet")
    assert res.returncode == 0, res.stderr
    return out


def test_train_writes_a_complete_run(trained):
    for name in ("recipe.yaml", "saliency.pt", "agent_best.pt", "agent_last.pt", "state_last.pt", "metrics.jsonl",
                 "train.rrd", "domain.npz"):
        assert (trained / name).exists(), name
    rows = [json.loads(line) for line in (trained / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in rows] == [1, 2]
    assert {"losses/critic", "losses/actor", "losses/policy_accident", "losses/policy_fixation",
            "losses/autoencoder", "val/ap", "val/f_auc", "train/reward"} <= set(rows[-1])
    recipe = yaml.safe_load((trained / "recipe.yaml").read_text())
    assert recipe["learner"] == "td3" and recipe["train"]["epochs"] == 2


def test_run_loads_and_acts(trained):
    run = load_run(trained)
    # the default recipe (td3_lite) observes drivex's state
    dim = run.learner.config.network.dim_state
    assert run.recipe.state == "drivex" and dim == 179
    action, _ = run.learner.act(torch.zeros(2, dim), __import__("drivex.agents", fromlist=["x"]).zero_lstm_state(2),
                                explore=False)
    assert action.shape == (2, 3) and action.abs().max() <= 1


def test_eval_run_writes_report_and_results(trained, tiny_data, tmp_path):
    res = drivex("eval", trained, "--data", tiny_data, "--out", tmp_path / "ev", "--json")
    assert res.returncode == 0, res.stderr
    metrics = json.loads(res.stdout)
    assert set(metrics) == {"drive", "classic", "strict"}
    assert "f_auc" in metrics["drive"] and "tta_r80" in metrics["classic"] and "recall" in metrics["strict"]
    # the run's input is 96x160: at DRIVE's 480x640 the x errors count 4 times, the y errors 5 times
    results = np.load(tmp_path / "ev" / "results.npz")
    pred, gt = results["pred_fixations"], results["gt_fixations"]
    assert results["input_hw"].tolist() == [96, 160]
    per_clip = [np.mean(np.hypot(*((p[g[:, 0] > 0] - g[g[:, 0] > 0]) * [4, 5]).T))
                for p, g in zip(pred, gt, strict=True) if (g[:, 0] > 0).any()]
    assert metrics["drive"]["fixation_distance_480x640"] == pytest.approx(np.mean(per_clip), rel=1e-4)
    for name in ("results.npz", "metrics.json", "report.md"):
        assert (tmp_path / "ev" / name).exists()
    assert json.loads((tmp_path / "ev" / "metrics.json").read_text()) == metrics


def test_eval_cuts_only_clips_of_another_aspect(trained, tiny_data, tmp_path):
    """The tiny benchmark is the run's own aspect: --fit crop (the default) and --fit pad score it alike."""
    for fit in ("crop", "pad"):
        res = drivex("eval", trained, "--data", tiny_data, "--out", tmp_path / fit, "--fit", fit)
        assert res.returncode == 0, res.stderr
    crop, pad = (np.load(tmp_path / f / "results.npz") for f in ("crop", "pad"))
    np.testing.assert_array_equal(crop["pred_scores"], pad["pred_scores"])
    assert json.loads((tmp_path / "pad" / "source.json").read_text())["fit"] == "pad"
    # --mirror plays the same clips flipped left-right: the same steps, the driver's fixations at width - x
    res = drivex("eval", trained, "--data", tiny_data, "--out", tmp_path / "mirror", "--mirror")
    assert res.returncode == 0, res.stderr
    flipped = np.load(tmp_path / "mirror" / "results.npz")
    assert flipped["pred_scores"].shape == crop["pred_scores"].shape
    seen = crop["gt_fixations"][..., 0] > 0
    width = 160  # the tiny benchmark's 160x96 input is its videos' own size
    np.testing.assert_allclose(flipped["gt_fixations"][..., 0][seen], width - crop["gt_fixations"][..., 0][seen])
    np.testing.assert_array_equal(flipped["gt_fixations"][..., 1], crop["gt_fixations"][..., 1])
    assert json.loads((tmp_path / "mirror" / "source.json").read_text())["mirror"] is True


def test_eval_run_scores_only_the_protocol_asked_for(trained, tiny_data, tmp_path):
    res = drivex("eval", trained, "--data", tiny_data, "--out", tmp_path / "ev", "--protocol", "strict", "--json")
    assert res.returncode == 0, res.stderr
    metrics = json.loads(res.stdout)
    assert set(metrics) == {"strict"} and {"threshold", "recall", "far"} <= set(metrics["strict"])
    assert "Strict protocol" in (tmp_path / "ev" / "report.md").read_text()


def test_compare_two_runs(trained, tiny_data, tmp_path):
    res = drivex("compare", trained, trained, "--data", tiny_data, "--names", "a,b", "--out", tmp_path)
    assert res.returncode == 0, res.stderr
    assert "| metric | a | b |" in res.stdout and (tmp_path / "compare.json").exists()


def test_explain_with_annotations(trained, tiny_data, tmp_path):
    video = tiny_data / "training" / "rgb_videos" / "2" / "001.avi"
    res = drivex("explain", video, "--rrd", tmp_path / "x.rrd", "--run", trained, "--annotations",
                 tiny_data / "training" / "2" / "001", "--json")
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["steps"] == 6 and summary["toa_s"] == pytest.approx(20 / 30)
    from rerun.chunk import RrdReader

    entities = {str(ch.entity_path) for ch in RrdReader(str(tmp_path / "x.rrd")).stream()}
    assert "/video/fixation/ground_truth" in entities and "/score/accident_time" in entities


def test_existing_run_is_not_overwritten(trained, tiny_data):
    before = (trained / "agent_best.pt").read_bytes()
    res = drivex("train", "--data", tiny_data, "--out", trained, *TINY)
    assert res.returncode == 2 and "--resume" in res.stderr and res.stderr.count("\n") == 1
    assert (trained / "agent_best.pt").read_bytes() == before


def test_resume_continues_the_runs_own_recipe(trained, tiny_data, tmp_path):
    """--resume reads the run's recipe.yaml, not the default recipe: a bare --resume keeps what the run was
    started with, and a change to what it learns is refused in one line, leaving the run as it was."""
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    before = (run / "recipe.yaml").read_text()
    sac = Path(__file__).parents[1] / "train" / "sac_lite.yaml"
    for args, field in [(["--set", "state=drive"], "state 'drivex' (now 'drive')"),
                        (["--config", sac], "learner 'td3' (now 'sac')")]:
        res = drivex("train", "--data", tiny_data, "--out", run, "--resume", *args, "--quiet")
        assert res.returncode == 2 and field in res.stderr and res.stderr.count("\n") == 1, res.stderr
        assert (run / "recipe.yaml").read_text() == before
    other = tiny_bench(tmp_path / "other")  # the same clips elsewhere: another dataset as far as a run can tell
    for args, said in [(["--data", tiny_data, "--set", "train.epochs=1"], "has finished 2 epochs"),
                       (["--data", other, "--set", "train.epochs=3"], "was trained on")]:
        res = drivex("train", "--out", run, "--resume", *args, "--quiet")
        assert res.returncode == 2 and said in res.stderr and res.stderr.count("\n") == 1, res.stderr
        assert (run / "recipe.yaml").read_text() == before
    res = drivex("train", "--data", tiny_data, "--out", run, "--resume", "--set", "train.epochs=3", "--quiet")
    assert res.returncode == 0, res.stderr
    assert [json.loads(line)["epoch"] for line in (run / "metrics.jsonl").read_text().splitlines()] == [1, 2, 3]
    resumed = load_recipe(run / "recipe.yaml")
    assert resumed.saliency.input_shape == (96, 160) and resumed.env.batch_size == 3 and resumed.train.epochs == 3


def test_flow_is_the_whole_frames_unless_the_recipe_asks_for_the_pictures(trained, tmp_path):
    assert load_recipe(None).flow == "frame" and load_run(trained).observer.flow == "frame"
    assert yaml.safe_load((trained / "recipe.yaml").read_text())["flow"] == "frame"
    old = tmp_path / "old"
    shutil.copytree(trained, old)
    stored = yaml.safe_load((old / "recipe.yaml").read_text())
    del stored["flow"]  # a run made before the field: its flow was the whole letterboxed frame's
    (old / "recipe.yaml").write_text(yaml.safe_dump(stored))
    assert load_run(old).observer.flow == "frame"
    stored["flow"] = "picture"
    (old / "recipe.yaml").write_text(yaml.safe_dump(stored))
    observer = load_run(old).observer
    assert observer.flow == "picture" and observer.needs_motion


def test_app_session_whatif_replays_the_next_step(trained, tiny_data):
    from drivex.explain.runner import make_session

    video = tiny_data / "training" / "rgb_videos" / "2" / "001.avi"
    session = make_session(video, run=trained, annotations=tiny_data / "training" / "2" / "001")
    records = session.records
    assert len(records) == 6 and session.toa_s == pytest.approx(20 / 30)
    assert records[1].gt_fixation_video_xy is not None and records[0].gt_fixation_video_xy is None
    # Looking where the agent itself looked reproduces its own next step (up to integer-pixel rounding).
    same = session.whatif(2, records[2].fixation_video_xy)
    assert abs(same.score - records[3].score) < 0.02
    assert same.top_down.shape == records[3].top_down.shape
    other = session.whatif(2, (5.0, 5.0))
    assert other.fusion_weight == pytest.approx(records[3].fusion_weight)
    assert session.whatif(len(records) - 1, (5.0, 5.0)) is None


def test_app_layout_with_a_real_session(trained, tiny_data):
    import socket

    import viser

    from drivex.explain.runner import make_session
    from viewers.app import build_app

    video = tiny_data / "training" / "rgb_videos" / "2" / "001.avi"
    session = make_session(video, run=trained, annotations=tiny_data / "training" / "2" / "001")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    try:
        handles = build_app(server, session)
        handles.gui_frame.value = 2
        handles.on_pixel_click((30.0, 20.0))
        assert handles.whatif_step == 2 and handles.whatif_result is not None
        assert 0.0 <= handles.whatif_result.score <= 1.0
    finally:
        server.stop()


def test_train_on_dad_holds_out_validation(trained, tmp_path):
    from dada_fixture import write_video

    for folder in ("positive", "negative"):
        for k in range(3):
            write_video(tmp_path / "dad" / "training" / folder / f"{folder[:3]}{k}.mp4", 100, size_wh=(80, 45),
                        fps=20, value=lambda j, k=k: (7 * j + 40 * k) % 256)
    res = drivex("train", "--data", tmp_path / "dad", "--out", tmp_path / "r0", *TINY, "--quiet")
    assert res.returncode == 2 and "saliency.weights" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "r0").exists()  # found before the run folder is made (it would block the fix)
    res = drivex("train", "--data", tmp_path / "dad", "--out", tmp_path / "r1", *TINY, "--set", "train.epochs=1",
                 "--set", "env.interval=10", "--set", f"saliency.weights={trained / 'saliency.pt'}", "--quiet")
    assert res.returncode == 0, res.stderr
    assert "no validation split; validating on 2 training clips held out" in res.stderr
    rows = [json.loads(line) for line in (tmp_path / "r1" / "metrics.jsonl").read_text().splitlines()]
    assert rows[-1]["val/fixation_distance"] is None and rows[-1]["val/ap"] is not None
    held_out = tmp_path / "r1" / "validation_held_out.txt"
    assert len(held_out.read_text().splitlines()) == 2
    held_out.write_text("positive/pos9 1 0 99\n")  # as if an earlier run had held out other clips
    res = drivex("train", "--data", tmp_path / "dad", "--out", tmp_path / "r1", *TINY, "--set", "train.epochs=2",
                 "--set", "env.interval=10", "--set", f"saliency.weights={trained / 'saliency.pt'}", "--resume",
                 "--quiet")
    assert res.returncode == 2 and "validation_held_out.txt" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.parametrize("state, dim", [("drivex", 179), ("drivex+change", 226)])
def test_drivex_state_trains_and_explains_as_it_was_evaluated(tiny_data, trained, tmp_path, state, dim):
    """``state: drivex`` end to end: the env's rollout (eval) and the streaming explainer build the same
    observations (flow, gaze, position, and the running mean of ``change``), so a clip's scores agree step
    by step, and the app's what-if at the agent's own fixation replays its next step."""
    from drivex.data.datasets import open_dataset
    from drivex.explain.runner import VideoExplainer, make_session

    out = tmp_path / "td3x"
    res = drivex("train", "--data", tiny_data, "--out", out, "--set", "train.epochs=1", "--set", f"state={state}",
                 "--set", f"saliency.weights={trained / 'saliency.pt'}", *TINY, "--quiet")
    assert res.returncode == 0, res.stderr
    run = load_run(out)
    assert run.observer.state_spec.name == state and run.learner.config.network.dim_state == dim
    res = drivex("eval", out, "--data", tiny_data, "--out", tmp_path / "ev")
    assert res.returncode == 0, res.stderr
    scores = np.load(tmp_path / "ev" / "results.npz")["pred_scores"]
    clip = next(iter(open_dataset(tiny_data, "testing", interval=5)))
    explained = [r.score for r in VideoExplainer(run, clip.video.path, interval=5)]
    assert len(explained) >= clip.num_steps
    np.testing.assert_allclose(explained[:clip.num_steps], scores[0, :clip.num_steps], atol=2e-4)
    session = make_session(clip.video.path, run=out)
    same = session.whatif(3, session.records[3].fixation_video_xy)
    assert abs(same.score - session.records[4].score) < 0.02


def test_domain_shift_reaches_explain_and_domain_fit_refits(trained, tiny_data, tmp_path):
    from drivex.data.datasets import open_dataset

    video = next(iter(open_dataset(tiny_data, "testing"))).video.path
    res = drivex("explain", video, "--run", trained, "--rrd", tmp_path / "x.rrd", "--json")
    assert res.returncode == 0, res.stderr
    shift = json.loads(res.stdout)["domain_shift"]
    assert isinstance(shift, float) and shift >= 0
    before = dict(np.load(trained / "domain.npz"))
    res = drivex("domain-fit", trained, "--data", tiny_data, "--json")
    assert res.returncode == 0, res.stderr
    fit = json.loads(res.stdout)
    assert fit["n_train"] > 0 and fit["held_out_quantiles"][-1] == pytest.approx(1.0)
    after = np.load(trained / "domain.npz")
    for key, value in before.items():  # the same data and G give the same model
        if key == "features":
            assert str(after[key]) == str(value)
        else:
            np.testing.assert_allclose(after[key], value, rtol=1e-6)
    assert str(after["features"]) == "texture" and after["mean"].shape == (30,)  # 3 scales x 10 patterns


def test_a_domain_model_that_does_not_fit_the_run_is_refused_with_the_fix(trained, tiny_data, tmp_path):
    from drivex.data.datasets import open_dataset

    copy = tmp_path / "run"
    shutil.copytree(trained, copy)
    wrong = dict(np.load(copy / "domain.npz"))
    wrong.update(mean=wrong["mean"][:10], std=wrong["std"][:10], precision=np.eye(10))
    np.savez(copy / "domain.npz", **wrong)
    video = next(iter(open_dataset(tiny_data, "testing"))).video.path
    res = drivex("explain", video, "--run", copy, "--rrd", tmp_path / "x.rrd")
    assert res.returncode == 2 and "drivex domain-fit" in res.stderr and "Traceback" not in res.stderr


def test_state_bounds_fit_apply_and_refuse_what_does_not_fit(trained, tiny_data, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(trained, copy)
    res = drivex("state-bounds", copy, "--data", tiny_data, "--percentile", "10", "--quiet", "--json")
    assert res.returncode == 0, res.stderr
    fit = json.loads(res.stdout)
    assert fit["dim"] == 179 and fit["percentile"] == 10.0 and fit["n_states"] == 6 * 6  # 6 clips of 6 steps
    run = load_run(copy)
    assert run.learner.bounds is not None and np.all(run.learner.bounds.lo <= run.learner.bounds.hi)
    assert load_run(copy, bounds=False).learner.bounds is None and load_run(trained).learner.bounds is None
    res = drivex("eval", copy, "--data", tiny_data, "--out", tmp_path / "ev", "--json")
    assert res.returncode == 0, res.stderr
    # bounds of another state size are refused, with the command that refits them
    wrong = dict(np.load(copy / "state_bounds.npz"))
    np.savez(copy / "state_bounds.npz", **dict(wrong, lo=wrong["lo"][:10], hi=wrong["hi"][:10]))
    res = drivex("eval", copy, "--data", tiny_data, "--out", tmp_path / "ev2")
    assert res.returncode == 2 and "drivex state-bounds" in res.stderr and "Traceback" not in res.stderr
    res = drivex("state-bounds", copy, "--data", tiny_data, "--remove")  # fits nothing: --data is a mistake
    assert res.returncode == 2 and "give it no --data" in res.stderr and (copy / "state_bounds.npz").exists()
    res = drivex("state-bounds", copy, "--remove")
    assert res.returncode == 0 and not (copy / "state_bounds.npz").exists()
    res = drivex("state-bounds", copy, "--data", tiny_data, "--percentile", "50")
    assert res.returncode == 2 and "Traceback" not in res.stderr


def test_a_clip_far_outside_training_gets_one_warning(trained, tiny_data, tmp_path):
    from drivex.data.datasets import open_dataset

    copy = tmp_path / "run"
    shutil.copytree(trained, copy)
    strict = dict(np.load(copy / "domain.npz"))
    strict["scale"] = np.float64(strict["scale"]) / 1000  # every frame is now 1000x the calibration distance
    np.savez(copy / "domain.npz", **strict)
    video = next(iter(open_dataset(tiny_data, "testing"))).video.path
    res = drivex("explain", video, "--run", copy, "--rrd", tmp_path / "x.rrd", "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["domain_shift"] > 100
    warnings = [ln for ln in res.stderr.splitlines() if "far outside what the model was trained on" in ln]
    assert len(warnings) == 1 and "little trust" in warnings[0]


def test_select_by_accident_loss_keeps_the_lowest_and_every_epoch(trained, tiny_data, tmp_path):
    out = tmp_path / "loss"
    res = drivex("train", "--data", tiny_data, "--out", out, "--set", "train.epochs=3", "--set",
                 "train.select=accident_loss", "--set", "train.keep_epochs=true", "--set",
                 f"saliency.weights={trained / 'saliency.pt'}", *TINY, "--quiet")
    assert res.returncode == 0, res.stderr
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    losses = [r["val/accident_loss"] for r in rows]
    assert all(np.isfinite(losses)) and min(losses) > 0
    best = torch.load(out / "agent_best.pt", weights_only=False)["meta"]["epoch"]
    assert best == 1 + int(np.argmin(losses))
    for epoch in (1, 2, 3):
        kept = torch.load(out / f"agent_epoch{epoch}.pt", weights_only=False)
        assert kept["meta"]["epoch"] == epoch
    last = torch.load(out / "agent_last.pt", weights_only=False)["learner"]
    kept = torch.load(out / "agent_epoch3.pt", weights_only=False)["learner"]
    assert torch.equal(_first_tensor(last), _first_tensor(kept))
    res = drivex("eval", out / "agent_epoch2.pt", "--data", tiny_data, "--json")  # an epoch evaluates as a run
    assert res.returncode == 0, res.stderr


def test_select_average_keeps_the_mean_of_the_epochs_and_resumes_exactly(trained, tiny_data, tmp_path):
    from drivex.data.datasets import open_dataset

    common = ["--set", "train.select=average", "--set", "train.average_from=2", "--set", "train.keep_epochs=true",
              "--set", f"saliency.weights={trained / 'saliency.pt'}", *TINY, "--quiet"]
    out = tmp_path / "avg"
    res = drivex("train", "--data", tiny_data, "--out", out, "--set", "train.epochs=3", *common)
    assert res.returncode == 0, res.stderr
    assert "average of epochs 2-3: mtta_at_05=" in res.stdout
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert "val_average/ap" not in rows[0] and all(np.isfinite(r["val_average/ap"]) for r in rows[1:])
    best = torch.load(out / "agent_best.pt", weights_only=True)
    assert best["meta"]["averaged_epochs"] == [2, 3] and best["meta"]["val"]["val/ap"] == rows[2]["val_average/ap"]
    epochs = [torch.load(out / f"agent_epoch{k}.pt", weights_only=True)["learner"]["networks"] for k in (2, 3)]
    averaged = best["learner"]["networks"]
    for name, value in averaged.items():
        torch.testing.assert_close(value, (epochs[0][name] + epochs[1][name]) / 2)
    assert not torch.equal(averaged["accident.mean_linear.weight"], epochs[1]["accident.mean_linear.weight"])
    assert (out / "agent_average.pt").read_bytes() == (out / "agent_best.pt").read_bytes()
    res = drivex("eval", out, "--data", tiny_data, "--json")
    assert res.returncode == 0, res.stderr
    assert (out / "eval_testing" / "metrics.json").is_file()  # on its own training data: no data name
    video = next(iter(open_dataset(tiny_data, "testing"))).video.path  # a checkpoint explains as its run does
    res = drivex("explain", video, "--run", out / "agent_epoch2.pt", "--rrd", tmp_path / "e2.rrd", "--json")
    assert res.returncode == 0 and json.loads(res.stdout)["steps"] > 0, res.stderr
    # stopped after epoch 2 and resumed: the same mean as the run never interrupted
    cut = tmp_path / "cut"
    for epochs in (2, 3):
        res = drivex("train", "--data", tiny_data, "--out", cut, "--set", f"train.epochs={epochs}", *common,
                     *(["--resume"] if epochs == 3 else []))
        assert res.returncode == 0, res.stderr
    resumed = torch.load(cut / "agent_best.pt", weights_only=True)["learner"]["networks"]
    assert all(torch.equal(resumed[k], averaged[k]) for k in averaged)


@pytest.mark.parametrize("sets, said", [
    (["train.select=average"], "train.select: average needs train.average_from"),
    (["train.average_from=0"], "train.average_from must be an epoch >= 1"),
    (["train.average_from=4", "train.epochs=3"], "after the last epoch (3)"),
])
def test_bad_averaging_is_one_line(tiny_data, tmp_path, sets, said):
    res = drivex("train", "--data", tiny_data, "--out", tmp_path / "r", *(a for s in sets for a in ("--set", s)),
                 *TINY, "--quiet")
    assert res.returncode == 2 and said in res.stderr and res.stderr.count("\n") == 1, res.stderr
    assert not (tmp_path / "r").exists()


def _first_tensor(tree):
    while isinstance(tree, dict):
        tree = next(iter(tree.values()))
    return tree


def _record_clips(monkeypatch, name, sink, what):
    """Wrap drivex.training.agent's ``name`` (called as ``name(env, learner, clips, ...)``) so that
    ``what(clip)`` of every clip it is given lands in ``sink``."""
    import drivex.training.agent as agent_module

    real = getattr(agent_module, name)

    def recording(env, learner, clips, *args, **kw):
        sink.extend(what(c) for c in clips)
        return real(env, learner, clips, *args, **kw)

    monkeypatch.setattr(agent_module, name, recording)


def test_phase_jitter_plays_every_clip_at_random_phases_and_validates_at_phase_zero(trained, tiny_data, tmp_path,
                                                                                    monkeypatch):
    from drivex.training.agent import train_agent

    played: list[tuple[str, int]] = []
    _record_clips(monkeypatch, "train_episode", played, lambda c: (c.clip_id, c.start))
    common = [o for o in TINY if o != "--set"]
    common += ["train.log_rerun=false", f"saliency.weights={trained / 'saliency.pt'}"]
    row = train_agent(load_recipe(None, common + ["train.epochs=3", "train.phase_jitter=true"]), tiny_data,
                      tmp_path / "pj", progress=False)
    assert np.isfinite(row["val/ap"])
    assert len(played) == 3 * 6 and {c for c, _ in played} == {f"{1 + i % 2}/{i:03d}" for i in range(6)}
    assert all(0 <= start < 5 for _, start in played) and len({s for _, s in played}) > 1  # phases vary
    # off (the default), every clip plays from its own first frame, as DRIVE's loop does
    played.clear()
    train_agent(load_recipe(None, common + ["train.epochs=1"]), tiny_data, tmp_path / "off", progress=False)
    assert len(played) == 6 and {s for _, s in played} == {0}


def test_mirror_plays_a_random_half_flipped_and_validates_unflipped(trained, tiny_data, tmp_path, monkeypatch):
    from drivex.training.agent import train_agent

    played, validated = [], []
    _record_clips(monkeypatch, "train_episode", played, lambda c: (c.clip_id, c.mirrored))
    _record_clips(monkeypatch, "predict", validated, lambda c: c.mirrored)
    common = [o for o in TINY if o != "--set"]
    common += ["train.log_rerun=false", f"saliency.weights={trained / 'saliency.pt'}"]
    row = train_agent(load_recipe(None, common + ["train.epochs=4", "train.mirror=true"]), tiny_data,
                      tmp_path / "m", progress=False)
    assert np.isfinite(row["val/ap"])
    assert len(played) == 4 * 6 and 0 < sum(m for _, m in played) < len(played)
    assert validated and not any(validated)


def _run_with_other_inputs(trained: Path, tiny_data: Path, tmp_path: Path) -> Path:
    """A copy of ``trained`` whose inputs are clipped to tight state bounds, so that it scores otherwise."""
    other = tmp_path / "other"
    shutil.copytree(trained, other)
    res = drivex("state-bounds", other, "--data", tiny_data, "--percentile", "30", "--quiet")
    assert res.returncode == 0, res.stderr
    return other


def _run_with_another_interval(trained: Path, tmp_path: Path) -> Path:
    """A copy of ``trained`` whose steps do not line up with its own (frame interval one more)."""
    shifted = tmp_path / "shifted"
    shutil.copytree(trained, shifted)
    recipe = yaml.safe_load((shifted / "recipe.yaml").read_text())
    recipe["env"]["interval"] += 1
    (shifted / "recipe.yaml").write_text(yaml.safe_dump(recipe))
    return shifted


def test_eval_of_several_runs_scores_their_ensemble(trained, tiny_data, tmp_path):
    other = _run_with_other_inputs(trained, tiny_data, tmp_path)
    alone = {}
    for name, run in (("a", trained), ("b", other)):
        res = drivex("eval", run, "--data", tiny_data, "--out", tmp_path / name, "--json")
        assert res.returncode == 0, res.stderr
        alone[name] = np.load(tmp_path / name / "results.npz")
    assert not np.allclose(alone["a"]["pred_scores"], alone["b"]["pred_scores"])
    res = drivex("eval", other, trained, "--data", tiny_data, "--json")  # default out: the first run's folder
    assert res.returncode == 0, res.stderr
    metrics = json.loads(res.stdout)
    assert metrics["ensemble"] == {"members": 2} and {"drive", "classic", "strict"} <= set(metrics)
    both = np.load(other / "eval_testing_ensemble2" / "results.npz")
    for key in ("pred_scores", "pred_fixations"):
        np.testing.assert_allclose(both[key], (alone["a"][key] + alone["b"][key]) / 2, rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(both["gt_labels"], alone["a"]["gt_labels"])
    # members whose steps do not line up, and faithfulness (one run's attention), are refused on one line
    shifted = _run_with_another_interval(trained, tmp_path)
    for args in ((shifted,), (other, "--faithfulness", "1")):
        res = drivex("eval", trained, *args, "--data", tiny_data, "--out", tmp_path / "bad")
        assert res.returncode == 2 and "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_explain_and_app_of_several_runs_play_their_ensemble(trained, tiny_data, tmp_path):
    """``--run A --run B``: each member plays the video on its own; the record is the mean of theirs (as
    ``drivex eval A B`` scores an ensemble), with each member's score kept, in one video, in bulk and in
    the app's what-if; members whose steps do not line up are refused on one line."""
    from drivex.data.datasets import open_dataset
    from drivex.explain.runner import VideoExplainer, make_session

    other = _run_with_other_inputs(trained, tiny_data, tmp_path)
    clip = next(c for c in open_dataset(tiny_data, "testing") if c.label == 1)
    video = clip.video.path
    alone = [list(VideoExplainer(load_run(r), video)) for r in (trained, other)]
    scores = np.array([[r.score for r in recs] for recs in alone])
    assert not np.allclose(scores[0], scores[1])

    # fp32 throughout, as the members alone (``auto`` is bf16 on a CPU with AVX512-BF16 or AMX)
    res = drivex("explain", video, "--run", trained, "--run", other, "--rrd", tmp_path / "e.rrd", "--json",
                 "--precision", "fp32")
    assert res.returncode == 0, res.stderr
    s = json.loads(res.stdout)
    assert s["steps"] == scores.shape[1] and (tmp_path / "e.rrd").stat().st_size > 0
    np.testing.assert_allclose(s["max_score"], scores.mean(axis=0).max(), atol=1e-6)
    np.testing.assert_allclose(s["member_max_scores"], scores.max(axis=1), atol=1e-6)

    session = make_session(video, run=[trained, other], precision="fp32")
    rec = session.records[2]
    assert rec.member_scores == pytest.approx(tuple(scores[:, 2]), abs=1e-6)
    assert rec.score == pytest.approx(scores[:, 2].mean(), abs=1e-6)
    for field in ("fixation_video_xy", "fixation_input_xy"):
        np.testing.assert_allclose(getattr(rec, field), np.mean([getattr(a[2], field) for a in alone], axis=0),
                                   atol=1e-4)
    np.testing.assert_allclose(rec.fused, (alone[0][2].fused + alone[1][2].fused) / 2, atol=1e-6)
    point = (20.0, 30.0)
    single = [make_session(video, run=r, precision="fp32").whatif(2, point) for r in (trained, other)]
    both = session.whatif(2, point)
    assert both.score == pytest.approx((single[0].score + single[1].score) / 2, abs=1e-6)
    np.testing.assert_allclose(both.fused, (single[0].fused + single[1].fused) / 2, atol=1e-6)

    res = drivex("explain", video.parent, "--run", trained, "--run", other, "--out", tmp_path / "bulk", "--quiet")
    assert res.returncode == 0, res.stderr
    summary = json.loads((tmp_path / "bulk" / "summary.json").read_text())
    assert summary["run"] == f"{trained}, {other}" and summary["failed"] == 0

    shifted = _run_with_another_interval(trained, tmp_path)
    res = drivex("explain", video, "--run", trained, "--run", shifted, "--rrd", tmp_path / "bad.rrd")
    assert res.returncode == 2 and "cannot join an ensemble" in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not (tmp_path / "bad.rrd").exists()


def test_an_ensemble_shares_the_bottom_up_pass_between_members_with_the_same_g(trained, tiny_data, tmp_path):
    """Members with one G get one bottom-up pass per chunk between them, a member with another G its own,
    and every member's steps are what it does alone."""
    from drivex.bench_all import run_with_nudged_g
    from drivex.data.datasets import open_dataset
    from drivex.explain.runner import EnsembleExplainer, VideoExplainer

    video = next(c for c in open_dataset(tiny_data, "testing") if c.label == 1).video.path
    agents = [load_run(r) for r in (trained, trained, run_with_nudged_g(trained, tmp_path / "nudged"))]
    alone = [list(VideoExplainer(a, video)) for a in agents]
    assert not np.allclose(alone[0][3].bottom_up, alone[2][3].bottom_up)  # the nudged G sees otherwise
    calls = [0, 0, 0]
    for k, a in enumerate(agents):
        def counted(x, bottom_up=a.observer.bottom_up, k=k):
            calls[k] += 1
            return bottom_up(x)
        a.observer.bottom_up = counted
    together = list(EnsembleExplainer(agents, video, chunk=4))
    chunks = -(-len(together) // 4)
    assert calls == [chunks, 0, chunks]
    for step, rec in enumerate(together):
        assert rec.member_scores == pytest.approx([a[step].score for a in alone], abs=1e-6)
        np.testing.assert_allclose(rec.bottom_up, np.mean([a[step].bottom_up for a in alone], axis=0), atol=1e-6)
        np.testing.assert_allclose(rec.fixation_input_xy, np.mean([a[step].fixation_input_xy for a in alone], 0),
                                   atol=1e-4)


def test_explain_crops_footage_of_another_aspect_to_the_training_one(trained, tiny_data, tmp_path):
    """A clip taller than the training footage (16 rows of black above and below a 2.4:1 frame) is cut back
    to the training aspect by default (``fit: crop``): the agent sees, and the records hold, the original
    picture, and ground-truth points move with the crop; ``fit: pad`` keeps the whole frame."""
    import cv2

    from drivex.explain.ground_truth import ClipAnnotations
    from drivex.explain.runner import VideoExplainer
    from drivex.io.video import VideoReader

    src = tiny_data / "training" / "rgb_videos" / "2" / "001.avi"
    frames = [f.rgb for f in VideoReader(src)]
    h, w = frames[0].shape[:2]
    tall = tmp_path / "tall.avi"
    writer = cv2.VideoWriter(str(tall), cv2.VideoWriter_fourcc(*"MJPG"), 30, (w, h + 32))
    for f in frames:
        writer.write(cv2.cvtColor(np.pad(f, ((16, 16), (0, 0), (0, 0))), cv2.COLOR_RGB2BGR))
    writer.release()
    run = load_run(trained)
    ann = ClipAnnotations(label=1, toa_frame=20, fixations=np.full((30, 2), [60.0, 40.0]),
                          hazard_boxes=[[10, 20, 50, 60]] * 30)
    cropped = VideoExplainer(run, tall, interval=5, annotations=ann)
    assert cropped.frame_crop is not None and (cropped.frame_crop.y0, cropped.frame_crop.h) == (16, h)
    records = list(cropped)
    assert records[0].frame.shape[:2] == (h, w) and records[0].fused.shape[1] > 0
    assert np.abs(records[2].frame.astype(float) - frames[10].astype(float)).mean() < 4.0  # the original picture
    assert records[0].gt_fixation_video_xy == (60.0, 24.0) and records[0].hazard_box == (10.0, 4.0, 50.0, 44.0)
    padded = list(VideoExplainer(run, tall, interval=5, annotations=ann, fit="pad"))
    assert padded[0].frame.shape[:2] == (h + 32, w) and padded[0].gt_fixation_video_xy == (60.0, 40.0)
    # mirrored as well (--mirror): the cut picture flipped, the annotations with it (x -> width - x)
    flipped = list(VideoExplainer(run, tall, interval=5, annotations=ann, mirror=True))
    np.testing.assert_array_equal(flipped[0].frame, records[0].frame[:, ::-1])
    assert flipped[0].gt_fixation_video_xy == (w - 60.0, 24.0)
    assert flipped[0].hazard_box == (w - 50.0, 4.0, w - 10.0, 44.0)
    assert VideoExplainer(run, src, interval=5).frame_crop is None  # the training aspect: nothing cut


def test_an_ensemble_that_would_cut_a_video_two_ways_is_refused(trained, tiny_data):
    import dataclasses

    from drivex.errors import DrivexError
    from drivex.explain.runner import EnsembleExplainer

    video = tiny_data / "training" / "rgb_videos" / "2" / "001.avi"
    run = load_run(trained)
    wide = dataclasses.replace(run, meta={**run.meta, "image_hw": [720, 1280]})  # trained on 16:9 footage
    with pytest.raises(DrivexError, match="--fit pad"):
        EnsembleExplainer([run, wide], video)
    assert len(list(EnsembleExplainer([run, wide], video, fit="pad"))) > 0
