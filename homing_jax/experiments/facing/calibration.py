"""Joint calibration of the facing task's rewarded zone and evaluation noise (docs/facing.md).

The paper gives two numbers for hand-made policies over its 42 start angles: 0.138 with 3
actions and 0.39 with 5. Both depend on how wide the rewarded zone is (here: the reward
threshold, which the perception table turns into a yaw window) and on the turn noise during
evaluation, so the two are searched together: for every (threshold, noise) row of a grid, the
best member of each hand-made family is found and scored with the project's protocol
(:func:`~homing_jax.experiments.facing.protocol.evaluate` on the perception table).

Families (parameters searched on a grid, the blind action in both directions):

* ``rule3`` -- :func:`~homing_jax.experiments.facing.protocol.rule_policy` with 3 actions;
* ``rule5`` -- the same with 5 actions, ``slow_below`` searched;
* ``overshoot5`` -- :func:`~homing_jax.experiments.facing.protocol.overshoot_policy`, both B2 levels
  (``slow_above <= fast_above``) searched.

Noisy scores are maxima over many members, so picking the best and reporting its score on the
same episodes would be biased upward. Three stages keep it honest: every member on a few
episodes (``select_repeats``) to keep the ``top_k`` per family; those on fresh episodes
(``score_repeats``) to pick the best; the winner on a third, independent set, whose score and
standard error are reported. Everything is vmapped over members, ``lax.map``-ped over rows.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from homing_jax.experiments.facing import protocol as E
from homing_jax.sim.robot import DriveHyper
from homing_jax.tasks.facing import (
    PAPER_HAND_MADE_SCORES,
    FacingHyper,
    PerceptionTable,
    facing_score,
    table_retina,
)

Array = jax.Array

# the paper's hand-made scores by number of actions: {"3": 0.138, "5": 0.39}
PAPER_SCORES = {str(n): v for n, v in PAPER_HAND_MADE_SCORES.items()}
FAMILIES = ("rule3", "rule5", "overshoot5")
# The 5-action family fitted to the paper's 0.39 (its best member; see docs/facing.md).
PAPER5_FAMILY = "overshoot5"
PARAM_NAMES = {
    "rule3": ("blind_action",),
    "rule5": ("slow_below", "blind_action"),
    "overshoot5": ("fast_above", "slow_above", "blind_action"),
}


@dataclasses.dataclass(frozen=True)
class CalibrationGrid:
    """Search grid and episode counts.

    Attributes:
        thresholds: reward thresholds (rewarded zones) of the rows.
        noise_w: evaluation turn noises (relative std of a turn) of the rows.
        slow_below: ``rule5`` levels.
        b2_levels: ``overshoot5`` levels, used for both of its thresholds.
        blind_actions: blind actions tried by every family (0 right, 1 left).
        select_repeats: episodes per start for the first cut (stage 1).
        score_repeats: episodes per start for picking and for the reported score.
        top_k: members per family and row kept after stage 1.
    """

    thresholds: tuple[float, ...] = tuple(np.round(np.arange(1.40, 1.515, 0.01), 3).tolist())
    noise_w: tuple[float, ...] = (0.0, 0.01, 0.02, 0.03, 0.04, 0.05)
    slow_below: tuple[float, ...] = tuple(np.round(np.arange(0.05, 1.001, 0.05), 3).tolist())
    b2_levels: tuple[float, ...] = tuple(np.round(np.arange(0.0, 0.951, 0.05), 3).tolist())
    blind_actions: tuple[int, ...] = (0, 1)
    select_repeats: int = 32
    score_repeats: int = 256
    top_k: int = 2


def family_members(family: str, grid: CalibrationGrid) -> np.ndarray:
    """Parameter rows ``[m, p]`` (float32, order of :data:`PARAM_NAMES`) of a family."""
    blind = grid.blind_actions
    if family == "rule3":
        rows = [(b,) for b in blind]
    elif family == "rule5":
        rows = [(s, b) for s in grid.slow_below for b in blind]
    elif family == "overshoot5":
        lv = grid.b2_levels
        rows = [(f, s, b) for f in lv for s in lv if s <= f for b in blind]
    else:
        raise KeyError(f"unknown family {family!r}; known: {', '.join(FAMILIES)}")
    return np.asarray(rows, np.float32)


def family_policy(family: str, params: Array, threshold: Array) -> E.Policy:
    """The member of ``family`` with (traced) ``params`` and stop threshold."""
    blind = params[-1].astype(jnp.int32)
    if family == "rule3":
        return E.rule_policy(3, threshold=threshold, blind_action=blind)
    if family == "rule5":
        return E.rule_policy(5, params[0], threshold, blind)
    return E.overshoot_policy(params[0], params[1], threshold, blind)


@functools.partial(jax.jit, static_argnames=("family", "repeats"))
def score_members(key, table, thresholds, noise_w, params, family: str, repeats: int):
    """Success and its standard error ``[rows, m]`` of members ``params [rows, m, p]``.

    Row ``r`` is scored with ``thresholds[r]`` and ``noise_w[r]``; every member and row sees
    the same episodes' noise (common random numbers: differences are less noisy).
    """

    def one(thr, noise, p):
        hyper = FacingHyper(threshold=thr, drive=DriveHyper(noise_w=noise))
        m = E.evaluate(key, family_policy(family, p, thr), table, hyper, repeats)
        return m["success"], E.success_stderr(m["per_start"], repeats)

    def row(args):
        thr, noise, ps = args
        return jax.vmap(lambda p: one(thr, noise, p))(ps)

    return jax.lax.map(row, (thresholds, noise_w, params))


def best_of_family(key, table, thresholds, noise_w, family: str, grid: CalibrationGrid):
    """Best member per row: ``(params [rows, p], success [rows], stderr [rows])``."""
    k1, k2, k3 = jax.random.split(key, 3)
    members = jnp.asarray(family_members(family, grid))
    rows = thresholds.shape[0]
    all_p = jnp.broadcast_to(members, (rows, *members.shape))
    s1, _ = score_members(k1, table, thresholds, noise_w, all_p, family, grid.select_repeats)
    k = min(grid.top_k, members.shape[0])
    top = jnp.argsort(-s1, axis=1, stable=True)[:, :k]  # ties: the first member on the grid
    top_p = members[top]
    s2, _ = score_members(k2, table, thresholds, noise_w, top_p, family, grid.score_repeats)
    pick = jnp.argmax(s2, axis=1)
    s3, se3 = score_members(k3, table, thresholds, noise_w, top_p, family, grid.score_repeats)
    at = jnp.arange(rows)
    return np.asarray(top_p[at, pick]), np.asarray(s3[at, pick]), np.asarray(se3[at, pick])


def rewarded_zone_deg(
    table: PerceptionTable, threshold: float, step_deg: float = 0.01
) -> tuple[float, float]:
    """The yaw window (deg) around facing where the reward test passes on the interpolated
    table (what :func:`~homing_jax.tasks.facing.table_move` judges), to ``step_deg``."""
    yaws_deg = np.arange(-40.0, 40.0 + step_deg / 2, step_deg)
    ret = jax.vmap(lambda y: table_retina(table, y))(jnp.deg2rad(jnp.asarray(yaws_deg)))
    good = np.asarray(facing_score(ret)) > threshold
    i0 = int(np.argmin(np.abs(yaws_deg)))
    if not good[i0]:
        return float("nan"), float("nan")
    lo = i0 - np.argmin(good[i0::-1]) + 1  # first cell of the run through i0
    hi = i0 + np.argmin(good[i0:]) - 1
    return round(float(yaws_deg[lo]), 2), round(float(yaws_deg[hi]), 2)


def peak_score(table: PerceptionTable) -> float:
    """The highest ``0.7 B1 + B2 + 0.7 B3`` of the table (facing the diamond)."""
    return float(np.max(np.asarray(facing_score(table.retina))))


def calibration_table(
    key: Array, table: PerceptionTable, grid: CalibrationGrid = CalibrationGrid()
) -> list[dict]:
    """One row per (threshold, noise): zone, each family's best member, score and error."""
    thr, noise = np.meshgrid(grid.thresholds, grid.noise_w, indexing="ij")
    thr_a = jnp.asarray(thr.ravel(), jnp.float32)
    noise_a = jnp.asarray(noise.ravel(), jnp.float32)
    best = {f: best_of_family(key, table, thr_a, noise_a, f, grid) for f in FAMILIES}
    peak = peak_score(table)
    rows = []
    for i, (t, w) in enumerate(zip(thr.ravel(), noise.ravel(), strict=True)):
        lo, hi = rewarded_zone_deg(table, float(t))
        row = {
            "threshold": float(t),
            "zone_lo_deg": lo,
            "zone_hi_deg": hi,
            "peak_margin": round(peak - float(t), 4),
            "noise_w": float(w),
            "fast_turn_noise_deg": float(w) * 34.0,
        }
        for f, (params, score, se) in best.items():
            row[f] = float(score[i])
            row[f + "_se"] = float(se[i])
            row[f + "_params"] = dict(
                zip(PARAM_NAMES[f], np.round(params[i].astype(float), 3).tolist(), strict=True)
            )
        row["score3"] = row["rule3"]
        row["score5"] = row[PAPER5_FAMILY]
        row["rel_err3"] = row["score3"] / PAPER_SCORES["3"] - 1.0
        row["rel_err5"] = row["score5"] / PAPER_SCORES["5"] - 1.0
        rows.append(row)
    return rows


def pick(rows: list[dict], tolerance: float = 0.1, min_margin: float = 0.03) -> dict | None:
    """The chosen row (None when no row qualifies).

    Qualifying rows have both scores within ``tolerance`` (relative) of the paper's and a
    threshold at least ``min_margin`` below the table's peak score: closer to the peak the
    reward test turns on retina differences smaller than the table-vs-MJX tolerance (0.03 per
    stripe, ``tests/test_facing.py``), so MJX and the table would not agree on the zone. Among
    them: the smallest worst relative error, then the smaller noise, then the lower threshold.
    """

    def worst(r):
        return round(max(abs(r["rel_err3"]), abs(r["rel_err5"])), 6)

    ok = [r for r in rows if worst(r) <= tolerance and r["peak_margin"] >= min_margin]
    if not ok:
        return None
    return min(ok, key=lambda r: (worst(r), r["noise_w"], r["threshold"]))


def closest(rows: list[dict]) -> dict:
    """The row with the smallest worst relative error (whether or not within tolerance)."""
    return min(rows, key=lambda r: max(abs(r["rel_err3"]), abs(r["rel_err5"])))


def markdown_table(rows: list[dict], chosen: dict | None = None) -> str:
    """Rows as a markdown table (the chosen one in bold)."""
    head = (
        "| threshold | zone (deg) | noise_w (fast-turn deg) | rule3 | overshoot5 "
        "(fast_above, slow_above) | rule5 (slow_below) |\n|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        o, q = r["overshoot5_params"], r["rule5_params"]
        cells = [
            f"{r['threshold']:.2f}",
            f"[{r['zone_lo_deg']:+.2f}, {r['zone_hi_deg']:+.2f}]",
            f"{r['noise_w']:.2f} ({r['fast_turn_noise_deg']:.2f})",
            f"{r['rule3']:.3f} +- {r['rule3_se']:.3f}",
            f"{r['overshoot5']:.3f} +- {r['overshoot5_se']:.3f} "
            f"({o['fast_above']:.2f}, {o['slow_above']:.2f})",
            f"{r['rule5']:.3f} +- {r['rule5_se']:.3f} ({q['slow_below']:.2f})",
        ]
        if chosen is not None and r is chosen:
            cells = [f"**{c}**" for c in cells]
        lines.append("| " + " | ".join(cells) + " |")
    return head + "\n".join(lines) + "\n"
