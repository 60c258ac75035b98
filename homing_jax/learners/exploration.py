"""The report's epsilon strategies and adaptive learning rate, as pure functions.

Formulas (the report, section 2.2.2 and 3.1, is vague in places; these are the choices made here):

* **Episodic linear decay** -- ``np.linspace(eps_start, eps_end, n_episodes)[i]``, i.e.
  ``eps_start + (eps_end - eps_start) * min(i, n - 1) / (n - 1)`` (``eps_start`` when n = 1),
  where ``i`` counts finished episodes, or only *successful* ones when ``count_only_successes``
  (the report advances its episode counter on successes only).
* **Per-action exponential decay** -- each env episode starts at the episodic value and every
  action multiplies epsilon by
  ``factor = decay_lo + (decay_hi - decay_lo) * c / (c + decay_half)``, floored at ``eps_end``,
  where ``c`` is the number of collisions since the last success (in the report collisions end
  episodes, so "more collisions" can only be counted across episodes). With the defaults
  (0.99, 0.999, half = 5): no collisions -> 0.99, 5 -> 0.9945, many -> 0.999.
* **Reward-based epsilon** -- with ``R`` the current episode's return so far and ``P`` the
  previous episode's return, ``rho = R / P`` and
  ``eps = clip(eps_base * |1 - rho|, eps_end, 1)`` while ``P < 0``: the episode starts at the
  episodic value ``eps_base``, randomness falls as the return approaches the previous one and
  rises again once the agent has done worse than last time. When ``P >= 0`` the ratio is
  meaningless (the failure the report describes) and ``eps = eps_base``.
* **Linear over env steps** (``linear_steps``; the schedule of rejax, CleanRL and Dopamine) --
  ``eps_start + (eps_end - eps_start) * min(t / L, 1)`` with ``t`` the env steps taken so far
  (all robots together) and ``L = max(1, round(fraction * total_steps))``, ``total_steps`` the
  run's env steps: linear over the first ``fraction`` of the run, then held at ``eps_end``. It
  reads no episode, success or collision, so it suits any task.
* **Adaptive learning rate** -- ``lr = lr_lo + (lr_hi - lr_lo) * C / (C + S)`` (``lr_lo`` when
  ``C + S = 0``), where ``C`` and ``S`` are collision and success counts summed over streams;
  ``ExplorationState`` keeps them as per-episode exponentially forgotten counts
  (``x <- count_decay * x + event`` at each episode end). Defaults 3.125e-5 .. 3.125e-4.

Every function is elementwise, so the state may hold scalars (one stream) or ``[n]`` arrays
(``n`` streams sharing the schedule) and every ``ExplorationHyper`` leaf may be traced and vmapped.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

Array = jax.Array

STRATEGIES = ("episodic", "episodic_action", "reward", "linear_steps")


@dataclass(frozen=True)
class ExplorationStatic:
    """Static exploration choices.

    Attributes:
        strategy: 'episodic', 'episodic_action' (episodic + per-action decay, the report's final
            approach) or 'reward'.
        n_episodes: length of the linspace schedule (the number of training episodes).
        count_only_successes: advance the schedule on successful episodes only.
        fraction: 'linear_steps': the part of the run's env steps over which epsilon falls
            from eps_start to eps_end (then held), in (0, 1].
        total_steps: 'linear_steps': the run's env steps, all robots together (the generic
            preset sets it to n_envs x steps_per_chunk x n_chunks; 0: not set).
    """

    strategy: str = "episodic_action"
    n_episodes: int = 100
    count_only_successes: bool = True
    fraction: float = 0.1
    total_steps: int = 0

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ValueError(f"unknown strategy {self.strategy!r}; known: {list(STRATEGIES)}")
        if self.n_episodes < 1:
            raise ValueError(f"n_episodes must be >= 1, got {self.n_episodes}")
        if not 0.0 < self.fraction <= 1.0:
            raise ValueError(f"fraction must be in (0, 1], got {self.fraction}")
        if self.total_steps < 0:
            raise ValueError(f"total_steps must be >= 0, got {self.total_steps}")

    @property
    def schedule_steps(self) -> int:
        """``L``: env steps (all robots) over which 'linear_steps' falls to ``eps_end``.

        Raises:
            ValueError: 'linear_steps' without ``total_steps``.
        """
        if self.total_steps < 1:
            raise ValueError(
                "strategy='linear_steps' needs total_steps, the run's env steps (the generic "
                "preset sets it from n_envs x steps_per_chunk x n_chunks)"
            )
        return max(1, round(self.fraction * self.total_steps))

    def inert_static(self) -> dict[str, str]:
        """Fields of this config its strategy never reads -> why (the inert-key rule for static
        keys): the episode counts under 'linear_steps', the step fraction under the others."""
        if self.strategy == "linear_steps":
            return {
                f: f"exploration.{f} counts episodes, and strategy='linear_steps' follows the "
                "env steps alone; use an episodic strategy to set it"
                for f in ("n_episodes", "count_only_successes")
            }
        return {
            "fraction": f"exploration.fraction is read only by strategy='linear_steps' (this "
            f"one is '{self.strategy}', counted in episodes: set n_episodes)"
        }

    def inert_hyper(self) -> dict[str, str]:
        """``ExplorationHyper`` fields this strategy never reads -> why (the inert-key rule)."""
        if self.strategy == "episodic_action":
            return {}
        if self.strategy == "linear_steps":
            return {
                f: f"exploration.{f} is the per-action decay, which strategy='linear_steps' "
                "does not apply (epsilon follows the env steps alone); use "
                "strategy='episodic_action' to sweep it"
                for f in ("decay_lo", "decay_hi", "decay_half")
            }
        return {
            f: f"exploration.{f} is the per-action decay, which strategy='{self.strategy}' "
            "does not apply; use strategy='episodic_action' to sweep it"
            for f in ("decay_lo", "decay_hi", "decay_half")
        }


@struct.dataclass
class ExplorationHyper:
    """Traced schedule parameters (report defaults).

    Attributes:
        eps_start: epsilon of the first counted episode (linear schedule start).
        eps_end: epsilon of the last counted episode, and the floor of the decays.
        decay_lo: per-action epsilon factor with no collisions (episodic_action).
        decay_hi: per-action factor approached with many collisions (episodic_action).
        decay_half: collisions at which the factor is half-way from decay_lo to decay_hi.
        lr_lo: adaptive learning rate with successes only (adaptive_lr).
        lr_hi: adaptive learning rate with collisions only (adaptive_lr).
        count_decay: per-episode forgetting of the collision/success counts (adaptive_lr).
    """

    eps_start: float = 1.0
    eps_end: float = 0.05
    decay_lo: float = 0.99
    decay_hi: float = 0.999
    decay_half: float = 5.0
    lr_lo: float = 3.125e-5
    lr_hi: float = 3.125e-4
    count_decay: float = 0.9


@struct.dataclass
class ExplorationState:
    """Per-stream schedule state (scalars or ``[n]`` arrays)."""

    episode: Array  # int32, the schedule's position: counted episodes (env steps: linear_steps)
    epsilon: Array  # float32, epsilon for the next action
    collisions: Array  # int32, collisions since the last success
    episode_return: Array  # float32, return of the current episode so far
    prev_return: Array  # float32, return of the last finished episode
    recent_collisions: Array  # float32, forgotten collision count (learning rate)
    recent_successes: Array  # float32, forgotten success count (learning rate)


def linear_episode_epsilon(eps_start: Array, eps_end: Array, episode: Array, n_episodes: int):
    """``np.linspace(eps_start, eps_end, n_episodes)[min(episode, n_episodes - 1)]``."""
    if n_episodes == 1:
        return jnp.asarray(eps_start, jnp.float32) + 0.0 * episode
    frac = jnp.minimum(episode, n_episodes - 1) / (n_episodes - 1)
    return (eps_start + (eps_end - eps_start) * frac).astype(jnp.float32)


def linear_step_epsilon(eps_start: Array, eps_end: Array, step: Array, n_steps: int) -> Array:
    """``eps_start + (eps_end - eps_start) * min(step / n_steps, 1)``: linear over ``n_steps``
    env steps, then held at ``eps_end`` (``step``: env steps taken so far)."""
    frac = jnp.minimum(jnp.asarray(step, jnp.float32) / n_steps, 1.0)
    return (eps_start + (eps_end - eps_start) * frac).astype(jnp.float32)


def action_decay_factor(hyper: ExplorationHyper, collisions: Array) -> Array:
    """Per-action epsilon factor, from ``decay_lo`` (no collisions) towards ``decay_hi``."""
    c = jnp.asarray(collisions, jnp.float32)
    return hyper.decay_lo + (hyper.decay_hi - hyper.decay_lo) * c / (c + hyper.decay_half)


def reward_based_epsilon(
    hyper: ExplorationHyper, eps_base: Array, episode_return: Array, prev_return: Array
) -> Array:
    """``clip(eps_base * |1 - R / P|, eps_end, 1)`` for ``P < 0``, else ``eps_base``."""
    negative = prev_return < 0
    rho = episode_return / jnp.where(negative, prev_return, -1.0)
    eps = jnp.clip(eps_base * jnp.abs(1.0 - rho), hyper.eps_end, 1.0)
    return jnp.where(negative, eps, eps_base).astype(jnp.float32)


def adaptive_learning_rate(hyper: ExplorationHyper, collisions: Array, successes: Array) -> Array:
    """``lr_lo + (lr_hi - lr_lo) * C / (C + S)`` with counts summed over all axes."""
    c = jnp.sum(jnp.asarray(collisions, jnp.float32))
    s = jnp.sum(jnp.asarray(successes, jnp.float32))
    frac = c / jnp.maximum(c + s, 1e-8)
    return hyper.lr_lo + (hyper.lr_hi - hyper.lr_lo) * frac


def exploration_init(
    static: ExplorationStatic, hyper: ExplorationHyper, shape: tuple[int, ...] = ()
) -> ExplorationState:
    """Initial state for streams of ``shape`` (``()`` for one, ``(n,)`` for n)."""
    zeros_f = jnp.zeros(shape, jnp.float32)
    zeros_i = jnp.zeros(shape, jnp.int32)
    eps = linear_episode_epsilon(hyper.eps_start, hyper.eps_end, zeros_i, static.n_episodes)
    return ExplorationState(
        episode=zeros_i,
        epsilon=eps,
        collisions=zeros_i,
        episode_return=zeros_f,
        prev_return=zeros_f,
        recent_collisions=zeros_f,
        recent_successes=zeros_f,
    )


def exploration_step(
    static: ExplorationStatic,
    hyper: ExplorationHyper,
    state: ExplorationState,
    reward: Array,
    terminated: Array,
    truncated: Array,
    collided: Array,
    success: Array,
) -> ExplorationState:
    """Advance the schedule after one env step (``state.epsilon`` was used for that action).

    Args:
        static: strategy and schedule length.
        hyper: traced schedule parameters.
        state: state before the step.
        reward: reward of the step.
        terminated: the step ended the episode in a terminal state.
        truncated: the step cut the episode (time limit).
        collided: the step ended in a collision.
        success: the step reached the goal.

    Returns:
        The state whose ``epsilon`` is to be used for the next action.
    """
    done = jnp.asarray(terminated, bool) | jnp.asarray(truncated, bool)
    success = jnp.asarray(success, bool)
    collided = jnp.asarray(collided, bool)
    counted = done & success if static.count_only_successes else done
    if static.strategy == "linear_steps":  # the position is the env steps taken
        counted = jnp.ones_like(done)
    episode = state.episode + counted.astype(jnp.int32)
    collisions = jnp.where(success, 0, state.collisions + collided.astype(jnp.int32))
    ret = state.episode_return + reward
    prev_return = jnp.where(done, ret, state.prev_return)
    episode_return = jnp.where(done, 0.0, ret)
    forget = jnp.where(done, hyper.count_decay, 1.0)
    recent_c = forget * state.recent_collisions + collided
    recent_s = forget * state.recent_successes + success

    if static.strategy == "linear_steps":
        base = linear_step_epsilon(hyper.eps_start, hyper.eps_end, episode, static.schedule_steps)
    else:
        base = linear_episode_epsilon(hyper.eps_start, hyper.eps_end, episode, static.n_episodes)
    if static.strategy in ("episodic", "linear_steps"):
        eps = base
    elif static.strategy == "episodic_action":
        decayed = jnp.maximum(state.epsilon * action_decay_factor(hyper, collisions), hyper.eps_end)
        eps = jnp.where(done, base, decayed)
    else:  # "reward"; the return resets to 0 at done, so a new episode starts at ``base``
        eps = reward_based_epsilon(hyper, base, episode_return, prev_return)
    return ExplorationState(
        episode=episode,
        epsilon=eps.astype(jnp.float32),
        collisions=collisions,
        episode_return=episode_return.astype(jnp.float32),
        prev_return=prev_return.astype(jnp.float32),
        recent_collisions=recent_c.astype(jnp.float32),
        recent_successes=recent_s.astype(jnp.float32),
    )


def exploration_learning_rate(hyper: ExplorationHyper, state: ExplorationState) -> Array:
    """Adaptive learning rate from the forgotten counts of all streams in ``state``."""
    return adaptive_learning_rate(hyper, state.recent_collisions, state.recent_successes)
