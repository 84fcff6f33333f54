"""report.md, its figures, the faithfulness hook and the comparison table."""

import numpy as np
import pytest

from drivex.metrics.evaluation import evaluate
from drivex.metrics.results import EvalResults
from drivex.report.compare import comparison_table
from drivex.report.plots import FaithfulnessCurves
from drivex.report.report import ExtraSection, write_report

PNG = b"\x89PNG\r\n\x1a\n"


def tiny_results(with_fixations=True):
    scores = np.array([[0.1, 0.4, 0.8, 0.9], [0.2, 0.1, 0.3, 0.2], [0.3, 0.6, 0.7, 0.9]], dtype=np.float32)
    fix = np.full((3, 4, 2), 50.0, dtype=np.float32) if with_fixations else None
    return EvalResults(scores, np.array([1, 0, 1]), np.array([2 / 6, -1 / 6, 3 / 6]),
                       None if fix is None else fix + 3, fix)


def test_write_report_with_extras(tmp_path):
    results = tiny_results()
    evaluation = evaluate(results, 6.0)
    k = np.linspace(0, 1, 11)
    faith = FaithfulnessCurves(k, 1 - k, k, label="fused", reference={"random": (1 - k / 2, k / 2)})
    files = write_report(tmp_path, results, evaluation, faithfulness=faith,
                         extra_sections=[ExtraSection("Notes", "Trained 3 epochs.")])
    md = files.report.read_text()
    assert "| metric | model | random | all positive | all negative |" in md
    assert "## Faithfulness of the attention" in md and "## Notes" in md and "Trained 3 epochs." in md
    assert set(files.figures) == {"pr_drive", "pr_classic", "tta_recall", "timelines", "fixation_errors",
                                  "faithfulness"}
    for path in files.figures.values():
        assert path.read_bytes()[:8] == PNG
        assert f"]({path.name})" in md


def test_report_without_fixations_or_classic(tmp_path):
    results = tiny_results(with_fixations=False)
    files = write_report(tmp_path, results, evaluate(results, 6.0, protocols=("drive",)))
    assert set(files.figures) == {"pr_drive", "timelines"}
    assert "n/a" in files.report.read_text()  # fixation distance without fixations


def test_comparison_table_rows_and_missing_values():
    a = {"drive": {"ap": 0.5, "mtta_at_05": 1.0}, "classic": {"ap": 0.25}}
    b = {"drive": {"ap": 0.75}}
    table = comparison_table({"a": a, "b": b})
    assert table.runs == ("a", "b")
    row = table.rows.index(("drive", "ap"))
    assert table.values[row] == (0.5, 0.75)
    assert table.values[table.rows.index(("classic", "ap"))] == (0.25, None)
    md = table.to_markdown()
    assert "| AP (%) | 50.00 | 75.00 |" in md and "| AP (%) | 25.00 | n/a |" in md


def test_comparison_table_groups_seeds_into_mean_and_range():
    seeds = [{"drive": {"ap": 0.4, "f_auc": 0.8}}, {"drive": {"ap": 0.6, "f_auc": None}}, {"drive": {"ap": 0.8}}]
    table = comparison_table({"TD3": seeds, "SL": {"drive": {"ap": 0.5}}})
    assert table.runs_per_column == (3, 1)
    row = table.rows.index(("drive", "ap"))
    assert table.values[row][0] == pytest.approx(0.6) and table.values[row][1] == 0.5
    assert table.spread[row] == ((0.4, 0.8, 3), None)
    f_auc = table.rows.index(("drive", "f_auc"))
    assert table.values[f_auc] == (0.8, None) and table.spread[f_auc] == ((0.8, 0.8, 1), None)  # missing skipped
    md = table.to_markdown()
    assert "| metric | TD3 (mean of 3, min-max) | SL |" in md
    assert "| AP (%) | 60.00 (40.00-80.00) | 50.00 |" in md
    assert "| f-AUC | 0.8000 (0.8000-0.8000, n=1) | n/a |" in md
    js = table.to_json()
    assert js["runs_per_column"] == {"TD3": 3, "SL": 1}
    assert js["rows"][row]["spread"] == {"TD3": {"min": 0.4, "max": 0.8, "n": 3}}
