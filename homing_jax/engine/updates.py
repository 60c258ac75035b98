"""The trainer's learner updates of one iteration: online, from a replay ring, scanned loops."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from homing_jax.learners import replay as rp

Array = jax.Array


def scalars(m: dict) -> dict[str, Array]:
    """The learner's scalar metrics as float32 (its own ``lr`` is the carry's)."""
    return {k: jnp.asarray(v, jnp.float32) for k, v in m.items() if jnp.ndim(v) == 0 and k != "lr"}


def scan_updates(one, learner, key, n: int):
    """``n`` applications of ``one`` (a scan body); with ``n == 0`` zero-length metrics of the
    same names, found by tracing one abstract update."""
    if n == 0:
        _, shapes = jax.eval_shape(one, learner, key)
        return learner, jax.tree.map(lambda s: jnp.zeros((0, *s.shape), s.dtype), shapes)
    return jax.lax.scan(one, learner, jax.random.split(key, n))


def learn_online(learner_impl, static, learner, tr, valid, hyper, key):
    """An online learner's updates of one move: ``static.updates_per_step`` sweeps of one
    update per robot's fresh transition, in robot order, skipping non-transitions (``valid``
    false: autoreset calls, or a run that is not learning)."""

    def one(ls, xs):
        k, t, ok = xs
        new, m = learner_impl.update(k, ls, t, hyper)
        new = jax.tree.map(lambda a, b: jnp.where(ok, a, b), new, ls)
        return new, {**scalars(m), "_applied": ok.astype(jnp.float32)}

    def sweep_robots(ls, k):
        keys = jax.random.split(k, static.n_envs)
        return jax.lax.scan(one, ls, (keys, tr, valid))

    learner, m = scan_updates(sweep_robots, learner, key, static.updates_per_step)
    return learner, jax.tree.map(lambda x: x.reshape(-1), m)


def learn_replay(learner_impl, static, replay_static, replay, learner, hyper, gamma, key, active):
    """``static.updates_per_step`` updates on minibatches sampled from ``replay`` (discount
    ``gamma``), applied only where ``active``.

    A ``lax.cond``: a run that is not learning (replay not yet filled, budget spent) skips the
    sampling and the update; under a ``vmap`` over runs both sides are computed and selected,
    as a mask would."""
    squeeze = static.stack == 0

    def one(ls, k):
        k_sample, k_update = jax.random.split(k)

        def update(ls):
            batch = rp.replay_sample(replay_static, replay, k_sample, gamma)
            if squeeze:  # the ring stores a one-frame stack; the learner reads raw obs
                batch = batch.replace(obs=batch.obs[..., 0], next_obs=batch.next_obs[..., 0])
            new, m = learner_impl.update(k_update, ls, batch, hyper)
            return new, scalars(m)

        def skip(ls):
            _, shapes = jax.eval_shape(update, ls)
            return ls, jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), shapes)

        new, m = jax.lax.cond(active, update, skip, ls)
        return new, {**m, "_applied": active.astype(jnp.float32)}

    return scan_updates(one, learner, key, static.updates_per_step)


def learn_dataset(learner_impl, static, dataset, index, allowed, relabel, learner, hyper, key):
    """``static.updates_per_step`` updates on transitions drawn from fixed set ``index`` of
    ``dataset``: a replay learner takes one minibatch of ``batch_size`` per update, an online
    one ``n_envs`` transitions in turn (drawn among the ``allowed`` actions). ``relabel`` (the
    task's, or None) judges recorded transitions by the current task hyper. The metrics carry
    ``_applied`` (updates) and ``_r`` (the rewards drawn)."""
    replay_mode = learner_impl.update_mode == "replay"
    per_update = static.batch_size if replay_mode else static.n_envs

    def one(ls, k):
        k_d, k_u = jax.random.split(k)
        batch = dataset.draw(k_d, per_update, None if replay_mode else allowed, index)
        if relabel is not None:
            batch = relabel(batch, hyper.task)
        if replay_mode:
            new, m = learner_impl.update(k_u, ls, batch, hyper.learner)
            return new, {**scalars(m), "_applied": jnp.float32(1.0), "_r": batch.reward}

        def each(s, xs):
            kk, t = xs
            s2, m2 = learner_impl.update(kk, s, t, hyper.learner)
            return s2, scalars(m2)

        new, m = jax.lax.scan(each, ls, (jax.random.split(k_u, per_update), batch))
        m = jax.tree.map(jnp.mean, m)
        return new, {**m, "_applied": jnp.float32(per_update), "_r": batch.reward}

    return scan_updates(one, learner, key, static.updates_per_step)
