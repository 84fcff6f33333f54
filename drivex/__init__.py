"""drivex: explainable traffic-accident anticipation from dashcam video.

The package is headless: it never imports rerun or viser (those live in ``viewers/``).
"""

from pathlib import Path

__version__ = "0.1.0"

ASSETS = Path(__file__).parent / "assets"
"""The package's own files: the bundled model (``default_run/``) and the recipes (``recipes/``)."""
