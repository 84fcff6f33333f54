"""drivex: explainable traffic-accident anticipation from dashcam video.

The package is headless: it never imports rerun or viser (those live in ``viewers/``).
"""

__version__ = "0.1.0"
