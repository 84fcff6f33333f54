"""A comparison table of several runs: metrics as rows, runs as columns (the thesis' Table 5.1 shape).

Input is ``{run_name: metrics dict}`` in the ``metrics.json`` schema (``{"drive": {...}, "classic":
{...}}``); a protocol or metric a run lacks shows as ``n/a`` (Markdown) / ``null`` (JSON).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from drivex.errors import DataError
from drivex.io.atomic import atomic_open, write_json
from drivex.report.tables import METRICS, PROTOCOL_TITLES, markdown_table, protocol_rows

RunMetrics = Mapping[str, Mapping[str, float | None]]


@dataclass(frozen=True)
class ComparisonTable:
    """Rows ``(protocol, metric)``, columns run names, ``values[row][column]`` (None where missing)."""

    runs: tuple[str, ...]
    rows: tuple[tuple[str, str], ...]
    values: tuple[tuple[float | None, ...], ...]
    runs_metrics: Mapping[str, RunMetrics]

    def to_json(self) -> dict:
        """``{"runs": [...], "rows": [{"protocol", "metric", "values": {run: value}}]}``."""
        return {"runs": list(self.runs),
                "rows": [{"protocol": p, "metric": m, "values": dict(zip(self.runs, vals, strict=True))}
                         for (p, m), vals in zip(self.rows, self.values, strict=True)]}

    def to_markdown(self) -> str:
        """One Markdown table per protocol present, metrics as rows and runs as columns."""
        parts = []
        for protocol in dict.fromkeys(p for p, _ in self.rows):
            columns = {run: self.runs_metrics[run].get(protocol, {}) for run in self.runs}
            parts += [f"### {PROTOCOL_TITLES.get(protocol, protocol)}", "",
                      markdown_table(["metric", *self.runs], protocol_rows(protocol, columns)), ""]
        return "\n".join(parts).rstrip() + "\n"


def comparison_table(runs: Mapping[str, RunMetrics]) -> ComparisonTable:
    """Build the table; protocols in drivex's order, only those at least one run has."""
    if not runs:
        raise DataError("nothing to compare: no run given")
    names = tuple(runs)
    present = [p for p in METRICS if any(p in m for m in runs.values())]
    if not present:
        raise DataError(f"no run has metrics of a known protocol ({', '.join(METRICS)})")
    rows = tuple((p, key) for p in present for key in METRICS[p])
    values = tuple(tuple(_get(runs[n], p, key) for n in names) for p, key in rows)
    return ComparisonTable(names, rows, values, runs)


def load_metrics(path: str | Path) -> RunMetrics:
    """Read one ``metrics.json``; raises :class:`DataError` if it is missing or not that schema."""
    path = Path(path)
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
    return data


def run_names(paths: list[Path], names: list[str]) -> list[str]:
    """Explicit ``names`` or, by default, each metrics file's folder name (made unique)."""
    if names and len(names) != len(paths):
        raise DataError(f"--names gives {len(names)} names for {len(paths)} metrics files")
    chosen = names or [p.resolve().parent.name or p.stem for p in paths]
    seen: dict[str, int] = {}
    unique = []
    for name in chosen:
        seen[name] = seen.get(name, 0) + 1
        unique.append(name if seen[name] == 1 else f"{name}-{seen[name]}")
    return unique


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
