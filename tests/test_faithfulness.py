"""Deletion / insertion faithfulness: identities of the curves, the masked rollout, the CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from dada_fixture import make_dada

from drivex.agents import make_learner
from drivex.attention.saliency import build_saliency_model, save_saliency_weights
from drivex.cli.main import main
from drivex.data.datasets import open_dataset
from drivex.data.preprocess import Letterbox
from drivex.errors import DrivexError
from drivex.explain.faithfulness import (
    Variant,
    _clip_frames,
    _keep_fn,
    check_fractions,
    faithfulness_curves,
    pixel_counts,
    pixel_ranks,
    rollout,
    select_clips,
)
from drivex.runs import learner_config_for, load_run, save_agent, save_recipe
from drivex.training.recipe import Recipe, SaliencySection

INPUT_HW = (96, 160)
VIDEO_WH = (64, 32)  # letterboxed into 160x80 with 8 rows of padding above and below
FRACTIONS = [0.0, 0.3, 1.0]


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _textured_video(path: Path, n_frames: int, seed: int) -> None:
    """Overwrite a fixture video with smooth random texture, so saliency maps are not flat."""
    rng = np.random.default_rng(seed)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, VIDEO_WH)
    for _ in range(n_frames):
        coarse = rng.integers(0, 256, (4, 8, 3), dtype=np.uint8)
        writer.write(cv2.resize(coarse, VIDEO_WH, interpolation=cv2.INTER_LINEAR))
    writer.release()


@pytest.fixture(scope="module")
def bench(tmp_path_factory) -> tuple[Path, Path]:
    """(dataset root, run folder): two textured test clips (one accident with a hazard box), a fresh agent."""
    tmp = tmp_path_factory.mktemp("faith")
    root = make_dada(tmp / "data", {"testing": ["1/001 1 0 19 12", "2/002 0 0 19 -1"], "validation": []},
                     n_frames=20, size_wh=VIDEO_WH)
    for k, video in enumerate(sorted((root / "testing" / "rgb_videos").rglob("*.avi"))):
        _textured_video(video, 20, seed=k)
    ann = root / "testing" / "annotations" / "1" / "001.json"
    ann.parent.mkdir(parents=True)
    ann.write_text(json.dumps({"hazard_boxes": [None if k < 5 else [20, 8, 40, 24] for k in range(20)]}))

    run = tmp / "run"
    run.mkdir()
    recipe = Recipe(saliency=SaliencySection(model="lite", input_shape=INPUT_HW))
    save_recipe(run / "recipe.yaml", recipe)
    torch.manual_seed(0)
    save_saliency_weights(build_saliency_model("lite", INPUT_HW), run / "saliency.pt")
    learner = make_learner("td3", learner_config_for(recipe, VIDEO_WH[::-1], INPUT_HW))
    save_agent(run / "agent_best.pt", learner, {"image_hw": list(VIDEO_WH[::-1]), "step_fps": 6.0})
    return root, run


@pytest.fixture(scope="module")
def result(bench):
    root, run = bench
    agent = load_run(run)
    clips = select_clips(open_dataset(root, "testing", interval=agent.recipe.env.interval), 8)
    return faithfulness_curves(agent, clips, FRACTIONS, seed=0)


def test_json_layout(result):
    obj = result.to_json()
    assert {"fractions", "deletion", "insertion", "area", "hazard_attention", "clips", "negatives"} <= set(obj)
    assert obj["fractions"] == FRACTIONS
    for kind in ("deletion", "insertion"):
        assert set(obj[kind]) == {"attention", "random"}
        assert all(len(v) == len(FRACTIONS) and all(math.isfinite(x) for x in v) for v in obj[kind].values())
    assert set(obj["area"]) == {"deletion_attention", "deletion_random", "insertion_attention", "insertion_random"}
    assert all(math.isfinite(v) for v in obj["area"].values())
    assert obj["n_clips"] == 1 and obj["negatives"]["n_clips"] == 1  # the accident clip alone makes the curves
    assert [c["clip_id"] for c in obj["clips"]] == ["1/001", "2/002"]  # accident clips first
    assert math.isfinite(obj["hazard_attention"])
    assert obj["clips"][1]["hazard_attention"] is None  # no annotation
    json.dumps(obj, allow_nan=False)
    curves = result.curves()
    assert curves.deletion.shape == curves.insertion.shape == (len(FRACTIONS),)
    assert set(curves.reference) == {"random order"}


def test_endpoints(result):
    for clip in result.clips:
        for ranking in ("attention", "random"):
            deletion, insertion = clip.scores["deletion"][ranking], clip.scores["insertion"][ranking]
            assert deletion[0] == pytest.approx(clip.score)  # nothing removed: the unmasked run
            assert insertion[-1] == pytest.approx(clip.score)
            assert deletion[-1] == pytest.approx(insertion[0])  # both fully masked
        assert clip.scores["deletion"]["attention"][-1] != clip.score  # masking reaches the agent
    area = result.area("deletion", "attention")
    assert area == pytest.approx(float(np.trapezoid(result.curve("deletion", "attention"), FRACTIONS)))


def test_masked_rollout_matches_unmasked_and_rows_are_independent(bench):
    root, run = bench
    agent = load_run(run)
    clip = next(iter(open_dataset(root, "testing")))
    lb = Letterbox(VIDEO_WH[1], VIDEO_WH[0], *INPUT_HW)
    frames = _clip_frames(clip, lb, torch.device("cpu"))
    base = rollout(agent, lb, frames, record_maps=True)
    assert base.scores.shape == (1, clip.num_steps) and base.fused.shape == (clip.num_steps, 12, 20)
    ones = torch.ones(2, 1, lb.new_h, lb.new_w)
    ones[1] = 0.0
    both = rollout(agent, lb, frames, lambda t: ones, batch=2)
    masked = rollout(agent, lb, frames, lambda t: ones[1:], batch=1)
    torch.testing.assert_close(both.scores[:1], base.scores, atol=1e-5, rtol=0)
    torch.testing.assert_close(both.scores[1:], masked.scores, atol=1e-5, rtol=0)


def test_pixel_ranks_cover_the_image_only_and_follow_the_map():
    lb = Letterbox(32, 64, *INPUT_HW)
    maps = torch.zeros(2, 12, 20)
    maps[0, 4:6, 8:10] = 1.0  # a hot spot; the rest ties and is ordered at random
    maps[1] = torch.rand(12, 20, generator=torch.Generator().manual_seed(1))
    ranks = pixel_ranks(maps, lb, torch.Generator().manual_seed(0))
    n = lb.new_h * lb.new_w
    assert ranks.shape == (2, n)
    for row in ranks:
        assert torch.equal(row.sort().values, torch.arange(n))
    keep = _keep_fn([Variant(0, 50, True), Variant(0, 50, False)], ranks[:, None], lb)(0)
    assert keep.shape == (2, 1, lb.new_h, lb.new_w)
    assert int(keep[0].sum()) == 50 and int(keep[1].sum()) == n - 50
    ys, xs = np.nonzero(keep[0, 0].numpy())
    hot_y, hot_x = (4 * 8 - lb.offset_y, 6 * 8 - lb.offset_y), (8 * 8, 10 * 8)
    assert hot_y[0] - 4 <= ys.min() and ys.max() < hot_y[1] + 4 and hot_x[0] - 4 <= xs.min() and xs.max() < hot_x[1] + 4
    assert list(pixel_counts(np.array([0, 0.5, 1]), 10)) == [0, 5, 10]


def test_bad_fractions_and_clips(bench):
    for bad in ([0.5], [0, 1.5], [0, 0.5, 0.5], [0.2, 0.1]):
        with pytest.raises(DrivexError):
            check_fractions(bad)
    root, run = bench
    agent = load_run(run)
    negatives = [c for c in open_dataset(root, "testing") if c.label == 0]
    with pytest.raises(DrivexError, match="no accident clip"):
        faithfulness_curves(agent, negatives, FRACTIONS)
    with pytest.raises(DrivexError, match="no clips"):
        faithfulness_curves(agent, [], FRACTIONS)


def test_cli_writes_json_and_figure(bench, tmp_path):
    root, run = bench
    out = tmp_path / "faith"
    proc = subprocess.run([sys.executable, "-m", "drivex.cli.main", "faithfulness", str(run), "--data", str(root),
                           "--clips", "1", "--fractions", "0,0.5,1", "--out", str(out), "--json"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    printed = json.loads(proc.stdout)
    assert printed == json.loads((out / "faithfulness.json").read_text())
    assert printed["fractions"] == [0.0, 0.5, 1.0] and len(printed["clips"]) == 1 and printed["negatives"] is None
    assert (out / "faithfulness.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("case", ["missing run", "no clips", "bad fractions"])
def test_cli_user_errors_exit_2_with_one_line(bench, tmp_path, capsys, case):
    root, run = bench
    args = {"missing run": [str(tmp_path / "nope"), "--data", str(root)],
            "no clips": [str(run), "--data", str(root), "--split", "validation"],
            "bad fractions": [str(run), "--data", str(root), "--fractions", "0,x"]}[case]
    with pytest.raises(SystemExit) as exit_info:
        main(["faithfulness", *args, "--out", str(tmp_path / "out")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("drivex: error:") and len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()
