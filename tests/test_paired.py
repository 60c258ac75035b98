"""The paired statistics the study scripts share (``homing_jax/io/paired.py``): known answers."""

import numpy as np
import pytest

from homing_jax.io.paired import t_interval, t_test_p


def test_t_interval_known_answer():
    m, lo, hi = t_interval([1.0, 2.0, 3.0])
    # mean 2, sd 1, n 3: half-width t(0.975, 2) / sqrt(3) = 4.302653 / 1.732051
    assert m == 2.0
    assert hi - m == pytest.approx(2.484138, abs=1e-5) and m - lo == pytest.approx(hi - m)
    assert t_interval([0.5]) == (0.5, 0.5, 0.5)  # one unit: no interval
    assert t_interval([1.0, 2.0, 3.0], level=0.5)[2] - 2.0 < 1.0  # a narrower level


def test_t_test_p_known_answer():
    # t = 2 / (1 / sqrt(3)) = 3.4641 with 2 degrees of freedom: p = 0.07418
    assert t_test_p([1.0, 2.0, 3.0]) == pytest.approx(0.07418, abs=1e-4)
    assert t_test_p([0.3, 0.3]) == 1.0 and t_test_p([1.0]) == 1.0  # no spread, one value
    d = np.random.default_rng(0).normal(0.5, 0.1, 12)
    assert t_test_p(d) < 1e-6 < t_test_p(d - d.mean())
