"""Viewers for drivex: Rerun recordings and the viser browser app.

Only this package imports rerun and viser; it consumes the explanation records of
:mod:`drivex.explain.records` produced by the headless core.
"""
