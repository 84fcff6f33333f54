"""Score predictions saved in DRIVE's results.npz layout with both protocols, from Python.

    python examples/score_drive_results.py results.npz 6

Equivalent to `drivex eval --results results.npz --fps 6 --json`.
"""

from __future__ import annotations

import json
import sys

from drivex.metrics.evaluation import evaluate
from drivex.metrics.results import load_results


def main(path: str, fps: float) -> None:
    results = load_results(path)
    evaluation = evaluate(results, fps)
    print(json.dumps(evaluation.metrics_dict(), indent=2))
    for name, per_protocol in evaluation.baselines_dict().items():
        print(f"{name:>12}: drive AP {per_protocol['drive']['ap']:.3f}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], float(sys.argv[2]))
