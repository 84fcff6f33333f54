"""``drivex explain`` and ``drivex app``: the viewer commands (registered lazily in drivex.cli.main).

The agent is run over the video by :mod:`drivex.explain.runner` (``explain_video`` yields
:class:`~drivex.explain.records.ExplanationRecord`s, ``make_session`` builds an app session); this module
only turns those into a recording or a served app.
"""

from __future__ import annotations

import importlib
import json
import os
from pathlib import Path
from types import ModuleType

import click

from drivex.cli.types import FiniteFloat
from drivex.errors import DrivexError
from drivex.explain.records import DOMAIN_SHIFT_WARN, FITS
from drivex.precision import PRECISIONS, check_device
from drivex.proc import process_age_s

RUNNER = "drivex.explain.runner"


def _runner() -> ModuleType:
    """The module that runs the agent over a video (imported on use: it brings torch)."""
    return importlib.import_module(RUNNER)


def _fmt_s(x: float | None) -> str:
    return "none" if x is None else f"{x:.2f} s"


def _warn_if_far_outside(name: str, mean_shift: float | None) -> None:
    """One stderr warning when a clip's mean domain shift says it is far outside the model's training."""
    if mean_shift is not None and mean_shift > DOMAIN_SHIFT_WARN:
        click.echo(f"drivex: warning: {name} is far outside what the model was trained on (mean domain "
                   f"shift {mean_shift:.2f}, above {DOMAIN_SHIFT_WARN:g}); its scores deserve little trust", err=True)


def _warn_if_many_far_outside(rows) -> None:
    """One stderr warning for the clips of a bulk explanation whose mean domain shift is above the warning level."""
    far = [r for r in rows if (r.extra.get("domain_shift") or 0.0) > DOMAIN_SHIFT_WARN]
    if far:
        names = ", ".join(r.clip for r in far[:3]) + (" ..." if len(far) > 3 else "")
        click.echo(f"drivex: warning: {len(far)} of {len(rows)} clips are far outside what the model was trained on "
                   f"(mean domain shift above {DOMAIN_SHIFT_WARN:g}: {names}); their scores deserve little trust",
                   err=True)


def format_summary(s: dict) -> str:
    """Human-readable lines: first alarm, max score, TTA (and the domain shift when the run measures it)."""
    alarm = "none" if s["first_alarm_s"] is None else f"{s['first_alarm_s']:.2f} s (step {s['first_alarm_step']})"
    best = "n/a" if s["max_score"] is None else f"{s['max_score']:.3f} at {s['max_score_s']:.2f} s"
    if s["toa_s"] is None:
        tta = "n/a (time of accident unknown)"
    elif s["tta_s"] is None:
        tta = "n/a (no alarm)"
    else:
        tta = f"{s['tta_s']:.2f} s (accident at {s['toa_s']:.2f} s)"
    shift, domain = s.get("domain_shift"), ""
    if shift is not None:
        far = "; far outside training" if shift > DOMAIN_SHIFT_WARN else ""
        domain = f"\ndomain shift: {shift:.2f} (1 = the 99th percentile of held-out training-like frames{far})"
    return (f"first alarm (score >= {s['threshold']:g}): {alarm}\n"
            f"max score: {best}\n"
            f"time to accident: {tta}{domain}")


#: How a Rerun recording file begins (``RRF`` and a format version): an existing file that does not is not one
#: of ours, and --rrd replaces it only with --force.
RRD_MAGIC = b"RRF"


MIRROR_HELP = ("Flip every frame left-right before the model sees it: footage from left-hand traffic for a run "
               "trained on right-hand traffic (the bundled model, DADA-2000, DAD). Maps, fixations and "
               "annotations are then of the flipped picture.")
FIT_HELP = ("How a video of another aspect ratio than the run's training footage is fitted into the model: crop "
            "cuts it, centred, to the training aspect (a 16:9 dashcam clip loses rows above and below for a model "
            "trained on 2.4:1 footage such as the synthetic benchmark's or DADA-2000's), so the agent sees the "
            "geometry it was trained on, and the recording shows that part; pad letterboxes the whole frame.")


@click.command("explain")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path),
                metavar="VIDEO | DIR_OR_FILES...")
@click.option("--rrd", "rrd", type=click.Path(dir_okay=False, path_type=Path), metavar="OUT.rrd",
              help="One VIDEO: write the recording here (atomically; an existing recording is replaced, any other "
                   "file only with --force). Needed unless --spawn, --connect or --out.")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), metavar="DIR", default=None,
              help="Bulk: explain every video given or found in the folders (recursively) into DIR: one recording "
                   "per clip, summary.csv, summary.json and index.html sorted by max score.")
@click.option("--force", is_flag=True, help="With --out: write into a DIR that is not empty (videos given again are "
              "replaced, the others' rows kept if the same run, threshold, interval, fit and mirror made them; "
              "another video of an earlier clip's name gets a name of its own); "
              "with --rrd: replace a file that is not a Rerun recording.")
@click.option("--quiet", is_flag=True, help="With --out: no progress bar.")
@click.option("--run", "run", type=click.Path(exists=True, path_type=Path), multiple=True,
              help="Trained run folder, or one of its agent_*.pt checkpoints (default: the bundled model, trained "
                   "on drivex's synthetic scenes only). Give it several times for an ensemble: each plays the "
                   "video on its own and the recording shows the mean of their scores, fixations and maps, "
                   "with each member's score beside (as `drivex eval RUN RUN2` scores one; N times the time).")
@click.option("--interval", type=click.IntRange(min=1), default=None,
              help="Explain every K-th frame (default: the video's fps over the run's step rate, e.g. 30/6 = 5).")
@click.option("--annotations", type=click.Path(path_type=Path), default=None,
              help="Ground truth of this video from a DADA-layout clip: ROOT/<split>/<acc>/<vid>, or one of the "
                   "clip's files (its video, coordinate file or annotation JSON); or from a DAD clip, its video "
                   "under positive/ or negative/. Adds the accident time and, where the data has them, the human "
                   "fixation and (synthetic data) the hazard box.")
@click.option("--spawn", is_flag=True, help="Also stream to a newly started native Rerun viewer.")
@click.option("--connect", "connect", metavar="ADDR", default=None,
              help="Also stream to a running Rerun viewer at HOST:PORT or rerun+http://HOST:PORT/proxy.")
@click.option("--threshold", type=FiniteFloat(0.0, 1.0), default=0.5, show_default=True,
              help="Alarm threshold drawn on the score timeline and used for the first alarm.")
@click.option("--precision", type=click.Choice(PRECISIONS), default="auto", show_default=True,
              help="What the saliency model runs in: auto = bf16 where the CPU (AMX / AVX512-BF16) or GPU has it, "
                   "else fp32.")
@click.option("--device", default="cpu", show_default=True, help="cpu or cuda[:N].")
@click.option("--fit", type=click.Choice(FITS), default="crop", show_default=True, help=FIT_HELP)
@click.option("--mirror", is_flag=True, help=MIRROR_HELP)
@click.option("--json", "as_json", is_flag=True,
              help="Print the summary as one JSON object (a folder's clips in the order read; summary.json sorts "
                   "them by max score).")
def explain(inputs: tuple[Path, ...], rrd: Path | None, out: Path | None, force: bool, quiet: bool,
            run: tuple[Path, ...],
            interval: int | None, annotations: Path | None, spawn: bool, connect: str | None, threshold: float,
            precision: str, device: str, fit: str, mirror: bool, as_json: bool) -> None:
    """Run the agent over VIDEO and record its attention maps, fixations and accident score.

    Open the recording with `rerun OUT.rrd` (or `drivex app VIDEO` for the interactive what-if app).
    Without --run the bundled model is used: it was trained on drivex's synthetic benchmark, not on real
    footage, so on real video its maps and scores show how the method works, not a validated detector.

    \b
    In bulk, for a folder of footage:
      drivex explain dashcam/ more.mp4 --out explained/
    writes explained/clips/<clip>.rrd per clip, summary.csv, summary.json and index.html (clips sorted by
    max score, with timeline and peak frame). A clip that fails is listed with its error and the others
    still run; the exit status is then 2.
    """
    if out is not None or len(inputs) > 1 or inputs[0].is_dir():
        _explain_bulk(inputs, out, force, quiet, run, interval, annotations, rrd, spawn, connect, threshold, fit,
                      mirror, as_json)
        return
    video = inputs[0]
    if spawn and connect is not None:
        raise click.UsageError("--spawn and --connect are exclusive")
    if rrd is None and not spawn and connect is None:
        raise click.UsageError("give --rrd OUT.rrd, --spawn or --connect ADDR (--out DIR for a folder of recordings)")
    os.environ.setdefault("RERUN_ANALYTICS", "0")
    from drivex.io.video import probe

    _require_viewer(spawn, connect)  # a viewer that cannot be reached fails before the work, not after it
    info = probe(video)  # a bad video or an unwritable output fails before the model is loaded
    check_device(device)
    if rrd is not None:
        from drivex.io.writable import require_output_file

        require_output_file(rrd, inputs=(video,), magic=RRD_MAGIC, force=force)
    runner = _runner()
    ground_truth = None
    load_gt = getattr(runner, "load_ground_truth", None)
    if annotations is not None and callable(load_gt):
        ground_truth = load_gt(video, annotations)

    from viewers.rerun_log import ExplanationLogger

    records = runner.explain_video(video, run=run or None, interval=interval, annotations=annotations,
                                   precision=precision, device=device, fit=fit, mirror=mirror)
    # any iterable of records will do (the tests stand one in); only the explainers say they carry a detector map
    # and what they cut
    cut = getattr(records, "frame_crop", None)
    with ExplanationLogger(rrd, spawn=spawn, connect=connect, ground_truth=ground_truth, threshold=threshold,
                           recording_name=video.stem, detector=getattr(records, "has_detector", False)) as logger:
        for rec in records:
            logger.log_record(rec)
    s = logger.summary()
    if s["steps"] == 0:
        raise DrivexError(f"{video}: no frames were explained")
    _warn_if_far_outside(str(video), s["domain_shift"])
    if as_json:
        timing = {"first_frame_s": getattr(records, "first_frame_age_s", None), "process_s": process_age_s()}
        crop = None if cut is None else cut.as_dict()
        click.echo(json.dumps({"video": str(video), "rrd": None if rrd is None else str(rrd), "fit": fit,
                               "crop": crop, "mirror": mirror, **s, **timing}))
    else:
        where = f" -> {rrd} ({rrd.stat().st_size / 1e6:.1f} MB)" if rrd is not None else ""
        click.echo(f"{video.name}: {s['steps']} step{'' if s['steps'] == 1 else 's'}{where}")
        if cut is not None:
            click.echo(f"  frame: {info.width}x{info.height} cut to its middle {cut.w}x{cut.h}, the shape the model "
                       "was trained on (--fit pad keeps the whole frame)")
        if mirror:
            click.echo("  frames flipped left-right (--mirror): the maps and fixations are of the mirrored picture")
        click.echo(format_summary(s))


def _explain_bulk(inputs: tuple[Path, ...], out: Path | None, force: bool, quiet: bool, run: tuple[Path, ...],
                  interval: int | None, annotations: Path | None, rrd: Path | None, spawn: bool, connect: str | None,
                  threshold: float, fit: str, mirror: bool, as_json: bool) -> None:
    if out is None:
        raise click.UsageError("several videos or a folder need --out DIR (--rrd takes one video)")
    for given, name in ((rrd, "--rrd"), (annotations, "--annotations"), (connect, "--connect")):
        if given is not None:
            raise click.UsageError(f"{name} takes one video; it cannot be combined with --out")
    if spawn:
        raise click.UsageError("--spawn takes one video; open the recordings in OUT/clips afterwards")
    from drivex.explain.bulk import INDEX_HTML, SUMMARY_CSV, find_videos
    from viewers.bulk import BulkOptions, explain_many, prepare_out

    videos = find_videos(list(inputs))
    prepare_out(out, force)
    if not quiet:
        click.echo(f"explaining {len(videos)} video(s) into {out}", err=True)
    options = BulkOptions(runs=run, interval=interval, threshold=threshold, fit=fit, mirror=mirror)
    rows = explain_many(videos, out, options, progress=not quiet)
    failed = [r for r in rows if r.status != "ok"]
    _warn_if_many_far_outside(rows)
    if as_json:
        click.echo(json.dumps({"out": str(out), "clips": [r.row() for r in rows]}))
    else:
        best = max((r for r in rows if r.max_score is not None), key=lambda r: r.max_score, default=None)
        click.echo(f"{len(rows) - len(failed)} of {len(rows)} clips explained -> {out / INDEX_HTML}")
        if best is not None:
            click.echo(f"highest score: {best.clip} {best.max_score:.3f} at {best.max_score_s:.2f} s "
                       f"(open: rerun {out / best.recording})")
    if failed:
        names = ", ".join(f"{r.clip} ({r.error})" for r in failed[:2]) + (" ..." if len(failed) > 2 else "")
        raise DrivexError(f"{len(failed)} of {len(rows)} clips failed, listed in {out / SUMMARY_CSV}: {names}")


def _require_viewer(spawn: bool, connect: str | None) -> None:
    """:class:`DrivexError` when --spawn has no display to open a viewer on (Linux) or --connect names an
    address that is malformed or where nothing listens: the recording would be thrown away at the end."""
    import socket
    import sys
    from urllib.parse import urlsplit

    if spawn and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                           or os.environ.get("WAYLAND_DISPLAY")):
        raise DrivexError("--spawn needs a display to open the viewer on (none is set here); write --rrd OUT.rrd "
                          "and open it with `rerun OUT.rrd` where there is one")
    if connect is None:
        return
    from viewers.rerun_log import grpc_url

    try:
        parts = urlsplit(grpc_url(connect))
        host, port = parts.hostname, parts.port
    except ValueError as e:
        raise DrivexError(f"--connect {connect}: not HOST:PORT or a rerun+http://HOST:PORT/proxy URL ({e})") from None
    if not host or port is None:
        raise DrivexError(f"--connect {connect}: give HOST:PORT (a Rerun viewer listens on 9876 by default) or a "
                          "rerun+http://HOST:PORT/proxy URL")
    try:
        socket.create_connection((host, port), timeout=3).close()
    except OSError as e:
        raise DrivexError(f"--connect {connect}: no Rerun viewer answers there ({e.strerror or e}); start one "
                          "with `rerun`, or write --rrd OUT.rrd instead") from None


def _require_bindable(host: str, port: int) -> None:
    """:class:`DrivexError` unless the app can listen on ``host`` (an address of this machine); a ``port``
    that is taken is only said, since the server then takes the next free one."""
    import errno
    import socket

    try:
        family, kind, _, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    except (socket.gaierror, UnicodeError) as e:
        raise DrivexError(f"--host {host}: not a host name or address ({getattr(e, 'strerror', None) or e})") from None
    with socket.socket(family, kind) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except OSError as e:
            if e.errno != errno.EADDRINUSE:
                raise DrivexError(f"--host {host}: cannot serve there ({e.strerror or e})") from None
            if port == 65535:
                raise DrivexError("--port 65535 is taken, and there is no next port to take; give another") from None
            click.echo(f"drivex: warning: port {port} is taken; the app takes the next free one", err=True)


@click.command("app")
@click.argument("source", required=False, type=click.Path(exists=True, path_type=Path),
                metavar="[VIDEO | RUN]")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to bind; anything but loopback exposes the app to the network.")
@click.option("--port", type=click.IntRange(1, 65535), default=8080, show_default=True)
@click.option("--run", "run", type=click.Path(exists=True, path_type=Path), multiple=True,
              help="Run (or agent_*.pt checkpoint) to explain VIDEO with (default: the bundled model, trained on "
                   "synthetic scenes only); several times for an ensemble, as for `drivex explain`.")
@click.option("--annotations", type=click.Path(path_type=Path), default=None,
              help="Ground truth of VIDEO from a DADA-layout or DAD clip (as for `drivex explain`).")
@click.option("--interval", type=click.IntRange(min=1), default=None,
              help="Explain every K-th frame (default: keep the run's step rate).")
@click.option("--precision", type=click.Choice(PRECISIONS), default="auto", show_default=True,
              help="What the saliency model runs in: auto = bf16 where the CPU (AMX / AVX512-BF16) or GPU has it, "
                   "else fp32.")
@click.option("--fit", type=click.Choice(FITS), default="crop", show_default=True, help=FIT_HELP)
@click.option("--mirror", is_flag=True, help=MIRROR_HELP)
def app(source: Path | None, host: str, port: int, run: tuple[Path, ...], annotations: Path | None,
        interval: int | None, precision: str, fit: str, mirror: bool) -> None:
    """Interactive browser app: play an explained video, switch attention layers, click to ask
    "what if it had looked here?".

    VIDEO is explained with the bundled model (or --run); a RUN folder plays its own model on an example
    clip of its data, with its annotations (any --run joins it in an ensemble). A recording written by
    `drivex explain` opens in Rerun (`rerun OUT.rrd`), not here.
    """
    _require_bindable(host, port)  # before the model is loaded: an address that is not this machine's fails now
    if source is not None and source.suffix == ".rrd":
        raise DrivexError(f"{source}: opening a recording in the app is not supported yet; "
                          f"use `rerun {source}` or `drivex app VIDEO`")
    if annotations is not None and (source is None or not source.is_file()):
        raise click.UsageError("--annotations go with a VIDEO (a run folder's example clip brings its own)")
    if source is not None and source.is_file():
        from drivex.io.video import probe

        probe(source)  # a bad video fails before the model is loaded
    runner = _runner()
    if source is None or source.is_file():
        session = runner.make_session(video_path=source, run=run or None, annotations=annotations, interval=interval,
                                      precision=precision, fit=fit, mirror=mirror)
    else:  # a run folder: its own example clip (with any --run beside it, as an ensemble)
        session = runner.make_session(video_path=None, run=(source, *run), interval=interval, precision=precision,
                                      fit=fit, mirror=mirror)
    shifts = [r.domain_shift for r in session.records if r.domain_shift is not None]
    _warn_if_far_outside(session.title, sum(shifts) / len(shifts) if shifts else None)  # the panel: each step's
    if host not in ("127.0.0.1", "localhost", "::1"):
        click.echo(f"drivex: warning: serving on {host}, reachable from other machines", err=True)

    from viewers.app import serve

    serve(session, host=host, port=port)
