"""``drivex import-drive``: DRIVE's released files as a drivex run."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("import-drive")
@click.option("--mlnet", type=click.Path(path_type=Path), default=None,
              help="DRIVE's saliency model, mlnet_25.pth ({'model': state_dict}).")
@click.option("--sac", type=click.Path(path_type=Path), required=True,
              help="DRIVE's SAC agent checkpoint, e.g. sac_epoch_50.pt (read without running pickled code).")
@click.option("--out", type=click.Path(path_type=Path), required=True, help="Run folder to write.")
@click.option("--force", is_flag=True, help="Overwrite an existing run in --out: its agents, G, resume files, "
              "domain model, state bounds and training history (metrics.jsonl, train.rrd, "
              "validation_held_out.txt) are removed; its evaluations and other files stay.")
def import_drive(mlnet: Path | None, sac: Path, out: Path, force: bool) -> None:
    """Turn DRIVE's released weights into a drivex run for `drivex eval` and `drivex explain`.

    The agent checkpoint's pickled EasyDict config is read by a restricted unpickler that accepts
    exactly that class and refuses every other global, so easydict need not be installed and no code
    in the file can run. Without --mlnet the run holds the agent only and cannot observe videos until
    it is imported again with DRIVE's MLNet weights.
    """
    from drivex.drive_import import import_drive_run

    written = import_drive_run(sac, out, mlnet=mlnet, force=force)
    for path in written:
        click.echo(f"wrote {path}")
    if mlnet is None:
        click.echo("note: no --mlnet given; add DRIVE's mlnet_25.pth to explain or evaluate with this run", err=True)
