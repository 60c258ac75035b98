"""What a training chunk reports, and the exploration schedule's per-move step.

Metrics leave ``run_chunk`` as float32 arrays of shape ``[1]`` (one evaluation point per chunk):

* ``iteration``, ``env_steps``, ``updates``, ``episodes``, ``successes``: cumulative;
* ``episodes_chunk``: episodes that ended in this chunk; ``success_rate``, ``collision_rate``,
  ``timeout_rate``, ``episode_return``, ``episode_length`` are over those (0 when none ended);
* ``counted_episodes``, ``training_done``: the exploration schedule's counter and whether it
  reached ``n_episodes`` (only with an exploration schedule);
* ``train/reward``: mean reward of the transitions learned from (fixed data sets: of the draws);
* the learner's own scalar update metrics (DQN: ``loss``, ``q_mean``, ``td_abs_mean``, ...;
  DSOM-Q: ``td_abs``, ``num_allowed``, ...), means over the chunk's applied updates;
* ``epsilon`` (mean over robots and moves), ``lr`` (last learning rate);
* ``reward/<term>``: mean per move of each reward term;
* ``eval/<name>``: the end-of-chunk evaluation (``eval_in_chunk``).

A move is a transition unless it is a ``next_step`` reset call (``first & ~done``).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from homing_jax.learners import exploration as ex

Array = jax.Array
_TOTALS = ("env_steps", "episodes", "successes", "updates")
_EPISODE = ("success", "collision", "timeout", "return", "length")


def _metric(ts, name: str | None) -> Array:
    # a metric the task reports, else zeros (``name`` None: the task declares no such metric)
    return ts.metrics.get(name, jnp.zeros_like(ts.reward)) if name else jnp.zeros_like(ts.reward)


def schedule_step(
    st: ex.ExplorationStatic,
    hyper: ex.ExplorationHyper,
    carry,
    ts,
    success_metric: str | None = "success",
) -> tuple:
    """Advance the global episodic epsilon schedule and each robot's per-action decay.

    ``success_metric`` is the task's declared success metric (None: no successes). Reset calls
    (no action taken) leave a robot's schedule state unchanged. Returns ``(explore, counted)``.
    """
    success = _metric(ts, success_metric) > 0
    collided = _metric(ts, "collision") > 0
    done = ts.terminated | ts.truncated
    counted_now = done & success if st.count_only_successes else done
    moved = ~ts.first | done
    if st.strategy == "linear_steps":  # the global count: env steps of all robots (as env_steps)
        counted_now = jnp.ones_like(done)
    # index every stream's linspace by the global count, so n_episodes means all robots
    explore = carry.explore.replace(episode=jnp.broadcast_to(carry.counted, ts.reward.shape))
    explore = ex.exploration_step(
        st, hyper, explore, ts.reward, ts.terminated, ts.truncated, collided, success
    )
    counted = carry.counted + jnp.sum(counted_now).astype(jnp.int32)
    lo, hi = hyper.eps_start, hyper.eps_end
    # streams that just ended an episode start the new one at the global schedule value;
    # under linear_steps every robot acts next at it
    restart = done
    if st.strategy == "linear_steps":
        eps_global = ex.linear_step_epsilon(lo, hi, counted, st.schedule_steps)
        restart = jnp.ones_like(done)
    else:
        eps_global = ex.linear_episode_epsilon(lo, hi, counted, st.n_episodes)
    eps = jnp.where(restart, eps_global, explore.epsilon)
    explore = explore.replace(epsilon=eps.astype(jnp.float32))
    kept = carry.explore.replace(episode=explore.episode)
    if st.strategy == "linear_steps":
        kept = kept.replace(epsilon=explore.epsilon)
    return jax.tree.map(lambda a, b: jnp.where(moved, a, b), explore, kept), counted


def step_metrics(
    ts, done, moved, eps_mean, lm: dict[str, Array], success_metric: str | None = "success"
) -> dict[str, Array]:
    """Per-move sums over robots (and the update metrics) that ``chunk_metrics`` reduces."""
    n_moves = jnp.maximum(jnp.sum(moved), 1)
    applied = lm.pop("_applied")
    n_applied = jnp.sum(applied)
    out = {
        "done": jnp.sum(done),
        "success": jnp.sum(_metric(ts, success_metric) * done),
        "collision": jnp.sum(_metric(ts, "collision") * ts.terminated),
        "timeout": jnp.sum(ts.truncated),
        "return": jnp.sum(_metric(ts, "episode_return")),
        "length": jnp.sum(_metric(ts, "episode_length")),
        "moves": jnp.sum(moved).astype(jnp.float32),
        "reward_sum": jnp.sum(jnp.where(moved, ts.reward, 0.0)),
        "applied": n_applied,
    }
    if eps_mean is not None:  # only with an exploration schedule
        out["epsilon"] = jnp.asarray(eps_mean, jnp.float32)
    # update metrics as sums over applied updates (divided by the chunk's count later)
    out.update({f"u/{k}": jnp.sum(v * applied) for k, v in lm.items()})
    out.update(
        {
            k: jnp.sum(jnp.where(moved, v, 0.0)) / n_moves
            for k, v in ts.metrics.items()
            if k.startswith("reward/")
        }
    )
    return out


def dataset_step_metrics(reward: Array, lm: dict[str, Array]) -> dict[str, Array]:
    """Per-draw metrics of the fixed-data-set regime (see ``step_metrics``)."""
    applied = lm.pop("_applied")
    out = {
        "moves": jnp.float32(reward.size),
        "reward_sum": jnp.sum(reward),
        "applied": jnp.sum(applied),
    }
    out.update({f"u/{k}": jnp.sum(v * applied) for k, v in lm.items()})
    return out


def chunk_metrics(static: Any, carry, sm: dict[str, Array]) -> dict[str, Array]:
    """Reduce a chunk's per-iteration metrics ``sm`` to scalars (see the module docstring)."""
    out = {"iteration": carry.iteration.astype(jnp.float32)}
    out.update({k: carry.totals[i] for i, k in enumerate(_TOTALS)})
    n_applied = jnp.maximum(jnp.sum(sm["applied"]), 1.0)
    out.update({k[2:]: jnp.sum(v) / n_applied for k, v in sm.items() if k.startswith("u/")})
    out["train/reward"] = jnp.sum(sm["reward_sum"]) / jnp.maximum(jnp.sum(sm["moves"]), 1.0)
    if carry.lr is not None:  # a learner with no learning rate reports none
        out["lr"] = carry.lr
    if "done" not in sm:  # fixed data set: no episodes
        return out
    eps_done = jnp.sum(sm["done"])
    per_ep = jnp.maximum(eps_done, 1.0)
    out.update(
        {
            "episodes_chunk": eps_done,
            "success_rate": jnp.sum(sm["success"]) / per_ep,
            "collision_rate": jnp.sum(sm["collision"]) / per_ep,
            "timeout_rate": jnp.sum(sm["timeout"]) / per_ep,
            "episode_return": jnp.sum(sm["return"]) / per_ep,
            "episode_length": jnp.sum(sm["length"]) / per_ep,
        }
    )
    if "epsilon" in sm:
        out["epsilon"] = jnp.mean(sm["epsilon"])
    if carry.counted is not None:
        out["counted_episodes"] = carry.counted.astype(jnp.float32)
        out["training_done"] = (carry.counted >= static.exploration.n_episodes).astype(jnp.float32)
    out.update({k: jnp.mean(v) for k, v in sm.items() if k.startswith("reward/")})
    return out
