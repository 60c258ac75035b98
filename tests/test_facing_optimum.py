"""Exact protocol scores, optimal reactive policies and the data ceiling of the facing task."""

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from homing_jax.experiments.facing import ceiling as Cl
from homing_jax.experiments.facing import optimum as O
from homing_jax.experiments.facing import protocol as E
from homing_jax.experiments.facing.cache import cached_table
from homing_jax.experiments.facing.calibration import rewarded_zone_deg
from homing_jax.sim.robot import DriveHyper
from homing_jax.tasks import facing as F
from homing_jax.types import Transition

LEGACY = F.calibration("legacy_noise_free")


@pytest.fixture(scope="module")
def table():
    return cached_table()


def _row_policy(table, policy):
    return np.asarray(jax.vmap(policy)(table.retina))


def test_exact_score_known_answer(table):
    # noise free, the paper's threshold: rule3 scores 6/42 (docs/facing.md, by hand)
    model = O.GridModel(table, LEGACY.threshold, 0.0)
    rule3 = _row_policy(table, E.rule_policy(3, threshold=LEGACY.threshold))
    assert O.exact_score(model, rule3) == pytest.approx(6 / 42, abs=1e-9)
    always_stop = np.full(model.n, F.STOP)
    # starts inside the zone [-3.23, +3.49] deg: 0 (twice), +2, -2
    assert O.exact_score(model, always_stop) == pytest.approx(4 / 42, abs=1e-9)
    with pytest.raises(ValueError, match="one action per table row"):
        O.exact_score(model, rule3[:-1])


def test_kernel_is_the_turn_noise(table):
    model = O.GridModel(table, 1.4, 0.09)
    offsets, probs = model.kernels[1]  # turn-left, +34 deg
    deg = offsets * model.step_deg
    assert probs.sum() == pytest.approx(1.0)
    assert np.sum(probs * deg) == pytest.approx(34.0, abs=1e-3)
    sd = np.sqrt(np.sum(probs * (deg - 34.0) ** 2))
    assert sd == pytest.approx(0.09 * 34.0, rel=0.02)  # + the grid's 0.25/sqrt(12) deg


def test_optimum_matches_protocol_and_bound(table):
    thr, noise = 1.48, 0.02  # paper2's zone: a few seconds
    model = O.GridModel(table, thr, noise)
    acts = (0, 1, 2)
    pol, info = O.optimal_policy(model, acts, gammas=(0.9,))
    assert info["score"] >= info["seed_score"] - 1e-12  # improvement never loses
    assert info["score"] <= O.informed_bound(model, acts) + 1e-12
    rule3 = _row_policy(table, E.rule_policy(3, threshold=thr))
    assert info["score"] >= O.exact_score(model, rule3)
    # the Monte Carlo protocol (continuous yaw) agrees with the grid within a few errors
    hyper = F.FacingHyper(threshold=thr, drive=DriveHyper(noise_w=noise))
    m = E.evaluate_plan(jax.random.PRNGKey(0), jnp.asarray(pol), table, hyper, repeats=64)
    se = float(E.success_stderr(m["per_start"], 64))
    assert abs(float(m["success"]) - info["score"]) < 4 * se + 0.01


def _all_moves(table, threshold):
    """Every table row x action once, noise free (a complete, exact sample set)."""
    n = table.retina.shape[0]
    rows = np.repeat(np.arange(n), 5)
    acts = np.tile(np.arange(5), n)
    yaw = np.asarray(table.yaw0_rad) + rows * np.asarray(table.step_rad)
    hyper = F.FacingHyper(threshold=threshold, drive=DriveHyper(noise_w=0.0))
    _, nxt, r = jax.vmap(lambda y, a: F.table_move(jax.random.PRNGKey(0), table, y, a, hyper))(
        jnp.asarray(yaw, jnp.float32), jnp.asarray(acts)
    )
    obs = np.asarray(table.retina)[rows]
    return Transition(
        obs=obs,
        action=acts,
        reward=np.asarray(r),
        next_obs=np.asarray(nxt),
        terminated=np.asarray(r) > 0,
        truncated=np.zeros(len(acts), bool),
    )


def test_ceiling_known_answers(table):
    full = _all_moves(table, LEGACY.threshold)
    model = O.GridModel(table, LEGACY.threshold, 0.0)
    c5 = Cl.data_ceiling(table, full, LEGACY.threshold, 0.0, (0, 1, 2, 3, 4), bins_deg=(0.25,))
    # complete noise-free data at the grid's resolution: the empirical MDP is the true one
    vi = O.vi_policy(model, (0, 1, 2, 3, 4), int(c5["policy"][model.blind][0]), 0.9)
    assert c5["ceiling"] == pytest.approx(O.exact_score(model, vi), abs=1e-9)
    assert c5["ceiling"] > 0.9 and c5["rewarded"] == int(model.good.sum())
    # no rewarded sample: every fitted Q is zero, the greedy policy never stops
    none = dataclasses.replace(
        full, reward=np.zeros_like(full.reward), next_obs=np.zeros_like(full.next_obs)
    )
    c0 = Cl.data_ceiling(table, none, LEGACY.threshold, 0.0, (0, 1, 2), bins_deg=(1.0,))
    assert c0["ceiling"] == 0.0 and c0["rewarded"] == 0


def test_paper_rule_calibration_is_its_search():
    """The default calibration is the committed search's chosen row (threshold 1.4, one noise),
    and its optimal policies score there what the search wrote (grid-exact)."""
    cal = F.calibration("paper_rule")
    path = Path(__file__).resolve().parents[1] / "benchmarks/results/facing_optimum.json"
    found = json.loads(path.read_text())
    chosen = found["chosen"]
    assert F.DEFAULT_CALIBRATION == "paper_rule" and found["threshold"] == cal.threshold == 1.4
    assert found["stripe_weights"] == list(F.STRIPE_WEIGHTS) == [0.7, 1.0, 0.7]
    assert cal.eval_noise_w == cal.train_noise_w == chosen["noise_w"]
    table = cached_table(scene=cal.scene)
    np.testing.assert_allclose(np.asarray(F.table_retina(table, jnp.float32(0.0))),
                               [0.398, 0.852, 0.398], atol=1e-3)  # fmt: skip
    assert float(np.max(np.asarray(F.facing_score(table.retina)))) == pytest.approx(
        chosen["peak"], abs=1e-5
    )
    assert list(rewarded_zone_deg(table, cal.threshold)) == chosen["zone_deg"]
    model = O.GridModel(table, cal.threshold, cal.eval_noise_w)
    for n in ("3", "5"):
        pol = np.asarray(found["policies_at_chosen"][n])
        assert O.exact_score(model, pol) == pytest.approx(chosen[f"opt{n}_grid"], abs=1e-4)
    # within 10 % of the paper's 0.138 / 0.39 on the protocol (what the search reports)
    assert abs(chosen["rel_err3"]) < 0.1 and abs(chosen["rel_err5"]) < 0.1


def test_tuned_preset_apart_from_the_paper_default():
    from homing_jax.experiments.facing.presets import TUNED, facing, facing_tuned

    tiny = dict(n_iterations=40, eval_every=20, n_units=16, samples="table")
    tr, ov = facing_tuned(**tiny)
    assert ov["learner.eps_l"] == ov["learner.eps_l_after"] == 0.5 == TUNED["learner.eps_l"]
    assert ov["learner.sigma"] == 0.05 and ov["learner.n_b"] == 0.0
    task = tr.default_hyper().task  # the calibration's, as the task's defaults
    assert float(task.threshold) == 1.4 and float(task.drive.noise_w) == 0.09
    # the default preset keeps the paper's stated parameters
    tr0, ov0 = facing(**tiny)
    h = tr0.default_hyper().learner
    assert not {"learner.eps_l", "learner.sigma"} & set(ov0)
    assert (float(h.eps_d), float(h.eta), float(h.gamma), float(h.eps_pi)) == (0.5, 1.0, 0.9, 0.25)
    assert facing()[0].learner.static.dsom.n_units == 64
