"""The Q layer's open choices in the facing study: the DSOM feature width ``sigma`` and the bias.

Reads the runs of the four specs (``train/facing_sigma_rule{,_nobias,_heldout,_heldout_nobias}
.toml``), takes each run's level by 15,000 iterations (mean of its tests in (14,000, 15,000])
and writes, paired over sample sets (the runs of one (set, seed) share their data order and
test episodes in every config):

* ``<stem>.json``: per config the mean level, the 95 % t interval over sets and, for the
  comparisons, the paired difference with its interval, p-value and sets up; the test-noise floor
  (mean |test - replicate| of the same policy, one test); every run's level (the compact copy:
  ``--from-json`` rebuilds the table and figure without the runs);
* ``<stem>.md``: the table; ``<stem>.png``: level against sigma, both Q layers, both scenarios,
  the selection sets solid and the held-out sets dashed.

    python train/scripts/facing_features.py --runs runs --out docs/figures
    python train/scripts/facing_features.py --from-json docs/figures/facing_features.json \\
        --out docs/figures
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from homing_jax.io.paired import t_interval, t_test_p

RUNS = {  # run directory -> (Q layer, sample sets)
    "facing_sigma_rule": ("bias", "selection"),
    "facing_sigma_rule_nobias": ("no bias", "selection"),
    "facing_sigma_rule_heldout": ("bias", "held-out"),
    "facing_sigma_rule_heldout_nobias": ("no bias", "held-out"),
}
WINDOW = (14000, 15000)  # "by 15,000 iterations": the tests in (14,000, 15,000]
OPTIMUM = {"5": 0.402, "3": 0.1385}  # the calibrated hand-made optima (docs/facing.md)
TARGET = {"5": 0.29, "3": 0.10}


def run_levels(run: Path) -> tuple[list[dict], float]:
    """Every run's level by 15k (keyed by scenario, sigma, set, seed) and the noise floor."""
    summary = {r["config_id"]: r for r in json.loads((run / "summary.json").read_text())}
    index = json.loads((run / "metrics" / "index.json").read_text())
    rows, gaps = [], []
    for g in index["groups"]:
        z = np.load(run / "metrics" / g["file"])
        it = z["iteration"][0]
        win = (it > WINDOW[0]) & (it <= WINDOW[1])
        for i, name in enumerate(g["runs"]):
            cfg = summary[int(name[1:5])]
            rows.append(
                {
                    "scenario": cfg["case"].split()[0],
                    "sigma": float(cfg["learner.sigma"]),
                    "set": int(cfg["data.index"]),
                    "seed": int(name.split("_s")[1]),
                    "level": float(z["eval/success"][i][win].mean()),
                }
            )
            gaps.append(np.abs(z["eval/success"][i] - z["eval/success_replicate"][i]).mean())
    return rows, float(np.mean(gaps))


def _by_set(rows: list[dict], scenario: str, sigma: float) -> dict[int, float]:
    sel = [r for r in rows if r["scenario"] == scenario and r["sigma"] == sigma]
    return {
        s: float(np.mean([r["level"] for r in sel if r["set"] == s]))
        for s in sorted({r["set"] for r in sel})
    }


def paired(a: dict[int, float], b: dict[int, float]) -> dict:
    """``b - a`` paired over the sets both hold: mean, 95 % t interval, p, sets up."""
    d = np.array([b[s] - a[s] for s in sorted(a) if s in b])
    return {
        "diff": round(float(d.mean()), 4),
        "ci95": [round(v, 4) for v in t_interval(d)[1:]],
        "p": t_test_p(d),
        "sets_up": int((d > 0).sum()),
        "sets": len(d),
    }


def analyse(levels: dict[str, list[dict]], floors: dict[str, float]) -> dict:
    """The table's rows: per (Q layer, sets, scenario, sigma) the level and its comparisons."""
    table = []
    for run, (layer, sets) in RUNS.items():
        if run not in levels:
            continue
        rows = levels[run]
        bias_run = next(r for r, v in RUNS.items() if v == ("bias", sets))
        for scen in ("5", "3"):
            for sigma in sorted({r["sigma"] for r in rows}, reverse=True):
                mine = _by_set(rows, scen, sigma)
                x = np.array(list(mine.values()))
                row = {
                    "q_layer": layer,
                    "sets": sets,
                    "scenario": f"{scen} actions",
                    "sigma": sigma,
                    "level": round(float(x.mean()), 4),
                    "ci95": [round(v, 4) for v in t_interval(x)[1:]],
                    "of_optimum": round(float(x.mean()) / OPTIMUM[scen], 3),
                    "target": TARGET[scen],
                    "noise_floor_one_test": round(floors[run], 4),
                }
                earlier = _by_set(levels.get(bias_run, []), scen, 0.15)
                if earlier and not (layer == "bias" and sigma == 0.15):
                    row["vs_earlier"] = paired(earlier, mine)  # bias, sigma 0.15
                if layer == "no bias" and bias_run in levels:
                    row["vs_bias_same_sigma"] = paired(_by_set(levels[bias_run], scen, sigma), mine)
                table.append(row)
    return {"window": list(WINDOW), "optimum": OPTIMUM, "target": TARGET, "rows": table}


def _fmt(c: dict | None) -> str:
    if not c:
        return "-"
    return (
        f"{c['diff']:+.3f} [{c['ci95'][0]:+.3f}, {c['ci95'][1]:+.3f}], p {c['p']:.1g}, "
        f"{c['sets_up']}/{c['sets']}"
    )


def markdown(result: dict) -> str:
    head = (
        "| Q layer | sets | scenario | sigma | level by 15k (95 % CI over sets) | of optimum "
        "| vs the earlier (bias, sigma 0.15), paired | no bias vs bias, same sigma |"
    )
    lines = [head, "|" + "---|" * 8]
    for r in result["rows"]:
        lines.append(
            f"| {r['q_layer']} | {r['sets']} | {r['scenario']} | {r['sigma']:g} | "
            f"{r['level']:.3f} [{r['ci95'][0]:.3f}, {r['ci95'][1]:.3f}] | "
            f"{100 * r['of_optimum']:.0f} % | {_fmt(r.get('vs_earlier'))} | "
            f"{_fmt(r.get('vs_bias_same_sigma'))} |"
        )
    floors = sorted({r["noise_floor_one_test"] for r in result["rows"]})
    lines.append("")
    lines.append(
        "Test-noise floor of one test (mean |test - replicate|): "
        f"{floors[0]:.3f}-{floors[-1]:.3f}; a level averages 2 tests x 10 seeds per set."
    )
    return "\n".join(lines) + "\n"


def figure(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharex=True)
    for ax, scen in zip(axes, ("5", "3"), strict=True):
        for layer, color in (("no bias", "C0"), ("bias", "C3")):
            for sets, style in (("selection", "-o"), ("held-out", "--s")):
                rs = [
                    r
                    for r in result["rows"]
                    if r["q_layer"] == layer
                    and r["sets"] == sets
                    and r["scenario"] == f"{scen} actions"
                ]
                if not rs:
                    continue
                rs.sort(key=lambda r: r["sigma"])
                x = [r["sigma"] for r in rs]
                y = [r["level"] for r in rs]
                lo = [r["level"] - r["ci95"][0] for r in rs]
                hi = [r["ci95"][1] - r["level"] for r in rs]
                label = f"{'paper' if layer == 'no bias' else 'earlier'} Q layer ({layer}), {sets}"
                ax.errorbar(x, y, yerr=[lo, hi], fmt=style, color=color, label=label, capsize=3)
        ax.axhline(OPTIMUM[scen], color="k", ls="--", lw=1, label="hand-made optimum")
        ax.axhline(TARGET[scen], color="k", ls=":", lw=1, label="target")
        ax.set_xscale("log")
        ax.set_xlabel("DSOM feature width sigma")
        ax.set_title(f"{scen} actions, eps_L 0.1")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("greedy success by 15,000 iterations")
    axes[1].legend(fontsize=7, loc="lower left")
    fig.suptitle(
        "DSOM-Q on the default sample sets: mean over 10 sets x 10 seeds, 95 % CI over sets"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="runs")
    ap.add_argument("--from-json", default=None, help="rebuild from a compact copy")
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--stem", default="facing_features")
    a = ap.parse_args(argv)
    if a.from_json:
        data = json.loads(Path(a.from_json).read_text())
        levels, floors = data["levels"], data["floors"]
    else:
        levels, floors = {}, {}
        for run in RUNS:
            d = Path(a.runs) / run
            if (d / "summary.json").is_file():
                levels[run], floors[run] = run_levels(d)
    if not levels:
        raise SystemExit(f"no run of {sorted(RUNS)} under {a.runs}")
    result = analyse(levels, floors)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    result["floors"], result["levels"] = floors, levels
    (out / f"{a.stem}.json").write_text(json.dumps(result, indent=1) + "\n")
    (out / f"{a.stem}.md").write_text(markdown(result))
    figure(result, out / f"{a.stem}.png")
    print(markdown(result))


if __name__ == "__main__":
    main()
