"""Perceptual growth (3 -> 5 retina stripes inside the compiled program): DSOM mask, DSOM-Q
growth at the traced ``n_p``, the 5-stripe table and the ``facing_perceptual_growth`` preset."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sensor_helpers import jit_quick

from homing_jax.engine.loop import as_arrays
from homing_jax.experiments.facing.cache import cached_table
from homing_jax.experiments.facing.presets import facing_perceptual_growth
from homing_jax.learners import dsom as D
from homing_jax.learners.base import Transition
from homing_jax.learners.dsom_q import DSOMQ, DSOMQHyper, DSOMQStatic, maybe_grow_perception
from homing_jax.tasks import facing as F

HYPER = D.DSOMHyper(eps=0.5, eta=1.0, sigma=0.15)
STATIC5 = D.DSOMStatic(n_units=16, dim=5, topology="small_world", nb_link=1)
CLONES = F.OUTER_CLONES  # ((3, 0), (4, 2))
S3 = dataclasses.replace(STATIC5, dim=3)
NEVER = 1e30


def _fit_and_features(state, xs):
    """Final map after fitting ``xs`` and the activity of every ``xs`` on it."""
    fitted, winners = D.dsom_fit(STATIC5 if state.weights.shape[1] == 5 else S3, state, xs, HYPER)
    phi = jax.vmap(lambda x: D.dsom_activity(None, fitted, x, HYPER))(xs)
    return fitted, winners, phi


fit_and_features = jit_quick(_fit_and_features)


def _inputs(seed=0, n=300):
    return jax.random.uniform(jax.random.PRNGKey(seed), (n, 5))


def test_all_active_mask_equals_the_plain_rule_bit_for_bit():
    state = D.dsom_init(jax.random.PRNGKey(1), STATIC5)
    masked = state.replace(active=jnp.ones(5, jnp.float32))
    xs = _inputs()
    plain, w_plain, phi_plain = fit_and_features(state, xs)
    mask, w_mask, phi_mask = fit_and_features(masked, xs)
    np.testing.assert_array_equal(np.asarray(mask.weights), np.asarray(plain.weights))
    np.testing.assert_array_equal(np.asarray(mask.dist_max), np.asarray(plain.dist_max))
    np.testing.assert_array_equal(np.asarray(w_mask), np.asarray(w_plain))
    np.testing.assert_array_equal(np.asarray(phi_mask), np.asarray(phi_plain))


def test_masked_dims_change_neither_winner_nor_activity():
    """Before growth a 5-dim map with dims 3-4 masked is the 3-dim map on dims 0-2."""
    state3 = D.dsom_init(jax.random.PRNGKey(2), S3)
    outer = jax.random.uniform(jax.random.PRNGKey(3), (16, 2))  # any values: they are ignored
    state5 = state3.replace(
        weights=jnp.concatenate([state3.weights, outer], 1),
        active=jnp.asarray([1.0, 1.0, 1.0, 0.0, 0.0]),
    )
    xs = _inputs(4)
    s3, win3, phi3 = fit_and_features(state3, xs[:, :3])
    s5, win5, phi5 = fit_and_features(state5, xs)
    np.testing.assert_array_equal(np.asarray(win5), np.asarray(win3))
    np.testing.assert_allclose(np.asarray(phi5), np.asarray(phi3), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(np.asarray(s5.weights[:, :3]), np.asarray(s3.weights), atol=1e-6)
    np.testing.assert_allclose(float(s5.dist_max), float(s3.dist_max), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(s5.weights[:, 3:]), np.asarray(outer))  # frozen
    # the masked inputs do not matter either: other outer values, same winner and activity
    x = xs[0]
    y = x.at[3:].set(jnp.asarray([0.0, 1.0]))
    assert int(D.dsom_winner(s5, x)) == int(D.dsom_winner(s5, y))
    np.testing.assert_array_equal(
        np.asarray(D.dsom_activity(None, s5, x, HYPER)),
        np.asarray(D.dsom_activity(None, s5, y, HYPER)),
    )


def _learner(dim_growth=CLONES, dim=5):
    dsom = dataclasses.replace(STATIC5, dim=dim)
    return DSOMQ(DSOMQStatic(dsom=dsom, num_actions=5, dim_growth=dim_growth))


def _transitions(n=60, seed=5):
    k = jax.random.split(jax.random.PRNGKey(seed), 3)
    obs, nxt = jax.random.uniform(k[0], (2, n, 5))
    action = jax.random.randint(k[1], (n,), 0, 3)
    reward = (jax.random.uniform(k[2], (n,)) < 0.2).astype(jnp.float32)
    return Transition(obs, action, reward, nxt, reward > 0, jnp.zeros(n, bool))


def _run(learner, hyper, trs):
    state = learner.init(jax.random.PRNGKey(7), hyper)

    def body(s, tr):
        s, m = learner.update(None, s, tr, hyper)
        return s, m

    return jax.lax.scan(body, state, trs)


def test_growth_clones_the_sources_once_at_n_p():
    learner = _learner()
    hyper = DSOMQHyper(n_b=NEVER, n_p=10.0)
    state = learner.init(jax.random.PRNGKey(0), hyper)
    np.testing.assert_array_equal(np.asarray(state.dsom.active), [1, 1, 1, 0, 0])
    # the map starts as the 3-dim init with the new dims already cloned (see _init_map)
    w3 = D.dsom_init(jax.random.PRNGKey(0), dataclasses.replace(STATIC5, dim=3)).weights
    np.testing.assert_array_equal(np.asarray(state.dsom.weights[:, :3]), np.asarray(w3))
    # move the weights apart, then grow at step 10: dim 3 <- 0 and 4 <- 2, mask opened
    w = jax.random.uniform(jax.random.PRNGKey(9), (16, 5))
    before = state.replace(dsom=state.dsom.replace(weights=w), step=jnp.int32(9))
    same, grew = maybe_grow_perception(learner.static, before, hyper)
    assert not bool(grew)
    np.testing.assert_array_equal(np.asarray(same.dsom.weights), np.asarray(w))
    grown, grew = maybe_grow_perception(learner.static, before.replace(step=jnp.int32(10)), hyper)
    assert bool(grew)
    gw = np.asarray(grown.dsom.weights)
    np.testing.assert_array_equal(gw[:, 3], np.asarray(w[:, 0]))
    np.testing.assert_array_equal(gw[:, 4], np.asarray(w[:, 2]))
    np.testing.assert_array_equal(gw[:, :3], np.asarray(w[:, :3]))
    np.testing.assert_array_equal(np.asarray(grown.dsom.active), np.ones(5))
    again, grew = maybe_grow_perception(learner.static, grown.replace(step=jnp.int32(11)), hyper)
    assert not bool(grew)  # exactly once


def test_growth_in_the_update_loop():
    trs = _transitions()
    final, m = jit_quick(_run, static_argnums=0)(_learner(), DSOMQHyper(n_b=0.0, n_p=20.0), trs)
    grew = np.asarray(m["grew_perception"])
    assert grew.sum() == 1 and grew[20]
    np.testing.assert_array_equal(np.asarray(m["num_active_dims"])[[19, 20]], [3, 5])
    assert np.asarray(final.dsom.active).tolist() == [1, 1, 1, 1, 1]
    # n_p never reached: the 5-dim learner computes what the 3-dim learner does on dims 0-2
    never, _ = jit_quick(_run, static_argnums=0)(_learner(), DSOMQHyper(n_b=0.0, n_p=NEVER), trs)
    trs3 = trs.replace(obs=trs.obs[:, :3], next_obs=trs.next_obs[:, :3])
    small, _ = jit_quick(_run, static_argnums=0)(_learner((), 3), DSOMQHyper(n_b=0.0), trs3)
    np.testing.assert_allclose(
        np.asarray(never.dsom.weights[:, :3]), np.asarray(small.dsom.weights), atol=1e-6
    )
    np.testing.assert_allclose(np.asarray(never.q.w), np.asarray(small.q.w), atol=1e-6)


def test_dim_growth_must_be_the_trailing_dims():
    with pytest.raises(ValueError, match="last"):
        _learner(((2, 0), (4, 1)))
    with pytest.raises(ValueError, match="last"):
        _learner(((3, 4), (4, 2)))


def test_five_stripe_table_keeps_the_paper_stripes():
    three, five = cached_table(), cached_table(stripes=5)
    assert five.retina.shape == (1440, 5)
    np.testing.assert_array_equal(np.asarray(five.retina[:, :3]), np.asarray(three.retina))
    seen = np.asarray(five.retina).sum(1) > 0
    assert seen.mean() > (np.asarray(three.retina).sum(1) > 0).mean()  # outer stripes see more
    np.testing.assert_array_equal(
        np.asarray(F.facing_score(five.retina)), np.asarray(F.facing_score(three.retina))
    )


def test_perceptual_growth_preset_chunk():
    tiny = dict(n_iterations=40, eval_every=20, n_units=16, samples="table")
    trainer, overrides = facing_perceptual_growth(**tiny)
    assert overrides["learner.n_p"] == 5000.0 and overrides["learner.n_b"] == 0.0
    assert trainer.task.obs_spec.shape == (5,)
    assert "task.threshold" not in overrides  # the calibration's: the task's own default
    hyper = trainer.default_hyper()
    assert float(hyper.task.threshold) == F.calibration(F.DEFAULT_CALIBRATION).threshold
    hyper = hyper.replace(learner=hyper.learner.replace(n_b=0.0, n_p=20.0))
    hyper = as_arrays(hyper)
    carry = jit_quick(trainer.init)(jax.random.PRNGKey(0), hyper)
    run_chunk = jit_quick(trainer.run_chunk)
    carry, m = run_chunk(carry, hyper)
    assert np.asarray(trainer.learner_state(carry).dsom.active).tolist() == [1, 1, 1, 0, 0]
    carry, m = run_chunk(carry, hyper)
    assert np.asarray(trainer.learner_state(carry).dsom.active).tolist() == [1, 1, 1, 1, 1]
    success = float(np.asarray(m["eval/success"]).reshape(-1)[0])
    assert 0.0 <= success <= 1.0
