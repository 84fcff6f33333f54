"""How each metric is shown in tables: its label, scale and number format, and Markdown/text tables.

Shared by ``report.md``, the comparison table and the CLI printout so the three always agree. Values
follow DRIVE's printout: times in seconds with 3 decimals, rates in percent with 2, AUCs with 4.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class MetricFormat:
    """Display of one metric: ``label``, multiplier ``scale`` and decimals."""

    label: str
    scale: float = 1.0
    decimals: int = 3

    def format(self, value: float | None) -> str:
        if value is None or not math.isfinite(value):
            return "n/a"
        return f"{value * self.scale:.{self.decimals}f}"


METRICS: dict[str, dict[str, MetricFormat]] = {
    "drive": {
        "mtta_at_05": MetricFormat("mTTA@0.5 (s)"),
        "ap": MetricFormat("AP (%)", 100, 2),
        "precision_at_05": MetricFormat("P@0.5 (%)", 100, 2),
        "recall_at_05": MetricFormat("R@0.5 (%)", 100, 2),
        "v_auc": MetricFormat("v-AUC", 1, 4),
        "f_auc": MetricFormat("f-AUC", 1, 4),
        "fixation_distance": MetricFormat("fixation distance (px)", 1, 2),
        "fixation_distance_480x640": MetricFormat("fixation distance at 480x640 (px)", 1, 2),
    },
    "classic": {
        "ap": MetricFormat("AP (%)", 100, 2),
        "mtta": MetricFormat("mTTA (s)"),
        "tta_r80": MetricFormat("TTA@R80 (s)"),
        "precision_at_05": MetricFormat("P@0.5 (%)", 100, 2),
        "recall_at_05": MetricFormat("R@0.5 (%)", 100, 2),
        "tta_at_05": MetricFormat("TTA@0.5 (s)"),
    },
    "strict": {
        "far_bound": MetricFormat("false-alarm bound (%)", 100, 0),
        "threshold": MetricFormat("threshold", 1, 4),
        "far": MetricFormat("false-alarm clips (%)", 100, 2),
        "recall": MetricFormat("recall before contact (%)", 100, 2),
        "mtta": MetricFormat("mTTA (s)"),
    },
    "attention": {
        "hazard_ratio": MetricFormat("attention on the hazard (x chance)", 1, 2),
    },
    "negatives": {
        "plain_share": MetricFormat("plain drives that alarm (%)", 100, 2),
        "plain_max": MetricFormat("plain drives' highest score", 1, 3),
        "stop_share": MetricFormat("plain drives that brake hard: alarm (%)", 100, 2),
        "stop_max": MetricFormat("plain drives that brake hard: highest score", 1, 3),
        "near_miss_share": MetricFormat("near misses that alarm (%)", 100, 2),
        "near_miss_max": MetricFormat("near misses' highest score", 1, 3),
    },
    "phases": {
        "accident_ambiguous": MetricFormat("accidents, shared manoeuvre: mean peak", 1, 3),
        "accident_committed": MetricFormat("accidents, committed: mean peak", 1, 3),
        "accident_contact": MetricFormat("accidents, contact on: mean peak", 1, 3),
        "near_miss_ambiguous": MetricFormat("near misses, shared manoeuvre: mean peak", 1, 3),
        "near_miss_aborted": MetricFormat("near misses, after turning away: mean peak", 1, 3),
        "plain_quiet": MetricFormat("plain drives: mean peak", 1, 3),
        "stop_quiet": MetricFormat("plain drives that brake hard: mean peak", 1, 3),
    },
}
"""Protocol -> metric key (the JSON schema) -> display format, in table order."""

PROTOCOL_TITLES = {
    "drive": "DRIVE protocol (DRIVE's final test; the thesis' Table 5.1)",
    "classic": "Classic protocol (DSA / UString / DRIVE evaluation_accident: steps before the accident)",
    "strict": "Strict protocol (drivex: recall and TTA at the lowest threshold where at most 10 % of the "
              "non-accident clips ever alarm)",
    "attention": "Attention",
    "negatives": "Harmless clips that ever reach 0.5, by kind (drivex's synthetic benchmark)",
    "phases": "Mean peak score by phase (drivex's synthetic benchmark; phases of `drivex oracle`)",
}

BASELINE_TITLES = {"random": "random", "all_positive": "all positive", "all_negative": "all negative"}


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub Markdown table; the first column left-aligned, the others right-aligned."""
    align = [":---"] + ["---:"] * (len(header) - 1)
    lines = [header, align, *rows]
    return "\n".join("| " + " | ".join(cells) + " |" for cells in lines)


def text_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A plain fixed-width table for the terminal."""
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header))]

    def line(cells: Sequence[str]) -> str:
        padded = (c.ljust(w) if k == 0 else c.rjust(w) for k, (c, w) in enumerate(zip(cells, widths, strict=True)))
        return "  ".join(padded)

    return "\n".join([line(header), line(["-" * w for w in widths]), *(line(r) for r in rows)])


def protocol_rows(protocol: str, columns: Mapping[str, Mapping[str, float | None]]) -> list[list[str]]:
    """Rows (one per metric) of formatted values, one column per entry of ``columns`` (name -> metrics)."""
    return [[fmt.label, *(fmt.format(metrics.get(key)) for metrics in columns.values())]
            for key, fmt in METRICS[protocol].items()]
