"""The sweep summary's overall measure (speed, level and stability in one number)."""

import numpy as np
import pytest

from homing_jax.io.summary import overall_measure, summarize


def test_known_answers():
    m = overall_measure(np.array([[0.0, 1.0, 1.0, 1.0]]))
    assert m["auc"] == pytest.approx(0.75) and m["jitter"] == pytest.approx(1 / 3)
    assert m["overall"] == pytest.approx(0.75 - 1 / 3)
    assert overall_measure(np.array([[0.5]]))["jitter"] == 0.0


def test_orders_speed_level_and_stability():
    fast = overall_measure(np.array([[0.0, 0.5, 0.5, 0.5, 0.5]]))["overall"]
    slow = overall_measure(np.array([[0.0, 0.0, 0.0, 0.5, 0.5]]))["overall"]
    high = overall_measure(np.array([[0.0, 0.6, 0.6, 0.6, 0.6]]))["overall"]
    shaky = overall_measure(np.array([[0.0, 0.7, 0.3, 0.7, 0.3]]))["overall"]  # same mean
    assert high > fast > slow and fast > shaky


def test_in_every_summary():
    y = np.array([[0.0, 0.2, 0.4], [0.0, 0.4, 0.4]])
    row = summarize({"eval/s": y, "iteration": np.array([[1.0, 2.0, 3.0]] * 2)}, "eval/s", 1, 3)
    assert row["overall"] == pytest.approx(overall_measure(y)["overall"])
    assert row["auc"] == pytest.approx(y.mean())
