"""The DSOM paper's Figs. 4 and 5 from a facing study run directory (train/facing_study.toml).

Reads a finished sweep of ``[[axes.cases]]`` (one case per paper setting) and writes into
``--out``:

* ``<name>_fig4.png`` -- greedy success against iterations, one curve per case (mean over all
  runs of the case: its seeds x sample sets; band: mean +- std over those runs), with the
  computed best hand-made (optimal) scores of the default calibration as lines
  (``benchmarks/results/facing_optimum.json``);
* ``<name>_table.json`` and ``<name>_table.md`` -- per case: ``level`` (mean of the last 25 %
  of evaluations, mean and std over runs), ``speed_abs`` (median iterations until a run's
  smoothed curve first reaches ``--fraction`` of the best 5-action hand-made score: one
  absolute threshold for every setting), ``reached_abs`` (the fraction of runs that ever reach
  it), ``speed_rel`` (the earlier relative speed: 90 % of the run's own late level; it changes
  with run length and rewards runs that barely learn) and ``std_within`` / ``std_across``
  (stability over late evaluations, and of the level over runs)::

    homing-jax sweep train/facing_study.toml --out runs/facing_study
    python train/scripts/plot_facing.py runs/facing_study --out docs/figures
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from homing_jax.experiments.facing.protocol import summarise
from homing_jax.io.results import SweepResults

OPTIMUM = Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "facing_optimum.json"


def hand_made(path: Path = OPTIMUM) -> dict[str, float]:
    """The computed best hand-made (optimal reactive) scores of the default calibration, read
    from the committed search (``benchmarks/facing_optimum.py``)."""
    chosen = json.loads(Path(path).read_text())["chosen"]
    return {"3 actions (optimum)": chosen["opt3"], "5 actions (optimum)": chosen["opt5"]}


def _smooth(y: np.ndarray) -> np.ndarray:
    k = np.ones(3) / 3
    return np.stack([np.convolve(np.pad(s, 1, mode="edge"), k, "valid") for s in y])


def case_rows(res: SweepResults, metric: str, fraction: float) -> list[dict]:
    """One row per case: its runs pooled over seeds and sample sets."""
    by_case: dict[str, list[np.ndarray]] = {}
    iters = None
    for cfg in res.configs:
        m = res.metrics[cfg["config_id"]]
        case = cfg["overrides"].get("case", f"config {cfg['config_id']}")
        by_case.setdefault(case, []).append(np.asarray(m[metric], np.float64))
        iters = np.asarray(m["iteration"], np.float64)[0]
    threshold = fraction * max(hand_made().values())
    rows = []
    for case, parts in by_case.items():
        y = np.concatenate(parts)  # [runs, n_evals]
        rel = summarise(iters, y)
        reach = _smooth(y) >= threshold
        first = np.where(reach.any(1), reach.argmax(1), -1)
        hit = first >= 0
        rows.append({
            "case": case, "runs": int(y.shape[0]), "level": rel["level"],
            "level_std": float(y[:, -max(1, y.shape[1] // 4):].mean(1).std()),
            "speed_abs": float(np.median(iters[first[hit]])) if hit.any() else None,
            "reached_abs": float(hit.mean()), "speed_rel": rel["speed"],
            "std_within": rel["std_within"], "std_across": rel["std_across"],
            "curve_mean": y.mean(0).tolist(), "curve_std": y.std(0).tolist(),
            "iterations": iters.tolist(),
        })  # fmt: skip
    return rows


def _markdown(rows: list[dict], threshold: float) -> str:
    head = ("| setting | runs | level (mean +- std over runs) | iterations to "
            f"{threshold:.3f} (median) | runs reaching it | relative speed | std within | "
            "std across |\n|---|---|---|---|---|---|---|---|\n")  # fmt: skip
    lines = []
    for r in rows:
        sa = "-" if r["speed_abs"] is None else f"{r['speed_abs']:.0f}"
        lines.append(
            f"| {r['case']} | {r['runs']} | {r['level']:.3f} +- {r['level_std']:.3f} | {sa} | "
            f"{r['reached_abs']:.0%} | {r['speed_rel']:.0f} | {r['std_within']:.3f} | "
            f"{r['std_across']:.3f} |"
        )
    return head + "\n".join(lines) + "\n"


def _plot(path: Path, rows: list[dict], title: str) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.8))
    ax = fig.subplots()
    for r in rows:
        x, m, s = (np.asarray(r[k]) for k in ("iterations", "curve_mean", "curve_std"))
        ax.plot(x, m, label=r["case"])
        ax.fill_between(x, m - s, m + s, alpha=0.12)
    x_end = max(r["iterations"][-1] for r in rows)
    for label, v in hand_made().items():
        ax.axhline(v, ls="--", lw=0.8, color="grey")
        ax.text(x_end, v, f"hand-made {label}: {v} ", fontsize=7, va="bottom", ha="right")
    ax.set_xlabel("iterations (DSOM-Q updates)")
    ax.set_ylabel("greedy success (42 starts, paper protocol)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", help="facing study run directory")
    p.add_argument("--out", default=None, help="output folder (default: the run directory)")
    p.add_argument("--name", default=None, help="file stem (default: the run's name)")
    p.add_argument(
        "--fraction",
        type=float,
        default=0.5,
        help="absolute speed threshold, a fraction of the best hand-made score",
    )
    args = p.parse_args(argv)
    run = Path(args.run)
    res = SweepResults(run)
    rows = case_rows(res, "eval/success", args.fraction)
    out = Path(args.out or run)
    out.mkdir(parents=True, exist_ok=True)
    name = args.name or run.name
    timing = json.loads((run / "timing.json").read_text()) if (run / "timing.json").exists() else {}
    dev = timing.get("device", "?")
    n = sum(r["runs"] for r in rows)
    _plot(out / f"{name}_fig4.png", rows, f"{n} runs, band: mean +- std over runs ({dev})")
    threshold = args.fraction * max(hand_made().values())
    (out / f"{name}_table.md").write_text(_markdown(rows, threshold))
    slim = [{k: v for k, v in r.items() if not k.startswith("curve") and k != "iterations"}
            for r in rows]  # fmt: skip
    (out / f"{name}_table.json").write_text(json.dumps(slim, indent=1))
    print(_markdown(rows, threshold))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
