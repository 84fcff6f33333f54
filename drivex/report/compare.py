"""A comparison table of several runs: metrics as rows, runs as columns (the thesis' Table 5.1 shape).

Input is ``{column name: metrics dict}`` in the ``metrics.json`` schema (``{"drive": {...}, "classic":
{...}}``); a protocol or metric a run lacks shows as ``n/a`` (Markdown) / ``null`` (JSON), except that a row
of the false alarms or phases of a kind of clip no run's benchmark held is left out. A column may
also be a list of metrics dicts, e.g. one setting trained with several seeds: it shows their mean and
their range (min-max), because one run of a short RL budget says little on its own.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from drivex.errors import DataError
from drivex.io.atomic import atomic_open, write_json
from drivex.report.tables import METRICS, PROTOCOL_TITLES, MetricFormat, markdown_table

RunMetrics = Mapping[str, Mapping[str, float | None]]
_BY_BENCHMARK = ("negatives", "phases")
"""Sections whose metrics exist only where a benchmark holds that kind of clip: a row no run has is left out."""
Spread = tuple[float, float, int]
"""(min, max, number of runs with a value) of a column that groups several runs."""


@dataclass(frozen=True)
class ComparisonTable:
    """Rows ``(protocol, metric)``, columns run names, ``values[row][column]`` (None where missing).

    A column grouping several runs holds their mean, and ``spread[row][column]`` their (min, max, n);
    ``spread`` is None in the cells of single-run columns.
    """

    runs: tuple[str, ...]
    rows: tuple[tuple[str, str], ...]
    values: tuple[tuple[float | None, ...], ...]
    spread: tuple[tuple[Spread | None, ...], ...]
    runs_per_column: tuple[int, ...]

    def to_json(self) -> dict:
        """``{"runs": [...], "runs_per_column": {...}, "rows": [{"protocol", "metric", "values", "spread"}]}``.

        ``values`` maps each column to its value (the mean for grouped columns); ``spread`` maps grouped
        columns to ``{"min", "max", "n"}``.
        """
        rows = []
        for (p, m), vals, spreads in zip(self.rows, self.values, self.spread, strict=True):
            row = {"protocol": p, "metric": m, "values": dict(zip(self.runs, vals, strict=True))}
            grouped = {run: {"min": s[0], "max": s[1], "n": s[2]}
                       for run, s in zip(self.runs, spreads, strict=True) if s is not None}
            if grouped:
                row["spread"] = grouped
            rows.append(row)
        return {"runs": list(self.runs), "runs_per_column": dict(zip(self.runs, self.runs_per_column, strict=True)),
                "rows": rows}

    def to_markdown(self) -> str:
        """One Markdown table per protocol present, metrics as rows and runs as columns."""
        header = ["metric", *(run if n == 1 else f"{run} (mean of {n}, min-max)"
                              for run, n in zip(self.runs, self.runs_per_column, strict=True))]
        parts = []
        for protocol in dict.fromkeys(p for p, _ in self.rows):
            lines = []
            for (p, key), vals, spreads in zip(self.rows, self.values, self.spread, strict=True):
                if p == protocol:
                    fmt = METRICS[p][key]
                    lines.append([fmt.label, *(_cell(fmt, v, s, n) for v, s, n in
                                               zip(vals, spreads, self.runs_per_column, strict=True))])
            parts += [f"### {PROTOCOL_TITLES.get(protocol, protocol)}", "", markdown_table(header, lines), ""]
        return "\n".join(parts).rstrip() + "\n"


def comparison_table(runs: Mapping[str, RunMetrics | Sequence[RunMetrics]]) -> ComparisonTable:
    """Build the table; protocols in drivex's order, only those at least one run has.

    A column given a sequence of metrics dicts shows their mean and spread (missing values are skipped).
    """
    if not runs:
        raise DataError("nothing to compare: no run given")
    names = tuple(runs)
    groups = {n: [m] if isinstance(m, Mapping) else list(m) for n, m in runs.items()}
    if any(not g for g in groups.values()):
        raise DataError("a comparison column has no runs")
    present = [p for p in METRICS if any(p in m for g in groups.values() for m in g)]
    if not present:
        raise DataError(f"no run has metrics of a known protocol ({', '.join(METRICS)})")
    rows = tuple((p, key) for p in present for key in METRICS[p]
                 if p not in _BY_BENCHMARK or any(key in (m.get(p) or {}) for g in groups.values() for m in g))
    cells = [[_summarise([_get(m, p, key) for m in groups[n]]) for n in names] for p, key in rows]
    return ComparisonTable(names, rows, tuple(tuple(v for v, _ in row) for row in cells),
                           tuple(tuple(s if len(groups[n]) > 1 else None for n, (_, s) in zip(names, row, strict=True))
                                 for row in cells),
                           tuple(len(groups[n]) for n in names))


def _summarise(values: Sequence[float | None]) -> tuple[float | None, Spread | None]:
    """(mean, (min, max, n)) of the values that exist; (None, None) if none does."""
    have = [v for v in values if v is not None and math.isfinite(v)]
    if not have:
        return None, None
    return sum(have) / len(have), (min(have), max(have), len(have))


def _cell(fmt: MetricFormat, value: float | None, spread: Spread | None, runs: int) -> str:
    """``mean (min-max)``, with ``n=k`` when only k of the column's runs have the value."""
    if spread is None or value is None:
        return fmt.format(value)
    fewer = f", n={spread[2]}" if spread[2] < runs else ""
    return f"{fmt.format(value)} ({fmt.format(spread[0])}-{fmt.format(spread[1])}{fewer})"


def load_metrics(path: str | Path) -> RunMetrics:
    """Read one ``metrics.json``; raises :class:`DataError` if it is missing or not that schema."""
    path = Path(path)
    if path.is_dir():
        inside = path / "metrics.json"
        raise DataError("is a folder; give its metrics.json" + (f" ({inside})" if inside.is_file() else ""), path)
    if not path.is_file():
        raise DataError("metrics file not found", path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DataError(f"not a JSON file ({e})", path) from None
    if not isinstance(data, dict) or not any(p in data for p in METRICS):
        raise DataError(f"not a drivex metrics.json: expected an object with {' or '.join(METRICS)}", path)
    for protocol, metrics in data.items():
        if protocol in METRICS and not isinstance(metrics, dict):
            raise DataError(f"'{protocol}' must be an object of metric values", path)
        for key in METRICS.get(protocol, ()):
            value = metrics.get(key)
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
                raise DataError(f"'{protocol}.{key}' must be a number or null, got {json.dumps(value)[:40]}", path)
    return data


def run_names(paths: list[Path], names: list[str]) -> list[str]:
    """Explicit ``names`` (a name given to several files groups them into one column) or, by default,
    each metrics file's folder name, made unique."""
    if names and len(names) != len(paths):
        raise DataError(f"--names gives {len(names)} names for {len(paths)} metrics files")
    return list(names) if names else unique_names([p.resolve().parent.name or p.stem for p in paths])


def unique_names(names: list[str]) -> list[str]:
    """``a, a, b`` -> ``a, a-2, b``."""
    seen: dict[str, int] = {}
    unique = []
    for name in names:
        seen[name] = seen.get(name, 0) + 1
        unique.append(name if seen[name] == 1 else f"{name}-{seen[name]}")
    return unique


def grouped_columns(labels: Sequence[str], metrics: Sequence[RunMetrics]) -> dict[str, RunMetrics | list[RunMetrics]]:
    """One column per distinct label, in first-seen order; a label given to several runs groups them."""
    groups: dict[str, list[RunMetrics]] = {}
    for label, m in zip(labels, metrics, strict=True):
        groups.setdefault(label, []).append(m)
    return {label: g[0] if len(g) == 1 else g for label, g in groups.items()}


def write_comparison(out_dir: str | Path, table: ComparisonTable) -> tuple[Path, Path]:
    """Write ``compare.md`` and ``compare.json`` atomically into ``out_dir``."""
    out = Path(out_dir)
    md, js = out / "compare.md", out / "compare.json"
    with atomic_open(md, "w", encoding="utf-8") as f:
        f.write("# Comparison\n\n" + table.to_markdown())
    write_json(js, table.to_json())
    return md, js


def _get(metrics: RunMetrics, protocol: str, key: str) -> float | None:
    value = metrics.get(protocol, {}).get(key)
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None
