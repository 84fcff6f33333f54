"""Explain a video with a trained run (or the bundled model) through the Python API.

    python examples/explain_video.py VIDEO [RUN]

Prints, per step, the accident score, where the agent looks next, and the fusion weight of the
top-down map; writes nothing. `drivex explain VIDEO --rrd out.rrd` does the same into a Rerun recording.
"""

from __future__ import annotations

import sys

from drivex.explain.runner import explain_video


def main(video: str, run: str | None = None) -> None:
    for record in explain_video(video, run=run):
        x, y = record.fixation_video_xy
        peak = divmod(int(record.fused.argmax()), record.fused.shape[1])
        print(f"t={record.time_s:6.2f}s  score={record.score:.3f}  looks next at ({x:5.0f}, {y:5.0f}) px  "
              f"top-down weight={record.fusion_weight:.2f}  fused peak (row, col)={peak}")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None)
