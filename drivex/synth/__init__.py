"""Synthetic dashcam accident benchmark in the DADA-2000-small layout (SPEC §1.3).

``generate(out, SynthConfig(...))`` writes clips of five accident scenarios (see
:mod:`drivex.synth.config` for the ``<acc>`` folder ids), near misses and harmless clips, with
per-frame hazard boxes and human-like gaze ground truth.
"""

from drivex.synth.config import SCENARIOS, SynthConfig
from drivex.synth.generate import ClipMeta, generate

__all__ = ["SCENARIOS", "ClipMeta", "SynthConfig", "generate"]
