"""Greedy learning curves against wall-clock seconds, and the results table, from run dirs.

Reads finished sweep directories (``homing-jax sweep SPEC --out RUN``) whose trainer logs a
greedy test every chunk (``eval_in_chunk``: ``eval/success_rate``, ``eval/spl``) and writes, per
run directory, ``<name>_curves.png`` (greedy success against seconds since the first chunk was
dispatched: mean over seeds, min-max band) and ``<name>_table.json`` / ``.md`` (final greedy
success and SPL with mean, min and max over seeds; seconds to reach 0.95 and 0.99 mean greedy
success, chunk compile included, and with the launcher's set-up and init compile too)::

    python train/scripts/plot_runs.py runs/dqn_room8_camera runs/dqn_partitions_camera \
        --out docs/figures

Any ``eval*.json`` written by ``homing-jax eval RUN key=value --out RUN/eval_<room>.json``
(cross-room tests) is added to the table as extra rows.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from homing_jax.io.results import SweepResults

LEVELS = (0.95, 0.99)


def _chunk_seconds(run: Path) -> np.ndarray:
    """Cumulative seconds after each chunk of group 0, batch 0 (one batch per group)."""
    timing = json.loads((run / "timing.json").read_text())
    rows = sorted((c for c in timing["chunks"] if c["group"] == 0 and c["batch"] == 0),
                  key=lambda c: c["chunk"])  # fmt: skip
    return np.cumsum([c["seconds"] for c in rows]), timing


def summarise_run(run: Path, metric: str = "eval/success_rate") -> dict:
    """The table row of one run directory (config 0)."""
    res = SweepResults(run)
    m = res.metrics[0]
    succ = np.asarray(m[metric], np.float64)  # [seeds, T]
    spl = np.asarray(m.get("eval/spl", np.zeros_like(succ)), np.float64)
    secs, timing = _chunk_seconds(run)
    phases = timing.get("phases", {})
    before = float(phases.get("setup_s", 0.0) + phases.get("init_s", 0.0))
    mean = succ.mean(0)
    row = {
        "run": run.name,
        "seeds": int(succ.shape[0]),
        "device": timing.get("device", "?"),
        "final_success_mean": float(succ[:, -1].mean()),
        "final_success_min": float(succ[:, -1].min()),
        "final_success_max": float(succ[:, -1].max()),
        "final_spl_mean": float(spl[:, -1].mean()),
        "final_spl_min": float(spl[:, -1].min()),
        "final_spl_max": float(spl[:, -1].max()),
        "env_steps_per_seed": float(np.asarray(m["env_steps"])[:, -1].mean()),
        "train_s": float(secs[-1]) if len(secs) else float("nan"),
        "total_s": float(phases.get("total_s", float("nan"))),
    }
    for lv in LEVELS:
        hit = np.flatnonzero(mean >= lv)
        t = float(secs[hit[0]]) if hit.size and hit[0] < len(secs) else None
        row[f"s_to_{lv}"] = t
        row[f"s_to_{lv}_with_setup"] = None if t is None else t + before
    return row, secs, succ


def _cross_rows(run: Path) -> list[dict]:
    rows = []
    for path in sorted(run.glob("eval*.json")):
        for r in json.loads(path.read_text()):
            rows.append({"run": f"{run.name} ({path.stem})", "seeds": len(r.get("per_seed", [])),
                         "success_mean": r["success_rate"], "success_min": r["success_rate_min"],
                         "success_max": r["success_rate_max"], "spl_mean": r.get("spl"),
                         "spl_min": r.get("spl_min"), "spl_max": r.get("spl_max")})  # fmt: skip
    return rows


def _plot(path: Path, curves: list[tuple[str, np.ndarray, np.ndarray]], device: str) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4.2))
    ax = fig.subplots()
    for label, secs, succ in curves:
        ax.plot(secs, succ.mean(0), label=f"{label} (mean of {succ.shape[0]} seeds)")
        ax.fill_between(secs, succ.min(0), succ.max(0), alpha=0.2)
    ax.axhline(1.0, color="grey", lw=0.5)
    ax.set_xlabel(f"seconds since the first chunk ({device})")
    ax.set_ylabel("greedy success (100 test episodes)")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("band: min-max over seeds")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", help="run directories")
    p.add_argument("--out", default=None, help="output folder (default: each run directory)")
    p.add_argument("--name", default=None, help="file stem (default: the first run's name)")
    args = p.parse_args(argv)
    rows, cross, curves = [], [], []
    for r in args.runs:
        run = Path(r)
        row, secs, succ = summarise_run(run)
        rows.append(row)
        cross += _cross_rows(run)
        curves.append((run.name, secs, succ))
    out = Path(args.out or args.runs[0])
    out.mkdir(parents=True, exist_ok=True)
    name = args.name or Path(args.runs[0]).name
    _plot(out / f"{name}_curves.png", curves, rows[0]["device"])
    (out / f"{name}_table.json").write_text(json.dumps({"runs": rows, "cross": cross}, indent=1))
    print(json.dumps({"runs": rows, "cross": cross}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
