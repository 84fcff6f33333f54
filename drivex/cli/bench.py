"""``drivex bench``: benchmarks that print measured figures (never pass/fail tests)."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import click

from drivex.cli.types import FiniteFloat
from drivex.errors import DrivexError


@click.group()
def bench() -> None:
    """Measure speed: synthetic benchmark generation, saliency models and fovea, environment steps.

    Figures depend on the machine and its load; ratios are measured within one run.
    """


@bench.command("all")
@click.option("--quick", is_flag=True, help="Shorter videos and fewer repeats (under 5 minutes on 2 cores).")
@click.option("--only", "only", multiple=True, help="Run only these sections (repeatable): explain_lite, "
              "explain_mlnet, explain_memory, explain_ensemble, env, updates, replay, synth.")
@click.option("--threads", type=click.IntRange(min=1), default=None,
              help="torch threads here and in each explain process (default: torch's, one per core).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of the Markdown table.")
def bench_all_cmd(quick: bool, only: tuple[str, ...], threads: int | None, as_json: bool) -> None:
    """Every figure in one run: explain speed (lite, mlnet fp32 vs bf16), start-up, memory, env steps,
    TD3 vs SAC updates, replay memory, synth frames/s, with the hardware, threads and versions."""
    from drivex.bench_all import SECTIONS, bench_all, format_table

    unknown = [s for s in only if s not in SECTIONS]
    if unknown:
        raise DrivexError(f"unknown bench section {unknown[0]!r} (choose from {', '.join(SECTIONS)})")
    r = bench_all(quick=quick, sections=only or tuple(SECTIONS), log=lambda m: click.echo(m, err=True),
                  threads=threads)
    click.echo(json.dumps(r) if as_json else format_table(r))


@bench.command("synth")
@click.option("--seconds", type=FiniteFloat(min=0, min_open=True), default=10.0, show_default=True,
              help="Seconds of wall time to generate for (at least one clip).")
@click.option("--json", "as_json", is_flag=True)
def bench_synth_cmd(seconds: float, as_json: bool) -> None:
    """Frames per second per core of `drivex synth` at 792x330 (render + encode + write)."""
    from drivex.synth.bench import bench_synth

    r = bench_synth(seconds=seconds, verbose=False)
    click.echo(json.dumps(r) if as_json else "\n".join(f"{k}: {v}" for k, v in r.items()))


@bench.command("attention")
@click.option("--model", "models", multiple=True, type=click.Choice(["lite", "mlnet"]),
              help="Models to measure (default: both).")
@click.option("--json", "as_json", is_flag=True)
def bench_attention_cmd(models: tuple[str, ...], as_json: bool) -> None:
    """ms per forward and GFLOPs of the saliency models at their inputs, and ms per foveation."""
    from drivex.attention.bench import bench_attention, format_bench

    r = bench_attention(models=models or ("lite", "mlnet"))
    click.echo(json.dumps(r) if as_json else format_bench(r))


@bench.command("env")
@click.option("--data", type=click.Path(path_type=Path), default=None,
              help="Dataset to step through (default: a small synthetic benchmark made in a temp folder).")
@click.option("--model", type=click.Choice(["lite", "mlnet"]), default="lite", show_default=True)
@click.option("--json", "as_json", is_flag=True)
def bench_env_cmd(data: Path | None, model: str, as_json: bool) -> None:
    """ms per environment step with the bottom-up cache off, cold and warm."""
    from drivex.env.bench import bench_env, format_env_bench

    with tempfile.TemporaryDirectory() as tmp:
        if data is None:
            from drivex.synth import SynthConfig, generate

            data = Path(tmp) / "bench"
            generate(data, SynthConfig(clips=14, seed=0), progress=False)
        r = bench_env(data, model=model)
    click.echo(json.dumps(r) if as_json else format_env_bench(r))


def _moving_video(path: Path, seconds: float, fps: int = 30, size: tuple[int, int] = (640, 360)) -> None:
    """A simple synthetic road-like video (moving boxes on a gradient) of the given length."""
    import cv2
    import numpy as np

    w, h = size
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    base = np.zeros((h, w, 3), np.uint8)
    base[: h // 2] = (200, 160, 120)
    base[h // 2:] = (80, 80, 80)
    for k in range(int(seconds * fps)):
        frame = base.copy()
        x = int((k * 7) % w)
        cv2.rectangle(frame, (x, h // 2), (x + 60, h // 2 + 40), (30, 30, 200), -1)
        writer.write(frame)
    writer.release()


@bench.command("explain-memory")
@click.option("--run", type=click.Path(path_type=Path), default=None, help="Run to explain with (default: bundled).")
@click.option("--seconds", "lengths", multiple=True, type=FiniteFloat(min=1, max=3600),
              help="Video lengths, 1 to 3600 s (default: 10 and 100).")
@click.option("--json", "as_json", is_flag=True)
def bench_explain_memory(run: Path | None, lengths: tuple[float, ...], as_json: bool) -> None:
    """Peak memory (max RSS) of `drivex explain` on videos of different lengths; it should stay flat."""
    import os
    import subprocess
    import sys

    if run is not None and not run.exists():
        raise DrivexError(f"{run}: no such run folder or checkpoint")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seconds in lengths or (10.0, 100.0):
            video = Path(tmp) / f"v{seconds:g}.avi"
            _moving_video(video, seconds)
            cmd = [sys.executable, "-m", "drivex.cli.main", "explain", str(video), "--rrd", str(Path(tmp) / "x.rrd"),
                   "--json"] + ([] if run is None else ["--run", str(run)])
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    env=dict(os.environ, RERUN_ANALYTICS="0"))
            _, status, usage = os.wait4(proc.pid, 0)
            err = proc.stderr.read().decode()
            if os.waitstatus_to_exitcode(status) != 0:
                last = (err.strip().splitlines() or ["no message"])[-1].removeprefix("drivex: error: ")
                raise DrivexError(f"explain failed on the {seconds:g} s video: {last}")
            summary = json.loads(proc.stdout.read())
            rows.append({"seconds": seconds, "steps": summary["steps"], "max_rss_mb": usage.ru_maxrss / 1024,
                         "rrd_mb": (Path(tmp) / "x.rrd").stat().st_size / 1e6})
    if as_json:
        click.echo(json.dumps(rows))
        return
    for r in rows:
        click.echo(f"{r['seconds']:>6.0f} s video: {r['steps']:>4} steps, peak RSS {r['max_rss_mb']:.0f} MB, "
                   f"recording {r['rrd_mb']:.1f} MB")
    if len(rows) > 1:
        click.echo(f"peak RSS ratio longest/shortest: {rows[-1]['max_rss_mb'] / rows[0]['max_rss_mb']:.2f}")
