"""Calibration of the facing task under the paper's reward rule: diamond size x ONE turn noise.

The paper states the reward rule (``0.7 B1 + B2 + 0.7 B3 > 1.4`` on stopping) and the best
hand-made scores (0.138 with 3 actions, 0.39 with 5) but not its robot's turn noise nor the
stripe values its arena gives. Here the threshold and the weights stay the paper's, and two
unstated things are searched: the diamond's size (a scale of ``facing_arena``'s diamond; it
sets the stripe values, hence the rewarded zone) and one turn noise ``noise_w`` (the same for
the sample sets and the test). "Best hand-made" is computed, not chosen: for every row the
optimal reactive 3- and 5-action policies on the perception table
(``experiments/facing/optimum.py``: exact scores on the yaw grid, value-iteration seeds, exact local
improvement), then scored by the project's protocol (``facing_eval.evaluate``, continuous yaw,
``--repeats`` noisy episodes per start). The chosen row minimises the worst relative error of
the two protocol scores against the paper's. At the chosen row the simple rules are reference
rows (``rule3``, the best ``rule5`` and ``overshoot5`` members, the earlier VI ``planned``).

Writes JSON (``--out``; default stdout): every row, the chosen one, its optimal policies (one
action per table row) and the reference rows. ``train/scripts/plot_facing.py``,
``train/scripts/facing_paper.py`` and docs/facing.md read
``benchmarks/results/facing_optimum.json``.

    .venv/bin/python benchmarks/facing_optimum.py --out benchmarks/results/facing_optimum.json
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

import homing_jax

homing_jax.import_mjx_quietly()

PAPER = {"3": 0.138, "5": 0.39}
ACTIONS = {"3": (0, 1, 2), "5": (0, 1, 2, 3, 4)}
BASE_HALF_SIDE = 0.0764  # facing_arena's diamond (half-side, m)


def scaled_table(scale: float, window_deg: float = 46.0):
    """Perception table of facing_arena with the diamond scaled (rendered within
    ``window_deg`` of facing; every yaw beyond sees no blue in this arena, checked)."""
    from homing_jax import resources
    from homing_jax.tasks import facing as fc

    src = resources.scene_file("facing_arena").read_text()
    s = f"{BASE_HALF_SIDE * scale:.5f}"
    xml = src.replace('size="0.004 0.0764 0.0764"', f'size="0.004 {s} {s}"')
    path = resources.scene_file("facing_arena").parent / f"_scaled_{os.getpid()}_{scale:g}.xml"
    path.write_text(xml)
    try:
        task = fc.make_facing(scene=str(path))
    finally:
        path.unlink()
    n = 1440
    yaws = -np.pi + np.arange(n) * np.deg2rad(0.25)
    near = np.abs(np.rad2deg(yaws)) <= window_deg
    model = task.scene.mjx_model
    render = jax.jit(jax.vmap(lambda y: task.observe(None, model, fc.posed_data(task, model, y),
                                                     None, None)))  # fmt: skip
    ret = np.zeros((n, 3), np.float32)
    ret[near] = np.asarray(render(jnp.asarray(yaws[near].astype(np.float32))))
    return fc.PerceptionTable(
        yaw0_rad=jnp.float32(-np.pi), step_rad=jnp.float32(np.deg2rad(0.25)),
        retina=jnp.asarray(ret), turn_rad=jnp.deg2rad(jnp.asarray(fc.ACTION_ANGLES_DEG)),
    )  # fmt: skip


def optimum_row(table, threshold: float, noise_w: float, repeats: int, key) -> tuple[dict, dict]:
    """Grid-exact and protocol scores of the optimal 3/5-action policies (and the policies)."""
    from homing_jax.experiments.facing import optimum as O
    from homing_jax.experiments.facing import protocol as E
    from homing_jax.sim.robot import DriveHyper
    from homing_jax.tasks.facing import FacingHyper

    model = O.GridModel(table, threshold, noise_w)
    hyper = FacingHyper(threshold=threshold, drive=DriveHyper(noise_w=noise_w))
    reps = E.eval_repeats(noise_w, repeats)
    row, policies = {"noise_w": noise_w, "good_cells": int(model.good.sum())}, {}
    for n, acts in ACTIONS.items():
        pol, info = O.optimal_policy(model, acts)
        m = E.evaluate_plan(key, jnp.asarray(pol), table, hyper, repeats=reps)
        se = E.success_stderr(m["per_start"], reps)
        row[f"opt{n}_grid"] = round(info["score"], 4)
        row[f"opt{n}"] = round(float(m["success"]), 4)
        row[f"opt{n}_se"] = round(float(se), 4)
        row[f"informed{n}"] = round(O.informed_bound(model, acts), 4)
        row[f"opt{n}_blind_action"] = info["blind_action"]
        policies[n] = pol.astype(int).tolist()
    row["rel_err3"] = round(row["opt3"] / PAPER["3"] - 1.0, 4)
    row["rel_err5"] = round(row["opt5"] / PAPER["5"] - 1.0, 4)
    row["worst"] = max(abs(row["rel_err3"]), abs(row["rel_err5"]))
    return row, policies


def references(table, threshold: float, noise_w: float, repeats: int, key) -> dict:
    """The simple rules at one row: rule3, best rule5 / overshoot5 (grid over their levels,
    picked on one episode set, scored on another), the earlier VI plans."""
    from homing_jax.experiments.facing import calibration as C
    from homing_jax.experiments.facing import protocol as E
    from homing_jax.sim.robot import DriveHyper
    from homing_jax.tasks.facing import FacingHyper

    grid = C.CalibrationGrid(thresholds=(threshold,), noise_w=(noise_w,), score_repeats=repeats)
    thr = jnp.asarray([threshold], jnp.float32)
    nw = jnp.asarray([noise_w], jnp.float32)
    out = {}
    for fam in C.FAMILIES:
        p, s, se = C.best_of_family(key, table, thr, nw, fam, grid)
        out[fam] = {"success": round(float(s[0]), 4), "se": round(float(se[0]), 4),
                    "params": dict(zip(C.PARAM_NAMES[fam], np.round(p[0].astype(float), 3)
                                       .tolist(), strict=True))}  # fmt: skip
    hyper = FacingHyper(threshold=threshold, drive=DriveHyper(noise_w=noise_w))
    for n, acts in ACTIONS.items():
        _, m = E.best_planned(key, table, hyper, acts, E.eval_repeats(noise_w, repeats))
        out[f"planned{n}_vi"] = {"success": round(m["success"], 4), "blind_action":
                                 m["blind_action"], "plan_noise": m["plan_noise"]}  # fmt: skip
    return out


def main() -> None:
    from homing_jax.experiments.facing.calibration import rewarded_zone_deg
    from homing_jax.tasks import facing as fc

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scales", type=float, nargs="+",
                    default=[0.95, 0.948, 0.947])  # fmt: skip
    ap.add_argument("--noise", type=float, nargs="+", default=[0.06, 0.08, 0.09, 0.1, 0.12])
    ap.add_argument(
        "--coarse-scales",
        type=float,
        nargs="*",
        default=[1.0, 0.96, 0.944],
        help="scales scored at --coarse-noise only (far from the fit)",
    )
    ap.add_argument("--coarse-noise", type=float, nargs="*", default=[0.0, 0.09])
    ap.add_argument("--repeats", type=int, default=256)
    ap.add_argument("--threshold", type=float, default=1.4)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    key = jax.random.PRNGKey(3)
    t0 = time.perf_counter()
    rows, best = [], None
    plan = [(s, args.noise) for s in args.scales]
    plan += [(s, args.coarse_noise) for s in args.coarse_scales]
    for scale, noises in plan:
        table = scaled_table(scale)
        peak = float(np.max(np.asarray(fc.facing_score(table.retina))))
        zone = rewarded_zone_deg(table, args.threshold) if peak > args.threshold else (None, None)
        for w in noises:
            if peak <= args.threshold:
                rows.append({"scale": scale, "noise_w": w, "peak": peak, "good_cells": 0,
                             "opt3": 0.0, "opt5": 0.0, "worst": 1.0})  # fmt: skip
                continue
            row, pols = optimum_row(table, args.threshold, w, args.repeats, key)
            row = {"scale": scale, "peak": round(peak, 5), "zone_deg": zone, **row}
            rows.append(row)
            print(json.dumps(row), flush=True)
            if best is None or row["worst"] < best[0]["worst"]:
                best = (row, pols, table)
    chosen, policies, table = best
    refs = references(table, args.threshold, chosen["noise_w"], args.repeats, key)
    out = {
        "device": str(jax.devices()[0]),
        "wall_s": round(time.perf_counter() - t0, 1),
        "threshold": args.threshold,
        "stripe_weights": list(fc.STRIPE_WEIGHTS),
        "paper": PAPER,
        "base_half_side_m": BASE_HALF_SIDE,
        "repeats": args.repeats,
        "pick": "smallest worst relative error of the protocol scores opt3, opt5",
        "chosen": chosen,
        "references_at_chosen": refs,
        "policies_at_chosen": policies,
        "rows": rows,
    }
    text = json.dumps(out, indent=1)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    else:
        print(text)


if __name__ == "__main__":
    main()
