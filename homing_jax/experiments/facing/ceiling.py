"""A ceiling for a facing sample set: the best greedy score a Q-function fitted to it reaches.

A learner trained on a fixed set of transitions can only know what the set shows. This module
builds the set's *empirical* MDP and solves it exactly, for a family of state partitions:

* a perception is mapped to a state by nearest-neighbour decoding against the perception table
  (the retina is a function of the yaw, so this is a partition of retina space into the table
  rows' Voronoi cells; the table serves as a feature map, the learner never sees a yaw), rows
  grouped into yaw bins of ``bin_deg`` degrees, every blind perception (retina all zero) one
  state;
* counts ``N(s, a, s')``, mean rewards and termination rates of the set's transitions give
  ``P_hat``, ``R_hat``; value iteration (the learner's discount ``gamma``) on them gives
  ``Q_hat``; pairs the set never shows keep ``Q = 0`` (what a zero-initialised learner holds;
  ties go to the lowest action index);
* the greedy policy of ``Q_hat``, read per table row, is scored exactly on the yaw grid
  (``facing_optimum.exact_score``, the paper's protocol).

:func:`data_ceiling` returns the best score over the partitions -- a lower bound on the best
any Q-function fitted to these samples can reach, and the number the learners are held to.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from homing_jax.experiments.facing.optimum import GridModel, exact_score
from homing_jax.tasks.facing import PerceptionTable, reward_of

BINS_DEG = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)


def decode_rows(table: PerceptionTable, obs: np.ndarray) -> np.ndarray:
    """Nearest table row of each perception ``obs [N, stripes]`` (int64 [N])."""
    grid = np.asarray(table.retina, np.float64)[:, : obs.shape[-1]]
    obs = np.asarray(obs, np.float64)
    d = (obs**2).sum(1)[:, None] - 2.0 * obs @ grid.T + (grid**2).sum(1)[None, :]
    return np.argmin(d, axis=1)


def row_states(table: PerceptionTable, bin_deg: float) -> np.ndarray:
    """State of every table row: yaw bins of ``bin_deg``, the blind rows one extra state."""
    n = int(table.retina.shape[0])
    step = float(np.rad2deg(float(table.step_rad)))
    per = max(1, int(round(bin_deg / step)))
    states = np.arange(n) // per
    blind = np.asarray(table.retina).sum(axis=1) <= 0.0
    states = np.where(blind, states.max() + 1, states)
    _, dense = np.unique(states, return_inverse=True)
    return dense


def empirical_q(
    samples,
    row_state: np.ndarray,
    rows_obs: np.ndarray,
    rows_next: np.ndarray,
    num_actions: int,
    gamma: float = 0.9,
    iters: int = 500,
) -> np.ndarray:
    """``Q_hat [states, actions]`` of the samples' empirical MDP (see the module docstring)."""
    ns = int(row_state.max()) + 1
    s, s2 = row_state[rows_obs], row_state[rows_next]
    a = np.asarray(samples.action).astype(int)
    r = np.asarray(samples.reward, np.float64)
    term = np.asarray(samples.terminated, bool)
    count = np.zeros((ns, num_actions))
    np.add.at(count, (s, a), 1.0)
    r_hat = np.zeros((ns, num_actions))
    np.add.at(r_hat, (s, a), r)
    trans = np.zeros((ns, num_actions, ns))
    np.add.at(trans, (s[~term], a[~term], s2[~term]), 1.0)
    seen = count > 0
    r_hat = np.where(seen, r_hat / np.maximum(count, 1.0), 0.0)
    p_hat = trans / np.maximum(count, 1.0)[..., None]  # rows sum to 1 - termination rate
    q = np.zeros((ns, num_actions))
    for _ in range(iters):
        q_new = np.where(seen, r_hat + gamma * p_hat @ q.max(axis=1), 0.0)
        if np.max(np.abs(q_new - q)) < 1e-10:
            q = q_new
            break
        q = q_new
    return q


def fitted_policy(
    table: PerceptionTable, samples, bin_deg: float, actions: Sequence[int], gamma: float = 0.9
) -> np.ndarray:
    """Greedy action per table row of the samples' empirical Q (samples of other actions are
    dropped, as the learner's scenario drops them)."""
    actions = np.asarray(sorted(actions))
    keep = np.isin(np.asarray(samples.action), actions)
    sub = _subset(samples, keep)
    remap = np.full(int(np.max(actions)) + 1, -1)
    remap[actions] = np.arange(len(actions))
    sub = _replace_action(sub, remap[np.asarray(sub.action).astype(int)])
    states = row_states(table, bin_deg)
    q = empirical_q(
        sub,
        states,
        decode_rows(table, np.asarray(sub.obs)),
        decode_rows(table, np.asarray(sub.next_obs)),
        len(actions),
        gamma,
    )
    return actions[np.argmax(q[states], axis=1)]


def data_ceiling(
    table: PerceptionTable,
    samples,
    threshold: float,
    noise_w: float,
    actions: Sequence[int],
    bins_deg: Sequence[float] = BINS_DEG,
    gamma: float = 0.9,
) -> dict:
    """Best exact protocol score over the partitions ``bins_deg`` (and each one's score).

    Returns:
        ``{"ceiling", "bin_deg" (the best), "by_bin" {bin: score}, "policy" (best, per row),
        "rewarded" (rewarded transitions of the allowed actions)}``.
    """
    samples = relabel(samples, threshold)
    model = GridModel(table, threshold, noise_w)
    by_bin, best = {}, None
    for b in bins_deg:
        pol = fitted_policy(table, samples, b, actions, gamma)
        score = exact_score(model, pol)
        by_bin[float(b)] = score
        if best is None or score > best[1]:
            best = (b, score, pol)
    keep = np.isin(np.asarray(samples.action), np.asarray(actions))
    return {
        "ceiling": best[1],
        "bin_deg": float(best[0]),
        "by_bin": by_bin,
        "policy": best[2],
        "rewarded": int(np.asarray(samples.reward)[keep].sum()),
    }


def relabel(samples, threshold: float):
    """Rewards and terminations judged by ``threshold`` (as ``FacingTableEnv.relabel``)."""
    d = {k: np.asarray(getattr(samples, k)) for k in _fields(samples)}
    # the trainers' own test (float32, tasks.facing.reward_of): a stop scoring within float
    # rounding of the threshold is judged as they judge it
    win = (
        np.asarray(
            reward_of(jnp.asarray(d["next_obs"], jnp.float32), jnp.asarray(d["action"]), threshold)
        )
        > 0
    )
    d["reward"], d["terminated"] = win.astype(np.float32), win
    return type(samples)(**d)


def _subset(samples, keep: np.ndarray):
    return type(samples)(**{k: np.asarray(getattr(samples, k))[keep] for k in _fields(samples)})


def _replace_action(samples, action: np.ndarray):
    d = {k: np.asarray(getattr(samples, k)) for k in _fields(samples)}
    d["action"] = action
    return type(samples)(**d)


def _fields(samples) -> list[str]:
    import dataclasses

    return [f.name for f in dataclasses.fields(samples)]
