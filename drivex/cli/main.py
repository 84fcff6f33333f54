"""Entry point of the ``drivex`` command.

Commands are registered by name in :data:`COMMANDS` as ``"module:attribute"`` and imported only when
used, so ``drivex --help`` stays fast and a command's heavy imports (torch, OpenCV) cost nothing to the
others.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
import threading
import traceback
import warnings
from typing import NoReturn

import click

from drivex import __version__
from drivex.errors import DrivexError

# name -> (module:attribute, one-line help shown by `drivex --help`)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("drivex.cli.demo:demo", "Generate a benchmark, evaluate the bundled model, write report and recording."),
    "synth": ("drivex.cli.synth:synth", "Generate the synthetic dashcam accident benchmark (DADA layout)."),
    "data": ("drivex.cli.data:data", "Inspect datasets (DADA-2000, DAD, synthetic)."),
    "train-saliency": ("drivex.cli.saliency:train_saliency", "Train a saliency model on attention maps."),
    "saliency-eval": ("drivex.cli.saliency:saliency_eval", "Score a saliency model against a dataset."),
    "train": ("drivex.cli.train:train", "Train an accident-anticipation agent (TD3, SAC or SL)."),
    "eval": ("drivex.cli.evaluate:eval_cmd", "Evaluate saved predictions or a trained run."),
    "eval-saliency": ("drivex.cli.evaluate:eval_saliency", "SIM/CC/KLD/NSS of predicted vs ground-truth maps."),
    "compare": ("drivex.cli.evaluate:compare", "Evaluate several runs into one comparison table."),
    "import-drive": ("drivex.cli.import_drive:import_drive", "Turn DRIVE's released weights into a drivex run."),
    "explain": ("viewers.cli:explain", "Explain a video: attention maps and scores to a Rerun recording."),
    "app": ("viewers.cli:app", "Interactive browser app (viser) with 'what if it looked here'."),
    "oracle": ("drivex.cli.oracle:oracle", "Phase oracle: the best any scores could reach on a synthetic benchmark."),
    "faithfulness": ("drivex.cli.faithfulness:faithfulness", "Deletion/insertion faithfulness of the attention."),
    "bench": ("drivex.cli.bench:bench", "Benchmarks that print measured speed figures."),
    "domain-fit": ("drivex.cli.domain:domain_fit", "Fit a run's domain model (how unlike training a video is)."),
    "state-bounds": ("drivex.cli.domain:state_bounds", "Clip a run's inputs to the range training showed."),
}


def _available(name: str) -> bool:
    module = COMMANDS[name][0].split(":")[0]
    return importlib.util.find_spec(module) is not None


class LazyGroup(click.Group):
    """A click group whose sub-commands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(n for n in COMMANDS if _available(n))

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS or not _available(name):
            return None
        module_name, attr = COMMANDS[name][0].split(":")
        return getattr(importlib.import_module(module_name), attr)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        # Use the registry's one-liners so `drivex --help` imports no command module.
        rows = [(n, COMMANDS[n][1]) for n in self.list_commands(ctx)]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="drivex")
def cli() -> None:
    """drivex: explainable traffic-accident anticipation from dashcam video.

    A reinforcement-learning agent (DRIVE, trained with TD3 by default) watches a video frame by frame,
    outputs an accident score and where it looks next; its bottom-up, top-down and fused attention maps
    explain the decision.

    Start with `drivex demo`, or `drivex synth OUT` to make a benchmark and `drivex data info OUT`.

    Errors are one line on stderr: exit status 2 when the input is at fault, 1 for an internal error.
    Add --debug anywhere on the line to see the traceback.
    """


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    """A warning as one line on stderr, like errors (not Python's file:line and source line)."""
    click.echo(f"drivex: warning: {message}", err=True)


DEBUG_FLAG = "--debug"
"""Anywhere on the command line (or DRIVEX_DEBUG=1): let errors keep their traceback."""


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _usage_line(e: click.ClickException) -> str:
    """A click usage error as one line that names the command and where its help is."""
    ctx = getattr(e, "ctx", None)
    command = ctx.command_path if ctx is not None else "drivex"
    return f"{command}: error: {_one_line(e.format_message())} (see {command} --help)"


def _fail(line: str, code: int, debug: bool) -> NoReturn:
    """Print the error line (after the traceback with --debug) and exit with ``code``."""
    if debug:
        traceback.print_exc()
    click.echo(line, err=True)
    sys.exit(code)


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``, ``timeout``, a scheduler ending a job): raised like Ctrl-C, so that every command
    cleans up as it does for Ctrl-C (temporary outputs removed, nothing half-written left)."""


def _terminate(signum: int, frame: object) -> NoReturn:
    raise Terminated()


def main(argv: list[str] | None = None) -> None:
    """Run the CLI; every failure is one line on stderr.

    Exit status 2: the user's input is at fault (a :class:`DrivexError`, a usage error, or a file that cannot
    be read or written, named in the message). Exit status 1: an internal error (a bug). ``--debug``
    anywhere on the line (or ``DRIVEX_DEBUG=1``) prints the traceback before the line; the status is the same.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    debug = DEBUG_FLAG in args or os.environ.get("DRIVEX_DEBUG", "") not in ("", "0")
    args = [a for a in args if a != DEBUG_FLAG]
    # SIGTERM as Ctrl-C while the command runs; not when a host program has its own handler, not off the main
    # thread (where Python cannot set one), and put back after (main() may be called in-process, e.g. by tests)
    own = threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    if own:
        signal.signal(signal.SIGTERM, _terminate)
    try:
        _run(args, debug)
    finally:
        if own:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _run(args: list[str], debug: bool) -> NoReturn:
    """The command line ``args`` run, and every way it can end turned into an exit status (see :func:`main`)."""
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            rv = cli.main(args=args, prog_name="drivex", standalone_mode=False)
    except click.exceptions.Abort as e:  # click turns Ctrl-C (and so SIGTERM) inside a command into Abort
        if isinstance(e.__context__, Terminated):
            _fail("drivex: terminated", 143, debug)
        _fail("drivex: aborted", 130, debug)
    except click.exceptions.Exit as e:  # --help, --version
        sys.exit(e.exit_code)
    except click.exceptions.NoArgsIsHelpError as e:  # `drivex`, `drivex data`: the help, as --help gives it
        click.echo(e.ctx.get_help())
        sys.exit(0)
    except click.ClickException as e:
        line = _usage_line(e) if isinstance(e, click.UsageError) else f"drivex: error: {_one_line(e.format_message())}"
        _fail(line, e.exit_code, debug)
    except DrivexError as e:
        _fail(f"drivex: error: {_one_line(e)}", 2, debug)
    except Terminated:
        _fail("drivex: terminated", 143, debug)
    except KeyboardInterrupt:
        _fail("drivex: interrupted", 130, debug)
    except BrokenPipeError:
        sys.exit(0)
    except OSError as e:
        if e.filename is None:  # no file to blame: the machine, not the input
            _fail(f"drivex: internal error: {type(e).__name__}: {_one_line(e)} (rerun with --debug for the traceback)",
                  1, debug)
        target = e.filename if e.filename2 is None else f"{e.filename} -> {e.filename2}"
        _fail(f"drivex: error: {target}: {e.strerror or _one_line(e)}", 2, debug)
    except Exception as e:
        _fail(f"drivex: internal error: {type(e).__name__}: {_one_line(e)} (a bug: rerun with --debug for the "
              "traceback and report it)", 1, debug)
    sys.exit(rv if isinstance(rv, int) else 0)


if __name__ == "__main__":
    main()
