"""Joint calibration search of the facing task (rewarded zone x evaluation noise).

Prints JSON: device, grid, timings, the chosen row (or the closest when none meets both paper
scores within the tolerance) and, with ``--all``, every row. ``--markdown PATH`` writes the
table of the rows near the chosen point (docs/facing.md quotes it).

    .venv/bin/python benchmarks/facing_calibration.py --markdown /tmp/calibration.md
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import numpy as np

import homing_jax

homing_jax.import_mjx_quietly()  # mujoco.mjx prints import notes: keep the JSON on stdout clean


def near(rows: list[dict], row: dict, d_threshold: float, d_noise: float) -> list[dict]:
    """Rows within a box around ``row`` in (threshold, noise)."""
    return [
        r
        for r in rows
        if abs(r["threshold"] - row["threshold"]) <= d_threshold + 1e-9
        and abs(r["noise_w"] - row["noise_w"]) <= d_noise + 1e-9
    ]


def planned(table, row: dict, repeats: int) -> dict:
    """The planned 3- and 5-action policies (``facing_eval.best_planned``) under ``row``."""
    from homing_jax.experiments.facing import protocol as E
    from homing_jax.sim.robot import DriveHyper
    from homing_jax.tasks.facing import FacingHyper

    hyper = FacingHyper(threshold=row["threshold"], drive=DriveHyper(noise_w=row["noise_w"]))
    reps = E.eval_repeats(row["noise_w"], repeats)
    key = jax.random.PRNGKey(1)
    return {
        f"planned{len(acts)}": E.best_planned(key, table, hyper, acts, reps)[1]
        for acts in ((0, 1, 2), (0, 1, 2, 3, 4))
    }


def main() -> None:
    from homing_jax.experiments.facing import calibration as C
    from homing_jax.experiments.facing.cache import cached_table

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--select-repeats", type=int, default=C.CalibrationGrid.select_repeats)
    ap.add_argument("--score-repeats", type=int, default=C.CalibrationGrid.score_repeats)
    ap.add_argument("--tolerance", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--markdown", help="write the rows near the chosen point to this file")
    ap.add_argument("--all", action="store_true", help="print every row")
    ap.add_argument("--planned", action="store_true", help="planned policies at the chosen row")
    args = ap.parse_args()

    grid = C.CalibrationGrid(select_repeats=args.select_repeats, score_repeats=args.score_repeats)
    table = cached_table()
    t0 = time.perf_counter()
    rows = C.calibration_table(jax.random.PRNGKey(args.seed), table, grid)
    wall_s = time.perf_counter() - t0
    chosen = C.pick(rows, args.tolerance)
    ref = chosen if chosen is not None else C.closest(rows)
    out = {
        "device": str(jax.devices()[0]),
        "rows": len(rows),
        "members": {f: int(C.family_members(f, grid).shape[0]) for f in C.FAMILIES},
        "grid": {k: list(v) if isinstance(v, tuple) else v for k, v in vars(grid).items()},
        "wall_s_with_compile": round(wall_s, 1),
        "paper": C.PAPER_SCORES,
        "tolerance": args.tolerance,
        "met": chosen is not None,
        "chosen" if chosen is not None else "closest": ref,
        "near": near(rows, ref, 0.011, 0.011),
    }
    if args.planned:
        out["planned_at_chosen"] = planned(table, ref, args.score_repeats)
    if args.all:
        out["all"] = rows
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(C.markdown_table(out["near"], ref))
            f.write("\n" + C.markdown_table(rows, ref))
    print(json.dumps(out, indent=1, default=lambda x: float(np.asarray(x))))


if __name__ == "__main__":
    main()
