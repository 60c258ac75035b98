"""Paired comparisons of two settings: the 95 % t interval and the two-sided t-test p of
per-unit differences (units: seeds, or sample sets), as the study scripts report them."""

from __future__ import annotations

import numpy as np


def t_interval(x, level: float = 0.95) -> tuple[float, float, float]:
    """``(mean, lo, hi)``: the mean of ``x`` and its two-sided ``level`` t interval (a single
    value: the interval is that value)."""
    from scipy import stats

    x = np.asarray(x, np.float64).reshape(-1)
    m = float(x.mean())
    if len(x) < 2:
        return m, m, m
    h = float(stats.t.ppf(0.5 + level / 2, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x)))
    return m, m - h, m + h


def t_test_p(d) -> float:
    """Two-sided one-sample t-test p of the differences ``d`` against 0 (1.0 for fewer than two
    values or no spread)."""
    from scipy import stats

    d = np.asarray(d, np.float64).reshape(-1)
    if len(d) < 2 or d.std() == 0:
        return 1.0
    return float(stats.ttest_1samp(d, 0.0).pvalue)
