"""The Wilson interval of a rate."""

import math

import pytest

from multipark.metrics.interval import rate_text, wilson


def test_wilson_matches_the_textbook_values():
    lo, hi = wilson(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-4) and hi == pytest.approx(0.5962, abs=1e-4)
    lo, hi = wilson(0, 10)  # the normal approximation would give [0, 0]
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson(10, 10)
    assert hi == pytest.approx(1.0) and lo == pytest.approx(0.7225, abs=1e-4)


def test_wilson_narrows_with_more_scenes_and_refuses_impossible_counts():
    assert wilson(100, 200)[1] - wilson(100, 200)[0] < wilson(50, 100)[1] - wilson(50, 100)[0]
    assert all(math.isnan(v) for v in wilson(0, 0))
    with pytest.raises(ValueError):
        wilson(11, 10)


def test_rate_text():
    assert rate_text(50, 100) == "0.50 [0.40, 0.60]"
    assert rate_text(0, 0) == "–"
