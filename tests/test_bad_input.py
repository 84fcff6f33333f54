"""The bad-input suite: every command of the real CLI, run as a subprocess, on input that is wrong.

Each case must end with exit status 2, one line on stderr that names the file and the problem, no
traceback, and no output left behind (half-written or not). Odd but valid input (one-channel, 16-bit,
16x16 and 4K video) must be explained. Inputs are built here with OpenCV/numpy and stay tiny.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import torch
from bad_inputs import bad_videos, odd_videos, write_avi
from dada_fixture import make_dada

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "drivex" / "assets" / "default_run"
DRIVE_SAC = ROOT / "tests" / "fixtures" / "drive_compat" / "drive_sac_checkpoint.pt"
GOOD_LINES = ["1/001 1 0 29 20", "2/002 0 0 29 -1"]
#: Lines that mark a message as informational, not part of the error (none of the cases here prints one).
INFO = ("note:", "drivex: warning:")


def drivex(*args, timeout: float = 120, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, RERUN_ANALYTICS="0")
    return subprocess.run([sys.executable, "-m", "drivex.cli.main", *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=timeout, cwd=cwd)


def assert_refused(res: subprocess.CompletedProcess, *named: object, code: int = 2) -> str:
    """Exit ``code``, no traceback, one stderr line that contains each of ``named``; returns that line."""
    err = res.stderr.strip()
    assert res.returncode == code, f"exit {res.returncode}: {err[-1500:]}"
    assert "Traceback" not in err, err[-1500:]
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(INFO)]
    assert len(lines) == 1, err[-1500:]
    for name in named:
        assert str(name) in lines[0], f"{name!r} not in {lines[0]!r}"
    return lines[0]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ------------------------------------------------------------------------------------------- inputs ---


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("bad")


@pytest.fixture(scope="module")
def videos(work) -> dict[str, Path]:
    return bad_videos(work / "videos")


@pytest.fixture(scope="module")
def odd(work) -> dict[str, Path]:
    return odd_videos(work / "odd")


@pytest.fixture(scope="module")
def good_video(work) -> Path:
    return write_avi(work / "good.avi")


def good_dada(root: Path) -> Path:
    """A valid tiny DADA root with every split."""
    return make_dada(root, {s: GOOD_LINES for s in ("training", "validation", "testing")}, n_frames=30,
                     size_wh=(96, 40))


@pytest.fixture(scope="module")
def data(work) -> Path:
    return good_dada(work / "dada")


@pytest.fixture(scope="module")
def run(work) -> Path:
    """A copy of the bundled run (no training needed)."""
    out = work / "run"
    shutil.copytree(BUNDLED, out)
    return out


@pytest.fixture(scope="module")
def blocker(work) -> Path:
    """A regular file: any output path under it cannot be created (tests run as root, so no chmod)."""
    path = work / "a_file"
    path.write_text("not a folder\n")
    return path


def dada_with(root: Path, line: str) -> Path:
    """A DADA root whose every split holds ``line`` after the good ones."""
    return make_dada(root, {s: [*GOOD_LINES, line] for s in ("training", "validation", "testing")},
                     n_frames=30, size_wh=(96, 40))


def corrupt(src: Path, dst: Path, how: str) -> Path:
    """A copy of a weight file with its first floating tensor spoilt: 'nan', 'inf' or 'shape'."""
    state = torch.load(src, weights_only=True)
    tensors = state["learner"] if "learner" in state else state["model"]

    def first_float(d):
        for k, v in d.items():
            if isinstance(v, dict):
                found = first_float(v)
                if found:
                    return found
            elif isinstance(v, torch.Tensor) and v.is_floating_point() and v.ndim >= 1:
                return d, k
        return None

    holder, key = first_float(tensors)
    t = holder[key].clone()
    if how == "shape":
        holder[key] = t[..., :-1].contiguous()
    else:
        t.view(-1)[t.numel() // 2] = float("nan") if how == "nan" else float("inf")
        holder[key] = t
    dst.parent.mkdir(parents=True, exist_ok=True)
    torch.save(state, dst)
    return dst


def run_with(base: Path, dst: Path, agent: Path | None = None, saliency: Path | None = None) -> Path:
    shutil.copytree(base, dst)
    if agent is not None:
        shutil.copyfile(agent, dst / "agent_best.pt")
    if saliency is not None:
        shutil.copyfile(saliency, dst / "saliency.pt")
    return dst


# ------------------------------------------------------------------------------------------ cases ---
# Every invocation of the suite is listed here and started at once on a pool as wide as the machine
# (most of their time is Python and torch starting up); each test then checks its own result.

BAD_VIDEO_CASES = ["empty file", "text file named .mp4", "zero-frame video", "no frame-rate field"]
APP_VIDEO_CASES = ["text file named .mp4", "zero-frame video", "no frame-rate field"]
ODD_CASES = ["one-channel video", "16-bit video", "16x16 frames", "4K frames"]

BAD_LINES = {
    "too few fields": ("1/003 1 0 29", "malformed line"),
    "non-integers": ("1/003 1 0 twenty 20", "must be integers"),
    "start > end": ("1/003 1 29 0 20", "do not form a frame range"),
    "toa outside the clip": ("1/003 1 0 29 45", "outside the clip"),
}

#: Every command that reads a DADA root, with the arguments around it ({data}, {run}, {out} filled in).
DATA_COMMANDS = {
    "train": ["train", "--data", "{data}", "--out", "{out}", "--quiet"],
    "eval": ["eval", "{run}", "--data", "{data}", "--out", "{out}"],
    "compare": ["compare", "{run}", "{run}", "--data", "{data}", "--out", "{out}"],
    "faithfulness": ["faithfulness", "{run}", "--data", "{data}", "--out", "{out}"],
    "train-saliency": ["train-saliency", "{data}", "--out", "{out}"],
    "saliency-eval": ["saliency-eval", "{data}", "--weights", "{run}/saliency.pt"],
    "oracle": ["oracle", "{data}", "--out", "{out}/oracle.md", "--no-progress"],
}

NAN_ARRAYS = {
    "NaN pred_scores": ("pred_scores", (1, 3), np.nan, "pred_scores has 1 NaN"),
    "inf pred_scores": ("pred_scores", (0, 0), np.inf, "pred_scores has 1 NaN or infinite"),
    "NaN toas": ("toas", 2, np.nan, "toas has NaN"),
    "NaN gt_labels": ("gt_labels", 0, np.nan, "gt_labels must be"),
    "NaN pred_fixations": ("pred_fixations", (0, 1, 0), np.nan, "pred_fixations has NaN"),
}

BAD_RECIPES = {
    "unknown key": ("train:\n  epochs: 2\n  epoch_count: 3\n", "unknown key train.epoch_count"),
    "word for an integer": ("train:\n  epochs: two\n", "train.epochs: expected an integer"),
    "list for an integer": ("env:\n  batch_size: [3]\n", "env.batch_size: expected an integer"),
    "list for a section": ("train: [epochs, 2]\n", "train: expected a mapping"),
    "not YAML": ("train:\n  epochs: 2\n   bad: indent\n", "not valid YAML"),
    "not a mapping": ("- td3\n", "a recipe is a mapping"),
    "empty": ("# nothing yet\n", "the recipe is empty"),
}

MISSING_CASES = {
    "explain video": ["explain", "{missing}", "--rrd", "{out}/x.rrd"],
    "explain folder": ["explain", "{missing}", "--out", "{out}"],
    "explain --run": ["explain", "{video}", "--run", "{missing}", "--rrd", "{out}/x.rrd"],
    "app video": ["app", "{missing}"],
    "eval run": ["eval", "{missing}", "--data", "{data}"],
    "eval --data": ["eval", "{run}", "--data", "{missing}", "--out", "{out}"],
    "eval --results": ["eval", "--results", "{missing}", "--fps", "6"],
    "eval-saliency": ["eval-saliency", "--pred", "{missing}", "--gt", "{missing}"],
    "compare": ["compare", "{missing}", "--data", "{data}", "--out", "{out}"],
    "faithfulness": ["faithfulness", "{missing}", "--data", "{data}", "--out", "{out}"],
    "data info": ["data", "info", "{missing}"],
    "oracle": ["oracle", "{missing}"],
    "train --data": ["train", "--data", "{missing}", "--out", "{out}"],
    "train --config": ["train", "--config", "{missing}", "--data", "{data}", "--out", "{out}"],
    "train-saliency": ["train-saliency", "{missing}", "--out", "{out}"],
    "saliency-eval data": ["saliency-eval", "{missing}", "--weights", "{run}/saliency.pt"],
    "saliency-eval --weights": ["saliency-eval", "{data}", "--weights", "{missing}"],
    "import-drive": ["import-drive", "--sac", "{missing}", "--out", "{out}"],
    "bench env": ["bench", "env", "--data", "{missing}"],
}

OUTPUT_CASES = {
    "explain --rrd": ["explain", "{video}", "--rrd", "{bad}/x.rrd"],
    "explain --out": ["explain", "{video}", "--out", "{bad}"],
    "eval --out": ["eval", "--results", "{results}", "--fps", "6", "--out", "{bad}"],
    "eval RUN --out": ["eval", "{run}", "--data", "{data}", "--out", "{bad}"],
    "compare --out": ["compare", "{run}", "{run}", "--data", "{data}", "--out", "{bad}"],
    "faithfulness --out": ["faithfulness", "{run}", "--data", "{data}", "--out", "{bad}"],
    "synth": ["synth", "{bad}", "--clips", "6", "--quiet"],
    "demo": ["demo", "{bad}"],
    "oracle --out": ["oracle", "{data}", "--out", "{bad}/oracle.md"],
    "train --out": ["train", "--data", "{data}", "--out", "{bad}", "--quiet"],
    "train-saliency --out": ["train-saliency", "{data}", "--out", "{bad}"],
    "import-drive --out": ["import-drive", "--sac", str(DRIVE_SAC), "--out", "{bad}"],
}
IN_PROC = ("explain --rrd", "eval --out", "train --out")
"""One output per kind of command is enough in /proc."""
FOLDER_OUTPUTS = tuple(case for case, args in OUTPUT_CASES.items() if "{bad}" in args)
"""The outputs that are folders: an existing file given as one is refused too."""

WEIGHT_MESSAGES = {
    "NaN agent": ("agent_best.pt", "NaN or infinite"),
    "inf agent": ("agent_best.pt", "NaN or infinite"),
    "agent of another shape": ("agent_best.pt", "does not fit"),
    "saliency file as agent": ("agent_best.pt", "not a drivex agent checkpoint"),
    "text file as agent": ("agent_best.pt", "not a drivex agent checkpoint"),
    "NaN saliency": ("saliency.pt", "NaN or infinite"),
    "saliency of another shape": ("saliency.pt", "wrong shapes"),
    "agent file as saliency": ("saliency.pt", "not a saliency checkpoint"),
}

WEIGHT_COMMANDS = {
    "eval": ["eval", "{run}", "--data", "{data}", "--out", "{out}"],
    "compare": ["compare", "{run}", "--data", "{data}", "--out", "{out}"],
    "faithfulness": ["faithfulness", "{run}", "--data", "{data}", "--out", "{out}"],
    "app": ["app", "{video}", "--run", "{run}", "--port", "{port}"],
    "saliency-eval": ["saliency-eval", "{data}", "--weights", "{run}/saliency.pt"],
    "train": ["train", "--data", "{data}", "--out", "{out}", "--set", "saliency.weights={run}/saliency.pt"],
    "train-saliency": ["train-saliency", "{data}", "--out", "{out}", "--init", "{run}/saliency.pt"],
}


def fill(template: list[str], **values) -> list[str]:
    return [t.format(**{k: str(v) for k, v in values.items()}) for t in template]


def _results(path: Path, **spoil) -> Path:
    arrays = {"pred_scores": np.linspace(0, 1, 40).reshape(4, 10), "gt_labels": np.array([1, 0, 1, 0]),
              "toas": np.array([1.0, 1.5, 1.2, 1.5]),
              "pred_fixations": np.full((4, 10, 2), 5.0), "gt_fixations": np.full((4, 10, 2), 6.0)}
    for name, (index, value) in spoil.items():
        arrays[name] = arrays[name].astype(np.float64)
        arrays[name][index] = value
    np.savez(path, **arrays)
    return path


#: The invocations each test reads, from its parameters (so that `-k` starts only what it selects).
KEYS_OF_TEST = {
    "test_explain_refuses_a_bad_video": lambda p: [("explain bad video", p["case"])],
    "test_app_refuses_a_bad_video_before_serving": lambda p: [("app bad video", p["case"])],
    "test_dataset_with_a_bad_video_is_refused": lambda p: [("data info bad video", p["case"])],
    "test_explain_handles_odd_but_valid_video": lambda p: [("odd",)],
    "test_explain_one_small_video_as_before": lambda p: [("one small video",)],
    "test_explain_uses_the_good_frames_of_a_damaged_end": lambda p: [("damaged end",)],
    "test_explain_refuses_variable_frame_rate": lambda p: [("vfr",)],
    "test_data_info_names_the_bad_line": lambda p: [("data info bad line", p["case"])],
    "test_every_data_command_names_the_bad_line": lambda p: [("bad line", p["command"])],
    "test_short_coordinate_file_is_refused": lambda p: [("short coordinates",)],
    "test_eval_refuses_nan_in_arrays": lambda p: [("nan array", p["case"])],
    "test_eval_saliency_refuses_nan_maps": lambda p: [("nan maps",)],
    "test_train_refuses_a_bad_recipe_file": lambda p: [("recipe", p["case"])],
    "test_missing_path_is_named": lambda p: [("missing", p["case"])],
    "test_unwritable_output_is_refused_up_front": lambda p: [("output", p["case"], p["where"])],
    "test_explain_checks_the_weights": lambda p: [("weights", p["case"])],
    "test_every_weight_loading_command_refuses_nan": lambda p: [("nan weights", p["command"])],
    "test_debug_shows_the_traceback": lambda p: [("debug",)],
    "test_usage_errors_are_one_line": lambda p: [("usage",), ("no such command",)],
}


class Batch:
    """CLI invocations run concurrently; ``batch[key]`` waits for one and returns its CompletedProcess.

    Only the ``wanted`` keys are started (all of them when ``wanted`` is None).
    """

    def __init__(self, wanted: set[tuple] | None = None) -> None:
        self.pool = ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2))
        self.futures: dict[tuple, Future] = {}
        self.outputs: dict[tuple, Path] = {}
        self.wanted = wanted

    def submit(self, key: tuple, *args, out: Path | None = None, timeout: float = 150) -> None:
        if self.wanted is not None and key not in self.wanted:
            return
        self.futures[key] = self.pool.submit(drivex, *args, timeout=timeout)
        if out is not None:
            self.outputs[key] = out

    def __getitem__(self, key: tuple) -> subprocess.CompletedProcess:
        return self.futures[key].result()


@pytest.fixture(scope="module")
def spoilt(work, run) -> dict[str, Path]:
    """Run folders whose weights are wrong, by case name."""
    w = work / "weights"
    text = w / "text.pt"
    w.mkdir()
    text.write_text("not weights\n")
    agent, sal = run / "agent_best.pt", run / "saliency.pt"
    return {
        "NaN agent": run_with(run, w / "nan_agent", agent=corrupt(agent, w / "a_nan.pt", "nan")),
        "inf agent": run_with(run, w / "inf_agent", agent=corrupt(agent, w / "a_inf.pt", "inf")),
        "agent of another shape": run_with(run, w / "shape_agent", agent=corrupt(agent, w / "a_shape.pt", "shape")),
        "saliency file as agent": run_with(run, w / "kind_agent", agent=sal),
        "text file as agent": run_with(run, w / "text_agent", agent=text),
        "NaN saliency": run_with(run, w / "nan_sal", saliency=corrupt(sal, w / "s_nan.pt", "nan")),
        "saliency of another shape": run_with(run, w / "shape_sal", saliency=corrupt(sal, w / "s_shape.pt", "shape")),
        "agent file as saliency": run_with(run, w / "kind_sal", saliency=agent),
    }


@pytest.fixture(scope="module")
def ran(request, work, videos, odd, good_video, data, run, blocker, spoilt) -> Batch:
    wanted = set()
    for item in request.session.items:
        if item.module is request.module and item.originalname in KEYS_OF_TEST:
            params = item.callspec.params if hasattr(item, "callspec") else {}
            wanted.update(KEYS_OF_TEST[item.originalname](params))
    b = Batch(wanted)
    for case in BAD_VIDEO_CASES:
        b.submit(("explain bad video", case), "explain", videos[case], "--rrd", work / f"explain-{case}.rrd",
                 out=work / f"explain-{case}.rrd")
    b.submit(("damaged end",), "explain", videos["truncated video"], "--rrd", work / "damaged.rrd", "--json")
    for case in APP_VIDEO_CASES:
        b.submit(("app bad video", case), "app", videos[case], "--port", free_port(), timeout=60)
    for case in APP_VIDEO_CASES:
        root = make_dada(work / f"dada-{case}", {"testing": GOOD_LINES}, n_frames=30, size_wh=(96, 40))
        shutil.copyfile(videos[case], root / "testing" / "rgb_videos" / "1" / "001.avi")
        b.submit(("data info bad video", case), "data", "info", root)
    odd_out = work / "odd-explained"
    b.submit(("odd",), "explain", *(odd[c] for c in ODD_CASES), "--out", odd_out, "--json", "--quiet", out=odd_out)
    b.submit(("one small video",), "explain", odd["16x16 frames"], "--rrd", work / "tiny.rrd", "--json")
    b.submit(("vfr",), "explain", odd["variable frame rate"], "--rrd", work / "vfr.rrd", out=work / "vfr.rrd")

    lines = {case: dada_with(work / f"lines-{i}", line) for i, (case, (line, _)) in enumerate(BAD_LINES.items())}
    for case, root in lines.items():
        b.submit(("data info bad line", case), "data", "info", root)
    for command, template in DATA_COMMANDS.items():
        out = work / f"out-lines-{command}"
        b.submit(("bad line", command), *fill(template, data=lines["start > end"], run=run, out=out), out=out)
    short = make_dada(work / "short-coords", {"testing": GOOD_LINES}, n_frames=30, size_wh=(96, 40))
    coords = short / "testing" / "coordinate" / "1" / "001_coordinate.txt"
    coords.write_text("".join(coords.read_text().splitlines(keepends=True)[:12]))
    b.submit(("short coordinates",), "data", "info", short)

    for case, (name, index, value, _) in NAN_ARRAYS.items():
        path = _results(work / f"results-{name}-{value}.npz", **{name: (index, value)})
        out = work / f"eval-{name}-{value}"
        b.submit(("nan array", case), "eval", "--results", path, "--fps", 6, "--out", out, out=out)
    pred, gt = work / "pred.npz", work / "gt.npz"
    maps = np.random.default_rng(0).random((3, 8, 8))
    np.savez(gt, maps=maps)
    maps[1, 2, 2] = np.nan
    np.savez(pred, maps=maps)
    b.submit(("nan maps",), "eval-saliency", "--pred", pred, "--gt", gt)

    for i, (case, (text, _)) in enumerate(BAD_RECIPES.items()):
        recipe = work / f"recipe-{i}.yaml"
        recipe.write_text(text)
        out = work / f"run-recipe-{i}"
        b.submit(("recipe", case), "train", "--config", recipe, "--data", data, "--out", out, out=out)

    missing = work / "no_such_thing"
    for case, template in MISSING_CASES.items():
        out = work / f"out-missing-{case.replace(' ', '_')}"
        args = fill(template, missing=missing, out=out, data=data, run=run, video=good_video)
        b.submit(("missing", case), *args, out=out, timeout=60)

    results = _results(work / "results-good.npz")
    for case, template in OUTPUT_CASES.items():
        for where in ("under a file", "in /proc", "a file"):
            if (where == "in /proc" and case not in IN_PROC) or (where == "a file" and case not in FOLDER_OUTPUTS):
                continue
            bad = {"under a file": blocker / "out", "a file": blocker}.get(where, Path("/proc/drivex-test-out"))
            args = fill(template, bad=bad, video=good_video, results=results, run=run, data=data)
            b.submit(("output", case, where), *args, timeout=90)

    for case in WEIGHT_MESSAGES:
        out = work / f"w-{case}.rrd"
        b.submit(("weights", case), "explain", good_video, "--run", spoilt[case], "--rrd", out, out=out)
    for command, template in WEIGHT_COMMANDS.items():
        case = "NaN saliency" if command in ("saliency-eval", "train", "train-saliency") else "NaN agent"
        out = work / f"w-out-{command}"
        args = fill(template, run=spoilt[case], data=data, out=out, video=good_video, port=free_port())
        b.submit(("nan weights", command), *args, out=out, timeout=90)

    b.submit(("debug",), "explain", videos["text file named .mp4"], "--rrd", work / "d.rrd", "--debug")
    b.submit(("usage",), "explain", good_video, "--threshold", "2")
    b.submit(("no such command",), "no-such-command")
    yield b
    b.pool.shutdown(wait=True, cancel_futures=True)


def _without_domain_warning(stderr: str) -> list[str]:
    """stderr's lines but the one that says a clip is far outside the model's training (see domain shift)."""
    return [ln for ln in stderr.strip().splitlines() if "far outside what the model was trained on" not in ln]


def refused(ran: Batch, key: tuple, *named: object) -> str:
    """:func:`assert_refused` on ``key``'s result, and nothing left at its output."""
    line = assert_refused(ran[key], *named)
    out = ran.outputs.get(key)
    assert out is None or not out.exists(), f"{out} was left behind"
    if out is not None:
        assert not list(out.parent.glob(f".{out.name}*")), "a temporary file was left behind"
    return line


# ------------------------------------------------------------------------------------------ videos ---

@pytest.mark.parametrize("case", BAD_VIDEO_CASES)
def test_explain_refuses_a_bad_video(ran, videos, case):
    refused(ran, ("explain bad video", case), videos[case].name)


def test_explain_uses_the_good_frames_of_a_damaged_end(ran, videos):
    """A dashcam that lost power (as in a crash) leaves a file whose end does not decode: explain is not
    refused but uses the frames before the damage, with one warning that says how many decoded."""
    res = ran[("damaged end",)]
    assert res.returncode == 0, res.stderr
    lines = _without_domain_warning(res.stderr)
    assert len(lines) == 1 and lines[0].startswith("drivex: warning:") and "cut.avi" in lines[0]
    assert "of the 20 frames" in lines[0]
    assert json.loads(res.stdout)["steps"] >= 1


@pytest.mark.parametrize("case", APP_VIDEO_CASES)
def test_app_refuses_a_bad_video_before_serving(ran, videos, case):
    refused(ran, ("app bad video", case), videos[case].name)


@pytest.mark.parametrize("case", APP_VIDEO_CASES)
def test_dataset_with_a_bad_video_is_refused(ran, case):
    refused(ran, ("data info bad video", case), "001.avi")


def test_explain_handles_odd_but_valid_video(ran, odd):
    """One-channel, 16-bit, 16x16 and 4K video are explained (all in one bulk call: the model loads once)."""
    res = ran[("odd",)]
    assert res.returncode == 0, res.stderr[-1500:]
    out = ran.outputs[("odd",)]
    rows = {Path(r["video"]).name: r for r in json.loads(res.stdout)["clips"]}
    for case in ODD_CASES:
        row = rows[odd[case].name]
        assert row["status"] == "ok" and row["steps"] > 0 and 0.0 <= row["max_score"] <= 1.0, (case, row)
        assert (out / row["recording"]).stat().st_size > 0 and (out / row["thumbnail"]).stat().st_size > 0


def test_explain_one_small_video_as_before(ran, work):
    res = ran[("one small video",)]
    assert res.returncode == 0, res.stderr[-1500:]
    summary = json.loads(res.stdout)
    assert summary["steps"] == 8 and summary["rrd"] == str(work / "tiny.rrd") and (work / "tiny.rrd").stat().st_size
    # nothing on stderr but, perhaps, the domain-shift warning (the clip's shift is in the summary), and that a
    # square frame cut to the training shape keeps under half of it
    others = _without_domain_warning(res.stderr)
    assert "Traceback" not in res.stderr and len(others) == 1 and "keeps only its middle 16x7" in others[0]
    assert isinstance(summary["domain_shift"], float) and summary["domain_shift"] > 0


def test_explain_refuses_variable_frame_rate(ran, odd):
    line = refused(ran, ("vfr",), odd["variable frame rate"].name, "variable frame rate")
    assert "constant" in line


# ------------------------------------------------------------------------------------- DADA lines ---

@pytest.mark.parametrize("case", list(BAD_LINES))
def test_data_info_names_the_bad_line(ran, work, case):
    i = list(BAD_LINES).index(case)
    refused(ran, ("data info bad line", case), work / f"lines-{i}" / "training" / "training.txt:3", BAD_LINES[case][1])


@pytest.mark.parametrize("command", list(DATA_COMMANDS))
def test_every_data_command_names_the_bad_line(ran, work, command):
    i = list(BAD_LINES).index("start > end")
    phase = work / f"lines-{i}" / ("training" if command in ("train", "train-saliency") else "testing")
    assert "frame range" in refused(ran, ("bad line", command), phase)


def test_short_coordinate_file_is_refused(ran, work):
    coords = work / "short-coords" / "testing" / "coordinate" / "1" / "001_coordinate.txt"
    refused(ran, ("short coordinates",), coords, "12 fixation lines", "30 frames")


# ------------------------------------------------------------------------------------ eval arrays ---

@pytest.mark.parametrize("case", list(NAN_ARRAYS))
def test_eval_refuses_nan_in_arrays(ran, case):
    name, _, value, message = NAN_ARRAYS[case]
    refused(ran, ("nan array", case), f"results-{name}-{value}.npz", message)


def test_eval_saliency_refuses_nan_maps(ran):
    refused(ran, ("nan maps",), "pred.npz", "NaN")


# ---------------------------------------------------------------------------------------- recipes ---

@pytest.mark.parametrize("case", list(BAD_RECIPES))
def test_train_refuses_a_bad_recipe_file(ran, case):
    i = list(BAD_RECIPES).index(case)
    refused(ran, ("recipe", case), f"recipe-{i}.yaml", BAD_RECIPES[case][1])


# ---------------------------------------------------------------------------------- missing paths ---

@pytest.mark.parametrize("case", list(MISSING_CASES))
def test_missing_path_is_named(ran, work, case):
    refused(ran, ("missing", case), work / "no_such_thing")


# ------------------------------------------------------------------------------ unwritable output ---

@pytest.mark.parametrize("case, where", [(c, w) for c in OUTPUT_CASES for w in ("under a file", "in /proc", "a file")
                                         if w == "under a file" or (w == "in /proc" and c in IN_PROC)
                                         or (w == "a file" and c in FOLDER_OUTPUTS)])
def test_unwritable_output_is_refused_up_front(ran, blocker, case, where):
    refused(ran, ("output", case, where), "/proc" if where == "in /proc" else blocker)
    assert blocker.read_text() == "not a folder\n"


# ---------------------------------------------------------------------------------------- weights ---

@pytest.mark.parametrize("case", list(WEIGHT_MESSAGES))
def test_explain_checks_the_weights(ran, case):
    refused(ran, ("weights", case), *WEIGHT_MESSAGES[case])


@pytest.mark.parametrize("command", list(WEIGHT_COMMANDS))
def test_every_weight_loading_command_refuses_nan(ran, command):
    case = "NaN saliency" if command in ("saliency-eval", "train", "train-saliency") else "NaN agent"
    refused(ran, ("nan weights", command), *WEIGHT_MESSAGES[case])


# ------------------------------------------------------------------------------------ exit status ---

def test_debug_shows_the_traceback(ran):
    res = ran[("debug",)]
    assert res.returncode == 2 and "Traceback" in res.stderr and "VideoError" in res.stderr
    assert res.stderr.strip().splitlines()[-1].startswith("drivex: error:")


def test_usage_errors_are_one_line(ran):
    line = assert_refused(ran[("usage",)])
    assert line.startswith("drivex explain: error:") and "--help" in line
    assert_refused(ran[("no such command",)], "no-such-command")


def test_an_internal_error_is_one_line_with_exit_1(monkeypatch, capsys):
    """A bug (not the input) gives exit status 1 and one line pointing at --debug."""
    from drivex.cli import main as entry

    def broken(*_args, **_kwargs):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(entry.cli, "main", broken)
    with pytest.raises(SystemExit) as exit_info:
        entry.main(["data", "info", "x"])
    err = capsys.readouterr().err.strip()
    assert exit_info.value.code == 1 and len(err.splitlines()) == 1
    assert err.startswith("drivex: internal error: ZeroDivisionError") and "--debug" in err
