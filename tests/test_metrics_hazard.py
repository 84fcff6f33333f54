"""Attention on the hazard box, in map coordinates, with missing boxes skipped."""

import math

import numpy as np
import pytest

from drivex.metrics.hazard import box_coverage, hazard_attention, hazard_ratio


def test_uniform_attention_is_chance():
    assert hazard_ratio(np.ones((6, 8)), (100, 50, 300, 200), (800, 300)) == pytest.approx(1.0)


def test_all_mass_inside_the_box_scales_with_the_frame_share():
    attention = np.zeros((6, 8))
    attention[0:3, 0:4] = 1.0  # the top-left quarter of the map
    # The box covers the top-left quarter of a 1600x600 frame -> map cells [0:3, 0:4].
    assert hazard_ratio(attention, (0, 0, 800, 300), (1600, 600)) == pytest.approx(4.0)


def test_partial_cells_count_by_area():
    coverage = box_coverage((0, 0, 150, 100), (2, 2), (200, 200))
    assert coverage.tolist() == [[1.0, 0.5], [0.0, 0.0]]


def test_steps_without_box_are_skipped():
    maps = np.ones((3, 4, 4))
    result = hazard_attention(maps, [None, (0, 0, 10, 10), None], (20, 20))
    assert result.n_scored == 1 and result.mean == pytest.approx(1.0)
    assert math.isnan(result.per_step[0]) and math.isnan(result.per_step[2])
    assert math.isnan(hazard_attention(maps, [None] * 3, (20, 20)).mean)
