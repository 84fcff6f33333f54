"""Entry point of the ``drivex`` command.

Commands are registered by name in :data:`COMMANDS` as ``"module:attribute"`` and imported only when
used, so ``drivex --help`` stays fast and a command's heavy imports (torch, OpenCV) cost nothing to the
others.
"""

from __future__ import annotations

import importlib
import sys
import warnings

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
    """


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    """A warning as one line on stderr, like errors (not Python's file:line and source line)."""
    click.echo(f"drivex: warning: {message}", err=True)


def main(argv: list[str] | None = None) -> None:
    """Run the CLI; user errors become one line on stderr and exit status 2, warnings one line each."""
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            rv = cli.main(args=argv, prog_name="drivex", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("drivex: aborted", err=True)
        sys.exit(130)
    except click.ClickException as e:
        e.show()
        sys.exit(e.exit_code)
    except DrivexError as e:
        click.echo(f"drivex: error: {e}", err=True)
        sys.exit(2)
    except KeyboardInterrupt:
        click.echo("drivex: interrupted", err=True)
        sys.exit(130)
    except BrokenPipeError:
        sys.exit(0)
    sys.exit(rv if isinstance(rv, int) else 0)


if __name__ == "__main__":
    main()
