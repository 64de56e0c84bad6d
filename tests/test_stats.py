"""sim.stats: the Wilson score interval against textbook values."""

from __future__ import annotations

import numpy as np
import pytest

from sim.stats import wilson_interval


def test_wilson_interval_against_textbook_values():
    # 95 % Wilson intervals: 0, 5, 10 of 10, and Newcombe's (1998, Table I) four examples
    lo, hi = wilson_interval([0, 5, 10, 81, 15, 0, 1], [10, 10, 10, 263, 148, 20, 29])
    expected = [(0.0, 0.2775), (0.2366, 0.7634), (0.7225, 1.0), (0.2553, 0.3662),
                (0.0624, 0.1605), (0.0, 0.1611), (0.0061, 0.1718)]
    assert np.column_stack([lo, hi]) == pytest.approx(np.array(expected), abs=1e-4)
    assert lo[0] == 0.0 and hi[2] == 1.0  # exactly, not to rounding
    # vectorised with broadcasting; a wider z gives a wider interval; no trials: NaN
    lo2, hi2 = wilson_interval(np.array([[1, 2], [3, 4]]), 4, z=2.5758)
    assert lo2.shape == (2, 2) and (hi2 - lo2 > 0).all()
    assert (hi2 - lo2)[0, 1] > np.subtract(*wilson_interval(2, 4)[::-1])
    assert np.isnan(wilson_interval(0, 0)).all()
    with pytest.raises(ValueError):
        wilson_interval(5, 4)
    with pytest.raises(ValueError):
        wilson_interval(-1, 4)
