"""Evaluation protocol of the facing task and the hand-made reference policies.

Protocol (paper, Section 5): from each start angle (``tasks.facing.start_angles_deg``: the 21
paper angles and their symmetric, 42 starts with 0 and 180 counted twice) the greedy policy runs
for up to 12 moves on the perception table (:func:`~homing_jax.tasks.facing.table_move`); an
episode ends at the first reward. Reported metrics:

* ``success`` -- mean over starts of the episode's reward (0 or 1): the paper's "mean of the
  reward received from these positions" and our headline score;
* ``reward_per_move`` -- total reward / moves taken (a variant, lower by construction);
* ``success_unique`` -- ``success`` over the 40 distinct starts (0 and 180 once).

With ``repeats > 1`` each start is run that many times with independent turn noise.

Hand-made policies are functions of the retina only (a robot has no yaw sensor):

* :func:`rule_policy` -- stop when the reward test passes; turn toward the brighter side stripe
  (slowly when the target is near the centre, if slow turns are allowed); turn right when blind.
* :func:`overshoot_policy` -- 5 actions, turn toward the brighter side stripe: fast when the
  target is almost centred (the turn overshoots it), slowly when it is off-centre (the
  correction after an overshoot), fast when only a side stripe sees it.
* :func:`planned_policy` -- the best reactive policy we could build by hand: the retina is
  decoded to a yaw by nearest neighbour in the perception table, and the action is read from a
  yaw-indexed plan computed by value iteration with the noise model; every blind perception
  (retina all zero) shares one action, as it must for a reactive policy.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from scipy.stats import norm

from homing_jax.sim.robot import DriveHyper
from homing_jax.tasks.facing import (
    DEFAULT_CALIBRATION,
    STOP,
    FacingHyper,
    PerceptionTable,
    calibration,
    facing_score,
    start_angles_deg,
    table_move,
    table_retina,
)

Array = jax.Array
Policy = Callable[[Array], Array]  # retina [3] -> int32 action

# Evaluation turn noise of the default calibration (``tasks.facing.CALIBRATIONS``).
EVAL_NOISE_W = calibration().eval_noise_w


def eval_hyper(name: str = DEFAULT_CALIBRATION) -> FacingHyper:
    """Task parameters of the evaluation under a calibration (its threshold and turn noise)."""
    cal = calibration(name)
    return FacingHyper(threshold=cal.threshold, drive=DriveHyper(noise_w=cal.eval_noise_w))


def eval_repeats(noise_w: float, noisy: int = 256) -> int:
    """Episodes per start: 1 when deterministic; else ``noisy`` (standard error <= 0.005)."""
    return 1 if float(noise_w) == 0.0 else noisy


def success_stderr(per_start: Array, repeats: int) -> Array:
    """Standard error of ``success`` from the per-start means of ``repeats`` noisy episodes."""
    n = per_start.shape[-1]
    var = per_start * (1.0 - per_start) * repeats / max(repeats - 1, 1)  # Bernoulli, unbiased
    return jnp.sqrt(jnp.sum(var, axis=-1) / repeats) / n


def episode_from(
    key: Array,
    policy: Policy,
    table: PerceptionTable,
    hyper: FacingHyper,
    yaw0_rad: Array,
    max_moves: int = 12,
) -> tuple[Array, Array]:
    """One evaluation episode: ``(reward, moves_taken)`` from ``yaw0_rad``."""

    def eval_move(carry, k):
        yaw, obs, done, ret, moves = carry
        new_yaw, new_obs, r = table_move(k, table, yaw, policy(obs), hyper)
        r = jnp.where(done, 0.0, r)
        moves = moves + jnp.where(done, 0, 1)
        return (new_yaw, new_obs, done | (r > 0), ret + r, moves), None

    init = (yaw0_rad, table_retina(table, yaw0_rad), jnp.bool_(False), jnp.float32(0.0), 0)
    (_, _, _, ret, moves), _ = jax.lax.scan(eval_move, init, jax.random.split(key, max_moves))
    return ret, moves


def evaluate(
    key: Array,
    policy: Policy,
    table: PerceptionTable,
    hyper: FacingHyper,
    repeats: int = 1,
    max_moves: int = 12,
) -> dict[str, Array]:
    """Score ``policy`` with the paper's protocol (pure; vmap/jit freely).

    Returns:
        Scalars ``success``, ``reward_per_move``, ``success_unique`` and ``per_start``
        [42] (mean reward of each start over the repeats).
    """
    starts = jnp.deg2rad(jnp.asarray(start_angles_deg(unique=False)))
    n = starts.shape[0]
    keys = jax.random.split(key, (repeats, n))  # raw or typed keys alike
    run = jax.vmap(jax.vmap(lambda k, y: episode_from(k, policy, table, hyper, y, max_moves)))
    ret, moves = run(keys, jnp.broadcast_to(starts, (repeats, n)))
    per_start = ret.mean(axis=0)
    # duplicates: index 21 is -0 and index 41 is -180 (see start_angles_deg)
    unique = jnp.ones(n, bool).at[n // 2].set(False).at[n - 1].set(False)
    return {
        "success": per_start.mean(),
        "reward_per_move": ret.sum() / jnp.maximum(moves.sum(), 1),
        "success_unique": jnp.sum(jnp.where(unique, per_start, 0.0)) / unique.sum(),
        "per_start": per_start,
    }


def _threshold(threshold: float | Array | None) -> float | Array:
    return calibration().threshold if threshold is None else threshold


def rule_policy(
    num_actions: int,
    slow_below: float | Array = 0.3,
    threshold: float | Array | None = None,
    blind_action: int | Array = 0,
) -> Policy:
    """Hand-written rule (see module docstring); every argument but ``num_actions`` may be traced.

    Args:
        num_actions: 3 (turn-right, turn-left, stop) or 5 (plus the slow turns).
        slow_below: with 5 actions, turn slowly when ``|B1 - B3| < slow_below`` and B2 > 0.
        threshold: the reward threshold the stop test uses (None: the default calibration's).
        blind_action: action when nothing blue is seen.
    """
    threshold = _threshold(threshold)

    def act(obs):
        left = obs[0] > obs[2]  # target left of centre -> turn left (+yaw)
        big = jnp.where(left, 1, 0)
        if num_actions == 5:
            near = (jnp.abs(obs[0] - obs[2]) < slow_below) & (obs[1] > 0)
            big = jnp.where(near, jnp.where(left, 4, 3), big)
        blind = jnp.sum(obs) <= 0.0
        a = jnp.where(blind, blind_action, big)
        return jnp.where(facing_score(obs) > threshold, STOP, a).astype(jnp.int32)

    return act


def overshoot_policy(
    fast_above: float | Array = 0.3,
    slow_above: float | Array = 0.05,
    threshold: float | Array | None = None,
    blind_action: int | Array = 0,
) -> Policy:
    """5-action rule that overshoots with a fast turn and corrects with a slow one.

    The turn is toward the brighter side stripe; its size is chosen on the centre stripe B2,
    which falls monotonically with the target's offset until it leaves the stripe (~22 deg):

    * ``B2 >= fast_above`` (target nearly centred, not rewarded): fast turn -- it carries the
      target past the centre, e.g. from 14 deg to 20 deg on the other side;
    * ``slow_above <= B2 < fast_above``: slow turn -- the correction (20 deg back to 0);
    * ``B2 < slow_above`` (only a side stripe sees blue): fast turn.

    Args:
        fast_above: B2 level above which the turn is fast (> 1: never).
        slow_above: B2 level below which the turn is fast again (0: slow down to B2 = 0).
        threshold: the reward threshold the stop test uses (None: the default calibration's).
        blind_action: action when nothing blue is seen.
    """
    threshold = _threshold(threshold)

    def act(obs):
        left = obs[0] > obs[2]
        slow = (obs[1] >= slow_above) & (obs[1] < fast_above)
        turn = jnp.where(slow, jnp.where(left, 4, 3), jnp.where(left, 1, 0))
        a = jnp.where(jnp.sum(obs) <= 0.0, blind_action, turn)
        return jnp.where(facing_score(obs) > threshold, STOP, a).astype(jnp.int32)

    return act


def _noise_kernel(
    n: int, step_rad: float, turn_rad: float, noise_w: float, k: int = 15
) -> tuple[np.ndarray, np.ndarray]:
    """Grid offsets and weights of one noisy turn (Gaussian quadrature on a few sigmas)."""
    if turn_rad == 0.0 or noise_w == 0.0:
        return np.array([int(round(turn_rad / step_rad))]), np.ones(1)
    eps = np.linspace(-3.0, 3.0, k)
    w = norm.pdf(eps)
    offsets = np.round(turn_rad * (1.0 + noise_w * eps) / step_rad).astype(int) % n
    return offsets, w / w.sum()


def plan(
    table: PerceptionTable,
    actions: Sequence[int],
    blind_action: int,
    noise_w: float,
    threshold: float | None = None,
    gamma: float = 0.9,
    iters: int = 60,
) -> np.ndarray:
    """Yaw-indexed greedy plan [n_grid] by value iteration (host side, numpy).

    The value of stopping in a rewarded cell is 1 (terminal); elsewhere stopping keeps the
    robot where it is. Blind cells (all-zero retina) all take ``blind_action``.
    """
    threshold = _threshold(threshold)
    ret = np.asarray(table.retina)
    n = ret.shape[0]
    step = float(table.step_rad)
    good = ret @ np.array([0.7, 1.0, 0.7]) > threshold
    blind = ret.sum(axis=1) <= 0.0
    turn = np.asarray(table.turn_rad)
    kernels = [_noise_kernel(n, step, float(turn[a]), noise_w) for a in actions]
    idx = np.arange(n)
    forced = list(actions).index(blind_action)
    allowed = np.ones((n, len(actions)), bool)
    allowed[blind] = False
    allowed[blind, forced] = True
    v = np.zeros(n)
    for _ in range(iters):
        cols = []
        for a, (offsets, weights) in zip(actions, kernels, strict=True):
            if a == STOP:
                cols.append(np.where(good, 1.0, gamma * v))  # stopping elsewhere: no motion
            else:
                cols.append(gamma * (v[(idx[:, None] + offsets) % n] @ weights))
        q = np.where(allowed, np.stack(cols, axis=1), -np.inf)
        v = q.max(axis=1)
    return np.asarray(actions)[q.argmax(axis=1)].astype(np.int32)


def planned_policy(table: PerceptionTable, plan_actions: np.ndarray) -> Policy:
    """Reactive policy: nearest-neighbour yaw decoding of the retina, then the plan's action."""
    grid = table.retina
    acts = jnp.asarray(plan_actions)

    def act(obs):
        i = jnp.argmin(jnp.sum((grid - obs) ** 2, axis=1))
        return acts[i]

    return act


@functools.partial(jax.jit, static_argnames=("repeats",))
def evaluate_plan(key, plan_actions, table, hyper, repeats: int = 1) -> dict[str, Array]:
    """:func:`evaluate` of :func:`planned_policy` (jitted once: the plan is an argument)."""
    return evaluate(key, planned_policy(table, plan_actions), table, hyper, repeats)


def best_planned(
    key: Array,
    table: PerceptionTable,
    hyper: FacingHyper,
    actions: Sequence[int],
    repeats: int = 64,
) -> tuple[np.ndarray, dict[str, float]]:
    """Plans with every blind action and the plan's own noise, best by the noisy protocol."""
    best = None
    noise = float(hyper.drive.noise_w)
    for blind_action in [a for a in actions if a != STOP]:
        for plan_noise in sorted({0.0, noise}):
            p = plan(table, actions, blind_action, plan_noise, float(hyper.threshold))
            m = evaluate_plan(key, jnp.asarray(p), table, hyper, repeats=repeats)
            score = float(m["success"])
            if best is None or score > best[1]["success"]:
                best = (p, {k: float(v) for k, v in m.items() if k != "per_start"})
                best[1].update(blind_action=blind_action, plan_noise=plan_noise)
    return best


def summarise(iterations: np.ndarray, scores: np.ndarray, late: float = 0.25) -> dict:
    """Level, speed and stability of evaluation curves ``scores [seeds, n_evals]``.

    * ``level``: mean over seeds of the mean of the last ``late`` fraction of evaluations;
    * ``speed``: median over seeds of the first iteration whose score reaches 90 % of that
      seed's level (the smoothed curve: a running mean of 3 evaluations);
    * ``std_within``: mean over seeds of the std of the late evaluations of a trajectory;
    * ``std_across``: std over seeds of the late level.
    """
    scores = np.asarray(scores, np.float64)
    n_late = max(1, int(round(late * scores.shape[1])))
    late_part = scores[:, -n_late:]
    level_seed = late_part.mean(axis=1)
    kernel = np.ones(3) / 3
    smooth = np.stack([np.convolve(np.pad(s, 1, mode="edge"), kernel, "valid") for s in scores])
    reach = smooth >= 0.9 * level_seed[:, None]
    first = np.where(reach.any(axis=1), reach.argmax(axis=1), scores.shape[1] - 1)
    return {
        "level": float(level_seed.mean()),
        "speed": float(np.median(np.asarray(iterations)[first])),
        "std_within": float(late_part.std(axis=1).mean()),
        "std_across": float(level_seed.std()),
        "max": float(scores.max()),
    }
