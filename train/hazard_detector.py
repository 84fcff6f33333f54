"""Train the hazard detector (drivex.attention.hazard) on a synthetic benchmark's hazard boxes.

    python train/hazard_detector.py BENCH --saliency RUN/saliency.pt --out hazard.pt [--epochs 4]
        [--target centre] [--stride 4] [--negatives 0.25]

The detector starts from G (a lite G's weights) and is trained on the training split's steps from each
hazard's onset on (every phase of the frame interval unless --no-phases); the epoch whose validation
peaks fall inside the hazard's box most often is kept at --out. `perception_ceiling.py --detector` reads
out what is seen at its peak.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from drivex.attention.saliency.lite import TAP_STRIDES
from drivex.errors import DrivexError
from drivex.training.hazard import HAZARD_TARGETS, HazardTrainConfig, train_hazard


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bench", type=Path, help="a `drivex synth` benchmark")
    parser.add_argument("--saliency", type=Path, required=True, help="G's weights (a run's saliency.pt, lite)")
    parser.add_argument("--out", type=Path, required=True, help="where the detector's weights go")
    parser.add_argument("--epochs", type=int, default=HazardTrainConfig.epochs)
    parser.add_argument("--no-phases", action="store_true", help="train on phase 0 of the frame interval only")
    parser.add_argument("--target", choices=HAZARD_TARGETS, default=HazardTrainConfig.target,
                        help="mark every cell inside the hazard's box (box) or a Gaussian at its centre (centre)")
    parser.add_argument("--stride", type=int, choices=TAP_STRIDES, default=HazardTrainConfig.stride,
                        help="the detector's grid: 8 (G's) or 4 (twice as fine, for small, far hazards)")
    parser.add_argument("--negatives", type=float, default=HazardTrainConfig.negatives,
                        help="share of each batch drawn from steps without a seen hazard, nothing marked "
                             "(default 0: the hazard's steps alone)")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.epochs < 1:
        parser.error("--epochs must be >= 1")
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        config = HazardTrainConfig(epochs=args.epochs, phases=not args.no_phases, target=args.target,
                                   stride=args.stride, negatives=args.negatives, seed=args.seed)
    except ValueError as e:
        parser.error(str(e))
    try:
        rows = train_hazard(args.bench, args.saliency, args.out, config)
    except DrivexError as e:
        raise SystemExit(f"hazard_detector.py: error: {e}") from None
    for row in rows:
        print(json.dumps(row))


if __name__ == "__main__":
    main()
