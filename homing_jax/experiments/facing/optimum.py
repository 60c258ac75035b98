"""Exact scores and optimal reactive policies of the facing task on its perception table.

The paper's protocol (42 start angles, at most 12 moves, the episode ends at the first reward)
is evaluated here *exactly* on the yaw grid of a :class:`~homing_jax.tasks.facing.PerceptionTable`:
a policy is one action per table row (a reactive policy reads the retina only, so every blind
row -- retina all zero -- takes the same action), a noisy turn is a kernel on the grid (the
Gaussian factor ``1 + noise_w N(0, 1)`` of ``tasks.facing.table_move``, integrated over each
grid cell), and the probability of a reward within 12 moves is propagated forward from each
start. No Monte Carlo, hence no standard error; the Monte Carlo protocol
(``facing_eval.evaluate``, continuous yaw, interpolated retina) scores the same policy through
:func:`~homing_jax.experiments.facing.protocol.planned_policy` to check the grid.

* :func:`exact_score` -- the protocol's ``success`` of a row policy.
* :func:`informed_bound` -- the best score of a robot that knows its yaw and the move count
  (backward induction): an upper bound on every policy the retina can drive.
* :func:`optimal_policy` -- the best reactive (retina -> action) policy found: value-iteration
  seeds for every blind action and discount, then exact local improvement (first-order gains
  of switching a row's action, accepted only when the exact score rises) until no switch helps.

Everything is host-side numpy; one score of 42 starts costs about a millisecond.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.stats import norm

from homing_jax.tasks.facing import STOP, STRIPE_WEIGHTS, PerceptionTable, start_angles_deg


class GridModel:
    """The facing task on a table's yaw grid for one threshold and turn noise.

    Args:
        table: perception table (its retina rows are the states; dims 0-2 are judged).
        threshold: reward threshold on ``0.7 B1 + B2 + 0.7 B3``.
        noise_w: relative std of a turn (one value: the robot's).
        max_moves: moves per episode (paper: 12).
    """

    def __init__(
        self, table: PerceptionTable, threshold: float, noise_w: float, max_moves: int = 12
    ):
        ret = np.asarray(table.retina, np.float64)
        self.n = ret.shape[0]
        self.step_deg = float(np.rad2deg(float(table.step_rad)))
        self.yaw0_deg = float(np.rad2deg(float(table.yaw0_rad)))
        self.good = ret[:, :3] @ np.asarray(STRIPE_WEIGHTS) > threshold
        self.blind = ret.sum(axis=1) <= 0.0
        self.turn_deg = np.rad2deg(np.asarray(table.turn_rad, np.float64))
        self.noise_w, self.max_moves, self.threshold = float(noise_w), max_moves, threshold
        self.kernels = [self._kernel(float(t)) for t in self.turn_deg]
        self._ffts: dict[int, np.ndarray] = {}
        yaws = start_angles_deg(unique=False).astype(np.float64)
        self.starts = (
            np.round((np.mod(yaws + 180.0, 360.0) - 180.0 - self.yaw0_deg) / self.step_deg).astype(
                int
            )
            % self.n
        )

    def _kernel(self, turn: float) -> tuple[np.ndarray, np.ndarray]:
        """Grid offsets and probabilities of one turn of nominal ``turn`` deg."""
        s = self.step_deg
        if turn == 0.0 or self.noise_w == 0.0:
            return np.array([int(round(turn / s))]), np.ones(1)
        sd = self.noise_w * abs(turn)
        lo, hi = int(np.floor((turn - 6 * sd) / s)), int(np.ceil((turn + 6 * sd) / s))
        k = np.arange(lo, hi + 1)
        p = norm.cdf(((k + 0.5) * s - turn) / sd) - norm.cdf(((k - 0.5) * s - turn) / sd)
        keep = p > 1e-12
        return k[keep], p[keep] / p[keep].sum()

    def _fft(self, action: int) -> np.ndarray:
        """The turn kernel of ``action`` on the ring, Fourier transformed (cached)."""
        if action not in self._ffts:
            offsets, probs = self.kernels[action]
            ring = np.zeros(self.n)
            np.add.at(ring, offsets % self.n, probs)
            self._ffts[action] = np.fft.rfft(ring)
        return self._ffts[action]

    def move(self, dist: np.ndarray, action: int) -> np.ndarray:
        """Distribution ``[..., n]`` after every robot takes ``action`` (no reward removal)."""
        return np.fft.irfft(np.fft.rfft(dist, axis=-1) * self._fft(action), self.n, axis=-1)

    def pull(self, v: np.ndarray, action: int) -> np.ndarray:
        """``E[v(next cell)]`` after ``action`` from every cell (the adjoint of :meth:`move`)."""
        spec = np.conj(self._fft(action))
        return np.fft.irfft(np.fft.rfft(v, axis=-1) * spec, self.n, axis=-1)


def _check(model: GridModel, policy: np.ndarray, actions: Sequence[int]) -> None:
    if policy.shape != (model.n,):
        raise ValueError(
            f"policy must have one action per table row ({model.n}), got {policy.shape}"
        )
    if not np.isin(policy, list(actions)).all():
        raise ValueError(f"policy uses actions outside {tuple(actions)}")


def occupancy(model: GridModel, policy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(alive [T, starts, n], success [starts])``: the probability of being at each cell,
    not yet rewarded, before each move, and of a reward within ``max_moves`` moves."""
    if policy.shape != (model.n,):
        raise ValueError(
            f"policy must have one action per table row ({model.n}), got {policy.shape}"
        )
    d = np.zeros((len(model.starts), model.n))
    d[np.arange(len(model.starts)), model.starts] = 1.0
    stop_good = (policy == STOP) & model.good
    alive, won = [], np.zeros(len(model.starts))
    for _ in range(model.max_moves):
        alive.append(d)
        won = won + d[:, stop_good].sum(axis=1)
        nxt = np.zeros_like(d)
        for a in np.unique(policy):
            part = np.where((policy == a) & ~stop_good, d, 0.0)
            nxt += part if a == STOP else model.move(part, int(a))
        d = nxt
    return np.stack(alive), won


def exact_score(model: GridModel, policy: np.ndarray) -> float:
    """The protocol's ``success`` (mean over the 42 starts of P(reward within the moves))."""
    return float(occupancy(model, policy)[1].mean())


def _values(model: GridModel, policy: np.ndarray, actions: Sequence[int]) -> np.ndarray:
    """``q [T, n, actions]``: success probability of taking each action with ``t + 1`` moves
    left, then following ``policy``."""
    w = np.zeros(model.n)  # value with 0 moves left
    qs = []
    for _ in range(model.max_moves):
        q = np.stack(
            [np.where(model.good, 1.0, w) if a == STOP else model.pull(w, a) for a in actions],
            axis=1,
        )
        qs.append(q)
        w = q[np.arange(model.n), np.searchsorted(actions, policy)]
    return np.stack(qs)  # qs[t]: t + 1 moves left


def informed_bound(model: GridModel, actions: Sequence[int]) -> float:
    """Best score of a robot that knows its yaw and how many moves are left (an upper bound
    on any retina-driven policy, with or without memory)."""
    w = np.zeros(model.n)
    for _ in range(model.max_moves):
        w = np.max(
            [np.where(model.good, 1.0, w) if a == STOP else model.pull(w, a) for a in actions],
            axis=0,
        )
    return float(w[model.starts].mean())


def _tie_blind(policy: np.ndarray, blind: np.ndarray, action: int) -> np.ndarray:
    out = policy.copy()
    out[blind] = action
    return out


def vi_policy(
    model: GridModel, actions: Sequence[int], blind_action: int, gamma: float, iters: int = 200
) -> np.ndarray:
    """Greedy policy of discounted value iteration, every blind row forced to ``blind_action``."""
    actions = list(actions)
    v = np.zeros(model.n)
    for _ in range(iters):
        q = np.stack(
            [
                np.where(model.good, 1.0, gamma * v) if a == STOP else gamma * model.pull(v, a)
                for a in actions
            ],
            axis=1,
        )
        q[model.blind] = -np.inf
        q[model.blind, actions.index(blind_action)] = 0.0
        v_new = q.max(axis=1)
        v_new[model.blind] = (gamma * model.pull(v, blind_action))[model.blind]
        if np.allclose(v_new, v, atol=1e-10):
            break
        v = v_new
    pol = np.asarray(actions)[q.argmax(axis=1)]
    return _tie_blind(pol, model.blind, blind_action)


def improve(
    model: GridModel, policy: np.ndarray, actions: Sequence[int], max_rounds: int = 200
) -> tuple[np.ndarray, float]:
    """Exact local search: switch rows to the action with the largest first-order gain
    (occupancy x advantage, the blind rows as one), keep a switch set only if the exact score
    rises (halving it otherwise); stops when no single switch helps."""
    actions = sorted(actions)
    _check(model, policy, actions)
    best = exact_score(model, policy)
    for _ in range(max_rounds):
        alive, _ = occupancy(model, policy)
        q = _values(model, policy, actions)  # q[t] with t + 1 moves left
        # before move m (0-based) there are max_moves - m moves left
        occ = alive.sum(axis=1)  # [T, n]
        gain = np.einsum("tn,tna->na", occ, q[::-1])
        cur = gain[np.arange(model.n), np.searchsorted(actions, policy)]
        adv = gain - cur[:, None]
        blind_adv = adv[model.blind].sum(axis=0)
        adv[model.blind] = -np.inf
        cand_a = np.asarray(actions)[adv.argmax(axis=1)]
        cand_g = adv.max(axis=1)
        order = [i for i in np.argsort(-cand_g) if cand_g[i] > 1e-12]
        moves = [(cand_g[i], [i], cand_a[i]) for i in order]
        b = int(np.argmax(blind_adv))
        if blind_adv[b] > 1e-12:
            moves.append((blind_adv[b], list(np.flatnonzero(model.blind)), actions[b]))
            moves.sort(key=lambda m: -m[0])
        if not moves:
            break
        k, improved = len(moves), False
        while k >= 1 and not improved:
            trial = policy.copy()
            for _, rows, a in moves[:k]:
                trial[rows] = a
            s = exact_score(model, trial)
            if s > best + 1e-12:
                policy, best, improved = trial, s, True
            k //= 2
        if not improved:  # no prefix helps: try the single switches one by one
            for _, rows, a in moves[:64]:
                trial = policy.copy()
                trial[rows] = a
                s = exact_score(model, trial)
                if s > best + 1e-12:
                    policy, best, improved = trial, s, True
                    break
        if not improved:
            break
    return policy, best


def optimal_policy(
    model: GridModel,
    actions: Sequence[int],
    gammas: Sequence[float] = (0.5, 0.7, 0.8, 0.9, 0.95, 0.99),
) -> tuple[np.ndarray, dict]:
    """The best reactive policy found (see the module docstring) and how it was found."""
    best = None
    for blind_action in [a for a in actions if a != STOP]:
        for g in gammas:
            p0 = vi_policy(model, actions, blind_action, g)
            s0 = exact_score(model, p0)
            if best is None or s0 > best[2]:
                best = (p0, {"seed_blind_action": int(blind_action), "seed_gamma": g}, s0)
    seed_score = best[2]
    pol, score = improve(model, best[0], actions)
    info = {
        **best[1],
        "seed_score": seed_score,
        "score": score,
        "blind_action": int(pol[model.blind][0]) if model.blind.any() else None,
    }
    return pol, info
