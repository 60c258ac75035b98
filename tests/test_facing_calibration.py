"""Facing calibration search: known answers on a tiny grid, the picking rule, the calibrations."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from homing_jax.experiments.facing import calibration as C
from homing_jax.experiments.facing import protocol as E
from homing_jax.experiments.facing.cache import cached_table
from homing_jax.sim.robot import DriveHyper
from homing_jax.tasks import facing as F

LEGACY = F.calibration("legacy_noise_free")
# Noise free, so one episode per start is exact; top_k covers every member, so the three
# stages share one compiled program per family.
TINY = C.CalibrationGrid(
    thresholds=(LEGACY.threshold,),
    noise_w=(0.0,),
    slow_below=(0.3, 0.7),
    b2_levels=(0.0, 0.2, 1.0),
    select_repeats=1,
    score_repeats=1,
    top_k=12,
)


@pytest.fixture(scope="module")
def table():
    return cached_table()


@pytest.fixture(scope="module")
def tiny_rows(table):
    return C.calibration_table(jax.random.PRNGKey(0), table, TINY)


def test_legacy_zone(table):
    # on the interpolated table (what table_move judges); the 0.25-deg grid rows: -3.0..3.25
    assert C.rewarded_zone_deg(table, LEGACY.threshold) == (-3.23, 3.49)
    assert C.rewarded_zone_deg(table, 1.48) == (-1.3, 1.53)  # a higher threshold narrows it
    assert C.peak_score(table) == pytest.approx(1.522, abs=1e-3)
    assert np.isnan(C.rewarded_zone_deg(table, 2.0)[0])  # nothing passes


def test_family_members():
    assert C.family_members("rule3", TINY).tolist() == [[0.0], [1.0]]
    assert C.family_members("rule5", TINY).shape == (4, 2)
    over = C.family_members("overshoot5", TINY)
    assert over.shape == (12, 3) and np.all(over[:, 1] <= over[:, 0])  # slow_above <= fast
    with pytest.raises(KeyError, match="rule3"):
        C.family_members("nope", TINY)


def test_tiny_search_known_answers(table, tiny_rows):
    (row,) = tiny_rows
    assert (row["zone_lo_deg"], row["zone_hi_deg"]) == (-3.23, 3.49)
    assert row["rule3"] == pytest.approx(6 / 42) and row["rule3_se"] == 0.0
    assert row["rel_err3"] == pytest.approx((6 / 42) / 0.138 - 1.0, abs=1e-6)
    # each family's best is at least as good as every fixed rule policy of facing_eval
    hyper = F.FacingHyper(threshold=LEGACY.threshold, drive=DriveHyper())
    fixed = {
        "rule3": [E.rule_policy(3, threshold=LEGACY.threshold)],
        "rule5": [E.rule_policy(5, s, LEGACY.threshold) for s in (0.3, 0.7)],
        "overshoot5": [E.overshoot_policy(threshold=LEGACY.threshold)],
    }
    key = jax.random.PRNGKey(1)
    for family, policies in fixed.items():
        scores = [float(E.evaluate(key, p, table, hyper)["success"]) for p in policies]
        assert row[family] >= max(scores) - 1e-6, family
    assert row["rule5"] == pytest.approx(30 / 42)  # slow_below 0.7: the documented 0.714
    assert row["rule5_params"]["slow_below"] == 0.7


def test_overshoot_policy_acts_by_centre_stripe():
    pol = E.overshoot_policy(fast_above=0.3, slow_above=0.05, threshold=1.4)
    # retinas of the table at yaw +14 (B2 0.34: fast), +20 (0.086: slow), +26 (0: fast), 0
    assert int(pol(jnp.array([0.0, 0.34, 0.848]))) == 0  # target right: fast right
    assert int(pol(jnp.array([0.0, 0.086, 0.594]))) == 3  # slow right (the correction)
    assert int(pol(jnp.array([0.336, 0.0, 0.0]))) == 1  # target far left: fast left
    assert int(pol(jnp.array([0.445, 0.898, 0.445]))) == F.STOP
    assert int(pol(jnp.zeros(3))) == 0  # blind: the blind action


def test_stderr_numbers():
    p = jnp.full((42,), 0.5)
    se = float(E.success_stderr(p, 100))
    assert se == pytest.approx(np.sqrt(42 * 0.25 * 100 / 99 / 100) / 42)
    assert float(E.success_stderr(jnp.ones(42), 100)) == 0.0
    assert E.eval_repeats(0.0) == 1 and E.eval_repeats(0.03) == 256


def _row(t, w, s3, s5):
    return {
        "threshold": t,
        "noise_w": w,
        "peak_margin": 1.522 - t,
        "rel_err3": s3 / 0.138 - 1,
        "rel_err5": s5 / 0.39 - 1,
    }


def test_pick_rule():
    rows = [
        _row(1.40, 0.0, 0.143, 0.55),  # 5-action score far off
        _row(1.46, 0.03, 0.15, 0.40),  # within: worst error 8.7 %
        _row(1.47, 0.03, 0.14, 0.38),  # within: worst error 2.6 %
        _row(1.48, 0.02, 0.14, 0.38),  # the same worst error with less noise: chosen
        _row(1.50, 0.01, 0.138, 0.39),  # exact, but 0.022 below the peak: excluded
    ]
    assert C.pick(rows) is rows[3]
    assert C.pick(rows[:3]) is rows[2]
    assert C.pick(rows, min_margin=0.0) is rows[4]
    assert C.pick(rows[:1]) is None
    assert C.closest(rows[:1]) is rows[0]


def test_calibrations_selectable():
    assert set(F.CALIBRATIONS) == {
        "paper_rule", "paper_rule_narrow", "paper_rule_wide", "paper2", "legacy_noise_free"
    }  # fmt: skip
    # the robustness neighbours: one noise step (0.01) and one table row of zone either side
    narrow, wide = F.calibration("paper_rule_narrow"), F.calibration("paper_rule_wide")
    assert (narrow.train_noise_w, wide.train_noise_w) == (0.08, 0.10)
    assert narrow.threshold > 1.4 > wide.threshold
    rule = F.calibration("paper_rule")  # the paper's threshold, one noise for data and test
    assert rule.threshold == 1.4 and rule.eval_noise_w == rule.train_noise_w
    assert float(F.task_hyper("paper_rule").drive.noise_w) == rule.train_noise_w
    assert F.FacingHyper().threshold == F.calibration().threshold
    h = E.eval_hyper("legacy_noise_free")
    assert float(h.threshold) == 1.4 and float(h.drive.noise_w) == 0.0
    assert float(F.task_hyper("paper2").threshold) == F.CALIBRATIONS["paper2"].threshold
    with pytest.raises(KeyError, match="paper2"):
        F.calibration("nope")
