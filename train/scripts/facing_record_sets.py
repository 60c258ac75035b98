"""Record the facing study's fixed sample sets into ``train/facing_cache/`` and print how many
rewarded transitions each holds (``experiments/facing/collect.py::record_sets``).

    python train/scripts/facing_record_sets.py --collect rule --seeds 0-11
    python train/scripts/facing_record_sets.py --collect rule --source mjx --seeds 0-11

Table sets take about a second each on a CPU; MJX sets minutes (a GPU helps).
"""

from __future__ import annotations

import argparse
import json

from homing_jax.experiments.facing.cache import CACHE_DIR
from homing_jax.experiments.facing.collect import record_sets
from homing_jax.experiments.facing.data import COLLECT_POLICIES


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--source", choices=("table", "mjx"), default="table")
    ap.add_argument("--collect", choices=COLLECT_POLICIES, required=True)
    ap.add_argument("--calibration", default="paper_rule")
    ap.add_argument("--seeds", type=_seeds, default=_seeds("0-9"))
    ap.add_argument("--out", default=str(CACHE_DIR))
    a = ap.parse_args(argv)
    counts = record_sets(a.source, a.seeds, a.calibration, a.collect, a.out)
    print(json.dumps({"source": a.source, "collect": a.collect, "calibration": a.calibration,
                      "rewarded": counts}))  # fmt: skip


if __name__ == "__main__":
    main()
