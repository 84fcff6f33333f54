"""Generate a small synthetic benchmark and read it back with the same reader used for DADA-2000.

    python examples/synthetic_benchmark.py OUT
"""

from __future__ import annotations

import sys
from pathlib import Path

from drivex.data.datasets import open_dataset
from drivex.synth import SynthConfig, generate


def main(out: str) -> None:
    generate(Path(out), SynthConfig(clips=10, seed=1, weather="rain", light="dusk"))
    for clip in open_dataset(out, "training"):
        onset = clip.annotation["hazard_onset_frame"]
        print(f"{clip.clip_id}: label {clip.label}, {clip.num_steps} steps, accident step {clip.toa_step}, "
              f"scenario {clip.annotation['scenario']}, hazard onset frame {onset}")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
