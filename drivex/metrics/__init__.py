"""Evaluation metrics as pure NumPy functions (SPEC §7); plots live in :mod:`drivex.report`.

- :mod:`drivex.metrics.results`: the saved-predictions layout (DRIVE's ``results.npz``).
- :mod:`drivex.metrics.accident`: counting, AP and the ``drive`` / ``classic`` protocols.
- :mod:`drivex.metrics.baselines`: DRIVE's random / all-positive / all-negative baselines.
- :mod:`drivex.metrics.evaluation`: one call that scores a model and its baselines.
- :mod:`drivex.metrics.saliency`: SIM, CC, KLD, NSS and a centre-bias baseline map.
- :mod:`drivex.metrics.hazard`: attention mass on the hazard box (synthetic benchmark).
"""
