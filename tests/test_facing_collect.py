"""Facing study: the recording policy of the fixed sample sets (``collect``), the refusal of a
set without a rewarded transition, and the test-noise replicate of the evaluation."""

import jax
import numpy as np
import pytest

from homing_jax.experiments.facing import build as T
from homing_jax.experiments.facing.cache import cached_table
from homing_jax.experiments.facing.collect import collector, sample_set
from homing_jax.experiments.facing.data import (
    COLLECT_POLICIES,
    cached_samples,
    collect_samples_table,
    rewarded_count,
)
from homing_jax.experiments.facing.slots import FacingPaperEval
from homing_jax.tasks import facing as F


def _record(key, table, hyper, n, policy):
    pol = None if policy == "uniform" else collector(policy, float(hyper.threshold))
    return collect_samples_table(key, table, hyper, n, collector=pol)


@pytest.fixture(scope="module")
def tables():
    scene = F.calibration("paper_rule").scene
    return cached_table(stripes=3, scene=scene), cached_table(stripes=5, scene=scene)


@pytest.mark.parametrize("policy", COLLECT_POLICIES)
def test_policies_read_the_paper_stripes_only(tables, policy):
    # a 5-stripe set makes the moves of the 3-stripe set of its seed, bit for bit
    hyper = F.task_hyper("paper_rule")
    three, five = (_record(jax.random.PRNGKey(3), t, hyper, 300, policy) for t in tables)
    np.testing.assert_array_equal(np.asarray(three.action), np.asarray(five.action))
    np.testing.assert_array_equal(np.asarray(three.obs), np.asarray(five.obs)[:, :3])


def test_policy_action_shares(tables):
    hyper = F.task_hyper("paper_rule")
    share = {}
    for p in COLLECT_POLICIES:
        a = np.asarray(_record(jax.random.PRNGKey(3), tables[0], hyper, 300, p).action)
        share[p] = np.bincount(a, minlength=5) / a.size
    assert np.all(np.abs(share["uniform"] - 0.2) < 0.07)
    # the rule turns right when blind (most yaws): 0.75 x ~0.7 + 0.25 / 5
    assert share["rule"][0] > 0.45
    # the learner starts with Q = 0, whose greedy tie is turn-right: 0.75 + 0.05
    assert share["learner"][0] > 0.7


def test_rule_sets_hold_rewards_uniform_sets_hardly(tables):
    # known answers of the committed sets (seeds 0, 4): the rule reaches the 1-deg zone
    hyper = F.task_hyper("paper_rule")
    rule = _record(jax.random.PRNGKey(0), tables[0], hyper, 2000, "rule")
    assert rewarded_count(rule, 1.4) == 20
    assert rewarded_count(sample_set("table", 2000, 0, calibration_name="paper_rule",
                                     collect="rule"), 1.4) == 20  # fmt: skip
    uni = cached_samples("table", 2000, 4, calibration_name="paper_rule")
    assert rewarded_count(uni, 1.4) == 0


def test_collect_errors():
    with pytest.raises(ValueError, match="collect must be one of"):
        collector("greedy", 1.4)
    with pytest.raises(ValueError, match="uniformly"):
        sample_set("table", 2000, 0, collect="rule")  # the earlier calibrations' sets
    with pytest.raises(ValueError, match="recorded by its policy"):  # a missing set, no policy
        cached_samples("table", 2000, 99, calibration_name="paper_rule", collect="rule")
    with pytest.raises(ValueError, match="does not act: the online regime"):
        T.build_facing(regime="online", collect="rule", n_iterations=10, eval_every=10)


def test_reward_free_set_refused_before_compile():
    tr = T.build_facing(samples="table", collect="uniform", sample_seed=4, n_iterations=10,
                        eval_every=10)  # fmt: skip
    hyper = T.facing_hyper(tr)
    with pytest.raises(
        ValueError,
        match=r"sample set 0 \(seed 4, table/uniform, calibration "
        r"'paper_rule', threshold 1.4\) holds no rewarded transition",
    ):
        tr.info.validate(hyper)
    ok = T.build_facing(samples="table", sample_seed=4, n_iterations=10, eval_every=10)
    ok.info.validate(T.facing_hyper(ok))  # the default (rule) set of seed 4 holds 31
    # the check follows the run's threshold: no stop of set 0 scores above 1.45
    with pytest.raises(ValueError, match="threshold 1.45"):
        ok.info.validate(T.facing_hyper(ok).replace(task=T.facing_hyper(ok).task.replace(
            threshold=1.45)))  # fmt: skip


def test_replicate_is_an_independent_test(tables):
    ev = FacingPaperEval(tables[0], noise_w=0.09, replicate=True)

    class Rule:  # the hand-made 3-action rule as a policy of the evaluator's protocol
        def init(self, obs):
            return ()

        def act(self, state, obs, first):
            from homing_jax.experiments.facing.protocol import rule_policy

            return jax.vmap(rule_policy(3, threshold=1.4))(obs), state

    hyper = F.task_hyper("paper_rule")
    outs = [ev.evaluate(jax.random.PRNGKey(k), Rule(), hyper, None, ev.eval_hyper())
            for k in range(8)]  # fmt: skip
    a = np.array([float(o["success"]) for o in outs])
    b = np.array([float(o["success_replicate"]) for o in outs])
    assert np.any(a != b)  # independent episodes
    # both estimate rule3's 0.127 (one noisy episode per start: se ~0.05 per test)
    assert abs(a.mean() - 0.127) < 0.06 and abs(b.mean() - 0.127) < 0.06


def test_mjx_collection_with_a_policy():
    # two MJX robots, two rounds of moves; the learner picks the actions and learns from them
    # (the path every recording policy but uniform takes in MJX; one MJX compile)
    policy = "learner"
    from homing_jax.experiments.facing.data import collect_samples_mjx

    task = F.make_facing(F.calibration("paper_rule").scene)
    out = collect_samples_mjx(jax.random.PRNGKey(0), task, F.task_hyper("paper_rule"), n=4,
                              n_envs=2, collector=collector(policy, 1.4))  # fmt: skip
    assert np.asarray(out.obs).shape == (4, 3) and np.asarray(out.action).shape == (4,)
    a = np.asarray(out.action)
    assert np.all((a >= 0) & (a < 5))
    obs, nxt = np.asarray(out.obs), np.asarray(out.next_obs)
    assert np.all((obs >= 0) & (obs <= 1)) and np.all((nxt >= 0) & (nxt <= 1))
    # robot-major like the uniform sets: rows 0-1 are robot 0's two moves, its second move
    # starts where its first ended (no episode ends in two moves without a stop reward)
    if not bool(np.asarray(out.terminated)[0]):
        np.testing.assert_allclose(obs[1], nxt[0], atol=1e-6)
