"""Evaluation reports: PNG plots (:mod:`.plots`), ``report.md`` (:mod:`.report`), run comparison tables
(:mod:`.compare`). Headless: figures are drawn on matplotlib's Agg canvas, never a GUI backend."""
