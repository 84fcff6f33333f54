"""The attention bench returns measured numbers with the documented keys."""

from __future__ import annotations

from drivex.attention.bench import bench_attention, format_bench


def test_bench_reports_lite():
    result = bench_attention(models=("lite",), batches=(1, 2), repeats=1)
    entry = result["lite"]
    assert entry["input_shape"] == [240, 320]
    assert entry["ms_batch1"] > 0 and entry["fovea_ms_batch2"] > 0
    assert entry["gflops_batch2"] == 2 * entry["gflops_batch1"] == 2 * entry["gflops_per_frame"]
    assert "lite 240x320" in format_bench(result)
