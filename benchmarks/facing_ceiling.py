"""Data ceiling of every facing sample set (``experiments/facing/ceiling.py``) beside the optimum.

For each sample set of a calibration: its rewarded transitions (all actions, and those of the
3-action scenario), and the best exact protocol score of the greedy policy of the set's
empirical-MDP Q-function over the state partitions of ``facing_ceiling.BINS_DEG``, for 3 and 5
actions; the Monte Carlo protocol (``facing_eval.evaluate``, ``--repeats`` episodes per start)
re-scores each ceiling policy. The planned optimum comes from
``benchmarks/results/facing_optimum.json``. Prints JSON (``--out`` writes it)::

    .venv/bin/python benchmarks/facing_ceiling.py --samples mjx \
        --out benchmarks/results/facing_ceiling_mjx.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import homing_jax

homing_jax.import_mjx_quietly()

OPTIMUM = Path(__file__).resolve().parent / "results" / "facing_optimum.json"


def main() -> None:
    from homing_jax.experiments.facing import ceiling as Cl
    from homing_jax.experiments.facing import protocol as E
    from homing_jax.experiments.facing.cache import cached_table
    from homing_jax.experiments.facing.data import cached_samples
    from homing_jax.sim.robot import DriveHyper
    from homing_jax.tasks import facing as fc

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calibration", default=fc.DEFAULT_CALIBRATION)
    ap.add_argument("--samples", default="mjx", choices=("mjx", "table"))
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(10)))
    ap.add_argument("--collect", default="uniform", help="the sets' recording policy (cached)")
    ap.add_argument("--repeats", type=int, default=256)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    cal = fc.calibration(args.calibration)
    table = cached_table(scene=cal.scene)
    own = None if cal.scene == "facing_arena" else args.calibration
    hyper = fc.FacingHyper(threshold=cal.threshold, drive=DriveHyper(noise_w=cal.eval_noise_w))
    reps = E.eval_repeats(cal.eval_noise_w, args.repeats)
    t0 = time.perf_counter()
    sets = []
    for seed in args.seeds:
        s = cached_samples(args.samples, 2000, seed, calibration_name=own, collect=args.collect)
        s = Cl.relabel(s, cal.threshold)
        row = {
            "seed": seed,
            "rewarded": int(np.asarray(s.reward).sum()),
            "episodes": int(np.sum(np.asarray(s.terminated) | np.asarray(s.truncated))),
        }
        for n, acts in (("3", (0, 1, 2)), ("5", (0, 1, 2, 3, 4))):
            c = Cl.data_ceiling(table, s, cal.threshold, cal.eval_noise_w, acts)
            mc = E.evaluate_plan(jax.random.PRNGKey(seed), jnp.asarray(c["policy"]), table,
                                 hyper, repeats=reps)  # fmt: skip
            row[f"ceiling{n}"] = round(c["ceiling"], 4)
            row[f"ceiling{n}_protocol"] = round(float(mc["success"]), 4)
            row[f"ceiling{n}_bin_deg"] = c["bin_deg"]
            row[f"ceiling{n}_by_bin"] = {str(k): round(v, 4) for k, v in c["by_bin"].items()}
            row[f"rewarded{n}"] = c["rewarded"]
        sets.append(row)
        print(json.dumps(row), flush=True)
    opt = json.loads(OPTIMUM.read_text()) if OPTIMUM.is_file() else None

    def mean(k):
        return round(float(np.mean([r[k] for r in sets])), 4)

    out = {
        "device": str(jax.devices()[0]),
        "wall_s": round(time.perf_counter() - t0, 1),
        "calibration": args.calibration,
        "samples": args.samples,
        "collect": args.collect,
        "bins_deg": list(Cl.BINS_DEG),
        "mean": {
            k: mean(k)
            for k in (
                "rewarded",
                "rewarded3",
                "ceiling3",
                "ceiling5",
                "ceiling3_protocol",
                "ceiling5_protocol",
            )
        },  # fmt: skip
        "optimum": None if opt is None else {k: opt["chosen"][k] for k in ("opt3", "opt5")},
        "sets": sets,
    }
    text = json.dumps(out, indent=1)
    if args.out:
        Path(args.out).write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
