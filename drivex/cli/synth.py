"""``drivex synth OUT``: generate the synthetic dashcam accident benchmark."""

from __future__ import annotations

from pathlib import Path

import click

from drivex.cli.types import SEED, FiniteFloat
from drivex.errors import DrivexError


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise DrivexError(f"--size must look like 792x330, got {text!r}") from None
    return w, h


def _shares(text: str) -> tuple[float, float, float]:
    try:
        shares = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise DrivexError(f"--splits must be three numbers like 0.7,0.1,0.2, got {text!r}") from None
    if len(shares) != 3:
        raise DrivexError(f"--splits must be three numbers (train,val,test), got {text!r}")
    return shares  # type: ignore[return-value]


@click.command("synth")
@click.argument("out", type=click.Path(path_type=Path))
@click.option("--clips", default=60, show_default=True, help="Number of clips over all splits.")
@click.option("--seconds", type=FiniteFloat(), default=5.0, show_default=True,
              help="Clip length in seconds (3 to 600).")
@click.option("--fps", default=30, show_default=True, help="Frame rate (5 to 120).")
@click.option("--size", "size", default="792x330", show_default=True,
              help="Frame size WxH, 64x32 to 4096x2160 (DADA-2000-small: 792x330).")
@click.option("--splits", default="0.7,0.1,0.2", show_default=True,
              help="Training,validation,testing shares; every split of >= 2 clips gets both labels.")
@click.option("--seed", type=SEED, default=0, show_default=True,
              help="Master seed; same arguments give byte-identical output.")
@click.option("--weather", type=click.Choice(["clear", "rain", "fog", "snow", "mix"]), default="mix",
              show_default=True, help="Weather of every clip, or a random mix.")
@click.option("--light", type=click.Choice(["day", "dusk", "night", "mix"]), default="mix", show_default=True,
              help="Daylight, dusk or night (headlights), or a random mix.")
@click.option("--density", default=1.0, show_default=True, help="Background traffic multiplier (0 = none, at most 20).")
@click.option("--passing", default=0.0, show_default=True,
              help="Vehicles per same-direction side lane and clip that overtake the ego car or that it "
                   "overtakes, entering or leaving the picture at its edge (0 = none, at most 10).")
@click.option("--shake", default=1.0, show_default=True,
              help="Camera shake multiplier (0 = steady camera, at most 10).")
@click.option("--scene", default="mix", show_default=True,
              help="Street setting of every clip: city, suburb or highway (a highway hosts only rear-end and "
                   "cut-in); mix (city 0.45, suburb 0.3, highway 0.25 among the settings that host the clip's "
                   "scenario); or other shares, e.g. highway=3,city=1,suburb=1.")
@click.option("--sensor", default=1.0, show_default=True,
              help="Lens and sensor effects (blur, noise, exposure drift, JPEG quality, glare), 0-2; 0 = ideal.")
@click.option("--ground", type=click.Choice(["static", "moving"]), default="static", show_default=True,
              help="The ground's grain: fixed in the image (only the road's marks flow past), or moving: a "
                   "texture fixed to the ground streams towards the camera as real asphalt does.")
@click.option("--shade", default=0.0, show_default=True,
              help="Shadows of trees and bridges cast across the road (on clear days and at dusk) and changes of "
                   "its surface (concrete, fresh asphalt), about this many per 100 m of road (0 = none, at most 10).")
@click.option("--stops", default=0.0, show_default=True,
              help="Share of the plain drives (no hazard) in which the ego car brakes hard with the traffic ahead "
                   "(3-6 m/s^2, the camera dipping with --shake; often to a standstill in town), as in a queue "
                   "(0-1): a stop that is not a crash; without it only crashes stop.")
@click.option("--fixed-camera", is_flag=True,
              help="One camera for every clip (default: field of view, mount height and pitch vary per clip).")
@click.option("--accident-ratio", default=0.5, show_default=True, help="Share of accident clips per split.")
@click.option("--near-miss-ratio", default=0.75, show_default=True,
              help="Share of the non-accident clips that are near misses; the rest are plain drives with no hazard.")
@click.option("--full-fixations", is_flag=True,
              help="Write a fixation for every frame (default: DADA's sparse window around the hazard).")
@click.option("--backgrounds", type=click.Path(path_type=Path), default=None,
              help="A real video, or a folder of them: cut every clip from a window of one (cropped to --size's "
                   "aspect and resized; clips cycle through the videos, in every split) and draw only its hazard "
                   "over it, lit by --light and hazed by --weather (set them to match the footage); road, traffic, "
                   "weather and sensor are the footage's own (--density and --sensor do not apply), and it halts "
                   "when a crash stops the simulated car. Give the footage's --horizon and, if known, --hfov. For "
                   "testing a model on your own camera's footage (--splits 0,0,1).")
@click.option("--horizon", type=FiniteFloat(), default=None,
              help="Horizon row of every clip's camera as a share of the picture's height (0.2-0.8); with "
                   "--backgrounds the footage's, so that the hazard stands on its road (default 0.5 there, "
                   "drawn per clip otherwise).")
@click.option("--hfov", type=FiniteFloat(), default=None,
              help="Horizontal field of view of every clip's camera in degrees (20-150); with --backgrounds the "
                   "footage's lens, which sets the hazard's size and how fast it looms (default: drawn per clip, "
                   "50-100).")
@click.option("--force", is_flag=True,
              help="Replace a benchmark at OUT that holds nothing else (a folder of anything else, a dataset "
                   "included, or a benchmark with other files in it, is refused).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def synth(out: Path, clips: int, seconds: float, fps: int, size: str, splits: str, seed: int, weather: str,
          light: str, density: float, passing: float, shake: float, scene: str, sensor: float, ground: str,
          shade: float, stops: float, fixed_camera: bool, accident_ratio: float, near_miss_ratio: float,
          full_fixations: bool, backgrounds: Path | None, horizon: float | None, hfov: float | None, force: bool,
          quiet: bool) -> None:
    """Generate a synthetic dashcam accident benchmark in the DADA-2000-small layout under OUT.

    Scenario folders: 1 rear-end, 2 cut-in, 3 junction crossing, 4 pedestrian/cyclist crossing,
    5 oncoming drift. Non-accident clips share the distributions; most are near misses
    (--near-miss-ratio), the others plain drives without a hazard.

    With --backgrounds the clips are real footage with a synthetic hazard drawn in (its annotations are the
    simulated ones): e.g. `drivex synth composite --backgrounds my_drives/ --scene highway --light day
    --weather clear --seconds 3 --fps 25 --splits 0,0,1`, then `drivex eval RUN --data composite`.
    """
    from drivex.synth import SynthConfig, generate
    from drivex.synth.backdrop import find_backdrops

    width, height = _size(size)
    cfg = SynthConfig(clips=clips, seconds=seconds, fps=fps, width=width, height=height, splits=_shares(splits),
                      seed=seed, weather=weather, light=light, density=density, passing=passing, shake=shake,
                      scene=scene, sensor=sensor, ground=ground, shade=shade, stops=stops,
                      vary_camera=not fixed_camera,
                      accident_ratio=accident_ratio, near_miss_ratio=near_miss_ratio, full_fixations=full_fixations,
                      backgrounds=tuple(str(p) for p in find_backdrops(backgrounds)) if backgrounds else (),
                      horizon=horizon, hfov=hfov)
    metas = generate(out, cfg, progress=not quiet, force=force)
    n_acc = sum(m.label for m in metas)
    n_near = sum(m.near_miss for m in metas)
    click.echo(f"wrote {len(metas)} clip{'s' * (len(metas) != 1)} ({n_acc} accident{'s' * (n_acc != 1)}, {n_near} "
               f"near miss{'es' * (n_near != 1)}) to {out}")
    for split in dict.fromkeys(m.split for m in metas):  # a one-label split cannot be trained or scored on
        labels = {m.label for m in metas if m.split == split}
        if len(labels) == 1 and 0 < accident_ratio < 1:  # not a set of one kind made on purpose
            click.echo(f"drivex: warning: {split} holds only {'accident' if 1 in labels else 'harmless'} clips "
                       "(a split needs 2 or more clips for both labels): training needs both in training and "
                       "validation, `drivex eval` an accident in testing", err=True)
