"""``drivex bench all``: every speed and memory figure of drivex measured in one run, with the machine.

Sections (each a dict in the JSON; the text table lists them with their targets):
  explain_lite     whole `drivex explain` processes with the bundled lite model: steps/s and real-time
                   factor (video seconds / process seconds) at the default interval and at interval 1,
                   and the process age at the first decoded frame (start-up)
  explain_mlnet    `drivex explain` with a DRIVE-format run (MLNet 480x640, SAC), fp32 and bf16:
                   seconds per step, start-up included, and the bf16 speed-up
  explain_memory   peak RSS of `drivex explain` on a short video and on one 10x longer
  explain_ensemble `drivex explain` of a 3-member ensemble, its members sharing one G (its bottom-up pass
                   shared) and with distinct Gs, each over one run's time (decode and flow shared in both)
  env              ms per environment step with the bottom-up cache off, cold and warm
  updates          TD3 and SAC update ms on the same networks and batch, interleaved
  replay           replay memory per million transitions (fp32 and fp16 states)
  synth            frames per second of the synthetic benchmark generator

Every explain figure is a separate process (``python -m drivex.cli.main explain``), so imports and
loading count as a user sees them. On a shared machine absolute figures move with the load; ratios
are measured within one run, and the load average is recorded beside them.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from drivex.errors import DrivexError

DADA_SIZE = (792, 330)
"""(width, height) of DADA-2000-small's videos, at 30 fps."""


def hardware() -> dict:
    """CPU, cores, torch threads, bf16 support, GPU, load and library versions."""
    import cv2
    import numpy as np
    import torch

    import drivex
    from drivex.precision import cpu_bf16_native, resolve_precision

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu, "cores": os.cpu_count(), "torch_threads": torch.get_num_threads(),
        "cpu_bf16_native": cpu_bf16_native(), "auto_precision_cpu": resolve_precision("auto", "cpu"),
        "gpu": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
        "load_average_1m": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "versions": {"python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__,
                     "opencv": cv2.__version__, "drivex": drivex.__version__},
    }


def moving_video(path: Path, seconds: float, fps: int = 30, size: tuple[int, int] = DADA_SIZE) -> Path:
    """A road-like MJPG video (sky, road, a moving box) of ``seconds`` at ``size``."""
    import cv2
    import numpy as np

    w, h = size
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    base = np.zeros((h, w, 3), np.uint8)
    base[: h // 2] = (200, 160, 120)
    base[h // 2:] = (80, 80, 80)
    for k in range(int(round(seconds * fps))):
        frame = base.copy()
        x = int((k * 7) % w)
        cv2.rectangle(frame, (x, h // 2), (x + 60, h // 2 + 40), (30, 30, 200), -1)
        writer.write(frame)
    writer.release()
    return path


def run_explain(video: Path, out_dir: Path, extra: list[str] = ()) -> dict:
    """One `drivex explain VIDEO --json` process: its summary, wall seconds and peak RSS (MiB)."""
    rrd = out_dir / f"{video.stem}.rrd"
    cmd = [sys.executable, "-m", "drivex.cli.main", "explain", str(video), "--rrd", str(rrd), "--json", *extra]
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=dict(os.environ, RERUN_ANALYTICS="0"))
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    cpu = usage.ru_utime + usage.ru_stime
    out, err = proc.stdout.read().decode(), proc.stderr.read().decode()
    proc.stdout.close()
    proc.stderr.close()
    if os.waitstatus_to_exitcode(status) != 0:
        last = err.strip().splitlines()[-1] if err.strip() else "no message"
        raise DrivexError(f"bench: `drivex explain {video.name} {' '.join(extra)}` failed: {last}")
    summary = json.loads(out)
    return {"steps": summary["steps"], "wall_s": wall, "cpu_s": cpu, "first_frame_s": summary.get("first_frame_s"),
            "max_rss_mb": usage.ru_maxrss / 1024, "rrd_mb": rrd.stat().st_size / 1e6}


def _explain_row(r: dict, video_s: float) -> dict:
    return {**r, "video_s": video_s, "steps_per_s": r["steps"] / r["wall_s"], "realtime_factor": video_s / r["wall_s"],
            "s_per_step": r["wall_s"] / r["steps"]}


def bench_explain_lite(tmp: Path, quick: bool) -> dict:
    """Bundled lite model, whole process: default interval (6 steps/s) and every frame."""
    seconds = 10.0 if quick else 20.0
    video = moving_video(tmp / f"lite_{seconds:g}s.avi", seconds)
    default = _explain_row(run_explain(video, tmp), seconds)
    every = _explain_row(run_explain(video, tmp, ["--interval", "1"]), seconds)
    return {"video_s": seconds, "default_interval": default, "interval_1": every}


def run_with_nudged_g(src: Path, out: Path, seed: int = 0) -> Path:
    """A copy of the run ``src`` whose G's weights are nudged (seeded): the same work per step, another G."""
    import shutil

    import torch

    from drivex.attention.saliency.weights import load_saliency_weights, read_saliency_meta, save_saliency_weights
    from drivex.runs import SALIENCY, load_run

    shutil.copytree(src, out)
    g = load_run(src).observer.model.float()
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for w in g.parameters():
            w.add_(torch.randn(w.shape, generator=gen) * 1e-4)
    meta = read_saliency_meta(src / SALIENCY)
    save_saliency_weights(g, out / SALIENCY, {k: v for k, v in meta.items() if k not in ("name", "input_shape",
                                                                                           "fingerprint")})
    load_saliency_weights(g, out / SALIENCY)  # the copy loads as a G file
    return out


def bench_explain_ensemble(tmp: Path, quick: bool, members: int = 3) -> dict:
    """`drivex explain` of an ensemble of the bundled run with itself (one G: its bottom-up pass is shared,
    as are the decode and the flow) and of copies with nudged Gs (a bottom-up pass each), against the run
    alone; whole processes on one video, so the ratios are the cost of the members."""
    from drivex.explain.runner import BUNDLED_RUN

    seconds = 5.0 if quick else 10.0
    video = moving_video(tmp / f"ensemble_{seconds:g}s.avi", seconds)
    others = [run_with_nudged_g(BUNDLED_RUN, tmp / f"other_g{k}", seed=k) for k in range(1, members)]
    alone = _explain_row(run_explain(video, tmp), seconds)
    same = _explain_row(run_explain(video, tmp, [a for _ in range(members) for a in ("--run", str(BUNDLED_RUN))]),
                        seconds)
    distinct = _explain_row(run_explain(video, tmp, ["--run", str(BUNDLED_RUN),
                                                     *[a for o in others for a in ("--run", str(o))]]), seconds)
    return {"video_s": seconds, "members": members, "alone": alone, "same_g": same, "distinct_g": distinct,
            "same_g_over_alone": same["wall_s"] / alone["wall_s"],
            "distinct_g_over_alone": distinct["wall_s"] / alone["wall_s"]}


def drive_format_run(out: Path, seed: int = 0) -> Path:
    """A run shaped like `drivex import-drive` output (MLNet 480x640, DRIVE's SAC), seeded random weights."""
    import dataclasses

    import torch

    from drivex.agents import SAC
    from drivex.attention.saliency import build_saliency_model, save_saliency_weights
    from drivex.drive_import import DRIVE_IMAGE_SHAPE, DRIVE_INPUT_SHAPE, DRIVE_STEP_FPS
    from drivex.runs import BEST, SALIENCY, learner_config_for, save_agent, save_recipe
    from drivex.training.recipe import EnvSection, Recipe, SaliencySection

    torch.manual_seed(seed)
    recipe = dataclasses.replace(Recipe(), learner="sac", env=EnvSection(batch_size=5, interval=5),
                                 saliency=SaliencySection(model="mlnet", input_shape=DRIVE_INPUT_SHAPE,
                                                          pretrain_epochs=0))
    out.mkdir(parents=True, exist_ok=True)
    save_recipe(out / "recipe.yaml", recipe)
    save_saliency_weights(build_saliency_model("mlnet", DRIVE_INPUT_SHAPE), out / SALIENCY)
    learner = SAC(learner_config_for(recipe, DRIVE_IMAGE_SHAPE, DRIVE_INPUT_SHAPE))
    save_agent(out / BEST, learner, {"epoch": 0, "image_hw": list(DRIVE_IMAGE_SHAPE), "learner": "sac",
                                     "step_fps": DRIVE_STEP_FPS, "val": {}})
    return out


def bench_explain_mlnet(tmp: Path, quick: bool) -> dict:
    """DRIVE's model at DRIVE's input, fp32 against bf16 (when the CPU has it), whole process."""
    from drivex.precision import resolve_precision

    run = drive_format_run(tmp / "drive_run")
    seconds = 2.0 if quick else 5.0
    video = moving_video(tmp / f"mlnet_{seconds:g}s.avi", seconds)
    rows = {"fp32": _explain_row(run_explain(video, tmp, ["--run", str(run), "--precision", "fp32"]), seconds)}
    reduced = resolve_precision("auto", "cpu")
    if reduced != "fp32":
        rows[reduced] = _explain_row(run_explain(video, tmp, ["--run", str(run), "--precision", reduced]), seconds)
        rows["speedup"] = rows["fp32"]["s_per_step"] / rows[reduced]["s_per_step"]
    return {"video_s": seconds, "input_shape": [480, 640], **rows}


def bench_explain_memory(tmp: Path, quick: bool) -> dict:
    """Peak RSS of explain on a short video and on one 10x longer (default interval)."""
    short = 5.0 if quick else 10.0
    rows = []
    for seconds in (short, 10 * short):
        r = run_explain(moving_video(tmp / f"mem_{seconds:g}s.avi", seconds), tmp)
        rows.append({"video_s": seconds, **r})
    return {"short": rows[0], "long": rows[1], "rss_ratio": rows[1]["max_rss_mb"] / rows[0]["max_rss_mb"]}


def bench_env_steps(tmp: Path, quick: bool) -> dict:
    """The env bench (lite) on a small synthetic benchmark made here."""
    from drivex.env.bench import bench_env
    from drivex.synth import SynthConfig, generate

    data = tmp / "env_bench"
    generate(data, SynthConfig(clips=14, seed=0, seconds=3.0 if quick else 5.0), progress=False)
    return bench_env(data, model="lite", n_batches=1 if quick else 2, repeats=1 if quick else 3)


def bench_updates(quick: bool, batch_size: int = 64, seed: int = 0, rounds: tuple[int, int] | None = None) -> dict:
    """ms per update of TD3 and SAC (default configs: the same networks) on one filled replay, interleaved."""
    import torch

    from drivex.agents import ReplayBuffer, Transition, make_learner

    n = 2000
    g = torch.Generator().manual_seed(seed)
    buffer = ReplayBuffer(n, seed=seed)

    def rand(*shape: int) -> torch.Tensor:
        return torch.rand(*shape, generator=g) * 2 - 1

    buffer.add(Transition(state=rand(n, 128), action=rand(n, 3), reward=rand(n), next_state=rand(n, 128),
                          done=(torch.rand(n, generator=g) < 0.05).float(), lstm_h=rand(n, 64), lstm_c=rand(n, 64),
                          next_lstm_h=rand(n, 64), next_lstm_c=rand(n, 64), time_s=torch.rand(n, generator=g) * 5,
                          toa_s=torch.rand(n, generator=g) * 5, is_accident=(torch.rand(n, generator=g) < 0.5).float(),
                          next_fixation_xy=torch.rand(n, 2, generator=g), committed_s=torch.zeros(n)))
    learners = {name: make_learner(name) for name in ("td3", "sac")}
    rounds, per_round = rounds or ((5, 20) if quick else (10, 50))
    times: dict[str, list[float]] = {name: [] for name in learners}
    for learner in learners.values():  # warm-up
        for _ in range(4):
            learner.update(buffer.sample(batch_size))
    for _ in range(rounds):
        for name, learner in learners.items():
            batches = [buffer.sample(batch_size) for _ in range(per_round)]
            start = time.perf_counter()
            for batch in batches:
                learner.update(batch)
            times[name].append(1000.0 * (time.perf_counter() - start) / per_round)
    med = {name: sorted(v)[len(v) // 2] for name, v in times.items()}
    return {"batch_size": batch_size, "td3_ms": med["td3"], "sac_ms": med["sac"],
            "td3_over_sac": med["td3"] / med["sac"]}


def _replay_fill(capacity: int, fp16: bool) -> dict:
    """Fill a fresh replay of ``capacity`` rows in this process: RSS growth and tensor storage, MiB."""
    import torch

    from drivex.agents import ReplayBuffer, Transition
    from drivex.agents.buffer import field_shapes

    before = _rss_mb()
    buffer = ReplayBuffer(capacity, states_fp16=fp16)
    chunk = min(capacity, 5_000)  # small, so the temporary rows barely add to the RSS
    for _ in range(0, capacity, chunk):
        buffer.add(Transition(**{name: torch.ones((chunk, *shape)) for name, shape in field_shapes().items()}))
    storage = sum(t.element_size() * t.numel() for t in buffer.storage.values())
    return {"rss_mb": _rss_mb() - before, "storage_mb": storage / (1 << 20)}


def bench_replay(capacity: int = 200_000) -> dict:
    """Replay memory per million transitions, fp32 and fp16 states: the storage of its tensors, and the
    RSS that filling ``capacity`` rows adds to a fresh process (so no freed pages are reused)."""
    out = {}
    for fp16 in (False, True):
        code = (f"import json; from drivex.bench_all import _replay_fill; "
                f"print(json.dumps(_replay_fill({capacity}, {fp16})))")
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        if proc.returncode != 0:
            raise DrivexError(f"bench: replay fill failed: {proc.stderr.strip()[-300:]}")
        r = json.loads(proc.stdout)
        out["fp16_states" if fp16 else "fp32_states"] = {
            "rss_mb_per_million": r["rss_mb"] * 1e6 / capacity,
            "storage_mb_per_million": r["storage_mb"] * 1e6 / capacity}
    return out


def _rss_mb() -> float:
    """Current resident memory of this process, MiB (Linux; 0 elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / (1 << 20)
    except OSError:
        return 0.0


def bench_synth_fps(quick: bool) -> dict:
    from drivex.synth.bench import bench_synth

    return bench_synth(seconds=5.0 if quick else 20.0, verbose=False)


SECTIONS: dict[str, Callable[..., dict]] = {
    "explain_lite": lambda tmp, quick: bench_explain_lite(tmp, quick),
    "explain_mlnet": lambda tmp, quick: bench_explain_mlnet(tmp, quick),
    "explain_memory": lambda tmp, quick: bench_explain_memory(tmp, quick),
    "explain_ensemble": lambda tmp, quick: bench_explain_ensemble(tmp, quick),
    "env": lambda tmp, quick: bench_env_steps(tmp, quick),
    "updates": lambda tmp, quick: bench_updates(quick),
    "replay": lambda tmp, quick: bench_replay(100_000 if quick else 200_000),
    "synth": lambda tmp, quick: bench_synth_fps(quick),
}


def bench_all(quick: bool = False, sections: tuple[str, ...] = tuple(SECTIONS),
              log: Callable[[str], None] | None = None, threads: int | None = None) -> dict:
    """Every section's figures, the hardware before and the load after, and the seconds each took.

    ``threads`` sets torch's intra-op threads here and in every explain process (OMP_NUM_THREADS). On a
    machine shared with other jobs, fewer threads than cores avoids OpenMP threads spinning at barriers
    while their partner is descheduled, which on 2 busy cores made explain 5x slower at 2 threads than at 1.
    """
    if threads:
        import torch

        torch.set_num_threads(threads)
        os.environ["OMP_NUM_THREADS"] = str(threads)
    result: dict = {"quick": quick, "hardware": hardware(), "seconds": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for name in sections:
            if log is not None:
                log(f"bench: {name} ...")
            start = time.perf_counter()
            result[name] = SECTIONS[name](Path(tmp), quick)
            result["seconds"][name] = round(time.perf_counter() - start, 1)
    result["load_average_1m_after"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return result


def _f(x: float | None, fmt: str = ".2f") -> str:
    return "n/a" if x is None else format(x, fmt)


def format_table(r: dict) -> str:
    """A Markdown table of every figure with the issue's targets beside."""
    hw = r["hardware"]
    rows = [("figure", "measured", "target")]
    if "explain_lite" in r:
        lite = r["explain_lite"]
        d, e = lite["default_interval"], lite["interval_1"]
        rows += [
            (f"lite explain, {lite['video_s']:g} s video, default interval: real-time factor (steps/s)",
             f"{_f(d['realtime_factor'])}x ({_f(d['steps_per_s'], '.1f')})", ">= 4x"),
            ("lite explain, interval 1: real-time factor (steps/s)",
             f"{_f(e['realtime_factor'])}x ({_f(e['steps_per_s'], '.1f')})", ">= 1x"),
            ("explain start-up: process age at the first decoded frame", f"{_f(d['first_frame_s'])} s", "<= 1.5 s"),
        ]
    if "explain_mlnet" in r:
        m = r["explain_mlnet"]
        rows.append((f"mlnet 480x640 explain fp32, s/step incl. start-up ({m['video_s']:g} s video)",
                     _f(m["fp32"]["s_per_step"]), ""))
        for key in ("bf16", "fp16"):
            if key in m:
                rows.append((f"mlnet 480x640 explain {key}, s/step incl. start-up", _f(m[key]["s_per_step"]),
                             "<= 0.8 s"))
                rows.append((f"mlnet {key} speed-up over fp32 (whole process)", f"{_f(m['speedup'])}x", ""))
    if "env" in r:
        v = r["env"]
        rows += [("env step ms, bottom-up cache off / cold / warm (lite)",
                  f"{_f(v['ms_per_step_uncached'], '.1f')} / {_f(v['ms_per_step_cold_cache'], '.1f')} / "
                  f"{_f(v['ms_per_step_warm_cache'], '.1f')}", ""),
                 ("env step warm / uncached", _f(v["warm_over_uncached"]), "<= 0.55")]
    if "updates" in r:
        u = r["updates"]
        rows += [(f"update ms, TD3 / SAC (batch {u['batch_size']})", f"{_f(u['td3_ms'])} / {_f(u['sac_ms'])}", ""),
                 ("TD3 update / SAC update", _f(u["td3_over_sac"]), "<= 0.6")]
    if "replay" in r:
        p = r["replay"]
        rows.append(("replay MiB per million transitions, fp32 / fp16 states: RSS growth (tensor storage)",
                     f"{_f(p['fp32_states']['rss_mb_per_million'], '.0f')} / "
                     f"{_f(p['fp16_states']['rss_mb_per_million'], '.0f')} "
                     f"({_f(p['fp32_states']['storage_mb_per_million'], '.0f')} / "
                     f"{_f(p['fp16_states']['storage_mb_per_million'], '.0f')})", ""))
    if "explain_memory" in r:
        mem = r["explain_memory"]
        rows += [(f"explain peak RSS MiB, {mem['short']['video_s']:g} s / {mem['long']['video_s']:g} s video",
                  f"{_f(mem['short']['max_rss_mb'], '.0f')} / {_f(mem['long']['max_rss_mb'], '.0f')}", ""),
                 ("explain peak RSS, 10x longer / short", _f(mem["rss_ratio"]), "<= 1.1")]
    if "explain_ensemble" in r:
        e = r["explain_ensemble"]
        rows += [(f"explain of {e['members']} members, one G / distinct Gs, over one run ({e['video_s']:g} s video, "
                  "whole process)", f"{_f(e['same_g_over_alone'])}x / {_f(e['distinct_g_over_alone'])}x", "")]
    if "synth" in r:
        s = r["synth"]
        rows.append((f"synth frames/s ({s['size']}), wall / per core", f"{s['fps_wall']} / {s['fps_cpu']}", ""))
    head = (f"{hw['cpu']}, {hw['cores']} cores, torch threads {hw['torch_threads']}, bf16 native "
            f"{hw['cpu_bf16_native']}, GPU {hw['gpu'] or 'none'}; load average {_f(hw['load_average_1m'])} before, "
            f"{_f(r.get('load_average_1m_after'))} after; " + ", ".join(f"{k} {v}" for k, v in hw["versions"].items())
            + ("; --quick" if r.get("quick") else ""))
    lines = [head, "", f"| {' | '.join(rows[0])} |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows[1:]]
    return "\n".join(lines)
