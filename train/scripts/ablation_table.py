"""The ablation table of a spec's cases: greedy test outcomes per case, paired against a base.

Reads ``<runs>/<spec>@<case>/eval_<room>.json`` (``homing-jax eval``, 100 greedy episodes per
seed; the per-case directories of ``train/scripts/split_cases.py``) or one ``<runs>/<spec>``
directory holding every case (``configs.json`` names them). Every case is tested on the same
episodes per seed (each directory's config 0 under the same seeds), so the difference to the
base case is paired over seeds: its mean, a 95 % t interval and a two-sided sign-flip
(permutation) p-value. The test-noise floor printed beside it is the binomial standard error of
a seed-mean success over ``seeds x episodes`` test episodes at the base's rate. Writes under
``--out``: ``<stem>.json``, ``<stem>_table.md`` and ``<stem>.png`` (success per seed per case
with the seed mean, collisions beside).

    python train/scripts/ablation_table.py --runs runs --spec dqn_report_ablation \\
        --base report --out docs/figures --stem dqn_report_ablation_h100 --device "1x H100"
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from pathlib import Path

import numpy as np

from homing_jax.io.paired import t_interval

METRICS = ("success_rate", "collision_rate", "timeout_rate", "spl")


def _per_seed(entry: dict) -> dict[str, np.ndarray]:
    seeds = entry["per_seed"]
    return {m: np.array([s[m] for s in seeds], float) for m in METRICS} | {
        "episodes": np.array([s.get("episodes", 100.0) for s in seeds], float)
    }


def read_cases(runs: Path, spec: str, room: str) -> dict[str, dict[str, np.ndarray]]:
    """``case -> metric -> per-seed values`` of the greedy test in ``room``."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for d in sorted(runs.glob(f"{spec}@*")):
        f = d / f"eval_{room}.json"
        if f.is_file():
            row = _per_seed(json.loads(f.read_text())[0])
            row["status"] = "finished" if (d / "metrics" / "index.json").is_file() else "PARTIAL"
            out[d.name.split("@", 1)[1]] = row
    one = runs / spec
    if (one / f"eval_{room}.json").is_file():
        configs = json.loads((one / "configs.json").read_text())
        for entry in json.loads((one / f"eval_{room}.json").read_text()):
            cfg = configs[entry["config_id"]] if isinstance(configs, list) else {}
            name = str(cfg.get("case", entry["config_id"])) if isinstance(cfg, dict) else None
            out.setdefault(name or str(entry["config_id"]), _per_seed(entry))
    return out


def sign_flip_p(d: np.ndarray) -> float:
    """Two-sided p-value of the paired differences ``d`` by flipping signs (exact up to 2^16
    patterns)."""
    n = len(d)
    obs = abs(d.mean())
    if n <= 16:
        flips = np.array(list(itertools.product((1.0, -1.0), repeat=n)))
    else:
        flips = np.random.default_rng(0).choice((1.0, -1.0), size=(65536, n))
    return float(np.mean(np.abs((flips * d).mean(axis=1)) >= obs - 1e-12))


def paired(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """Paired difference ``a - b`` over seeds: mean, 95 % t interval, sign-flip p-value."""
    n = min(len(a), len(b))
    d = a[:n] - b[:n]
    m, lo, hi = t_interval(d) if n > 1 else (float(d.mean()), float("nan"), float("nan"))
    return {"diff": m, "lo": lo, "hi": hi, "p": sign_flip_p(d), "n": n}


def summarise(cases: dict, base: str) -> dict:
    """The table's rows (base first) with the paired differences to ``base``."""
    if base not in cases:
        raise SystemExit(f"no base case {base!r} among {sorted(cases)}")
    b = cases[base]
    n_ep = float(b["episodes"].sum())
    p = float(b["success_rate"].mean())
    floor = math.sqrt(max(p * (1 - p), 1e-12) / n_ep)
    rows = []
    for name in [base, *sorted(c for c in cases if c != base)]:
        c = cases[name]
        row = {"case": name, "seeds": int(len(c["success_rate"])),
               "status": c.get("status", "finished")}  # fmt: skip
        for m in METRICS:
            v = c[m]
            row[m] = {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max()),
                      "per_seed": [round(float(x), 4) for x in v]}  # fmt: skip
        if name != base:
            row["vs_base"] = {m: paired(c[m], b[m]) for m in ("success_rate", "collision_rate")}
        rows.append(row)
    return {"base": base, "noise_floor_success": floor, "rows": rows}


def _fmt(r: dict, m: str) -> str:
    v = r[m]
    return f"{v['mean']:.2f} [{v['min']:.2f}, {v['max']:.2f}]"


def table_md(s: dict, title: str) -> str:
    lines = [
        f"{title}",
        "",
        "| case | greedy success | collision | timeout | success vs base (paired, 95 % CI, p) "
        "| run |",
        "|---|---|---|---|---|---|",
    ]
    for r in s["rows"]:
        vs = r.get("vs_base", {}).get("success_rate")
        cmp = "base" if vs is None else (
            f"{vs['diff']:+.3f} [{vs['lo']:+.3f}, {vs['hi']:+.3f}], p = {vs['p']:.3f}")  # fmt: skip
        lines.append(
            f"| {r['case']} | {_fmt(r, 'success_rate')} | {_fmt(r, 'collision_rate')} | "
            f"{_fmt(r, 'timeout_rate')} | {cmp} | {r['status']} |"
        )
    lines += ["", f"Test-noise floor of a seed-mean success (binomial, base rate, all its test "
              f"episodes): {s['noise_floor_success']:.3f}."]  # fmt: skip
    return "\n".join(lines) + "\n"


def plot(s: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = s["rows"]
    fig, axs = plt.subplots(1, 2, figsize=(11, 0.45 * len(rows) + 1.6), sharey=True)
    for ax, m, label in ((axs[0], "success_rate", "greedy success"),
                         (axs[1], "collision_rate", "collision")):  # fmt: skip
        for i, r in enumerate(rows):
            v = r[m]["per_seed"]
            ax.scatter(v, [i] * len(v), s=14, alpha=0.6, color="tab:blue" if i else "tab:green")
            ax.plot([r[m]["mean"]] * 2, [i - 0.3, i + 0.3], color="k", lw=2)
        ax.set_xlabel(f"{label} (100 test episodes per seed; bar: seed mean)")
        ax.set_xlim(-0.02, 1.02)
        ax.grid(axis="x", alpha=0.3)
    axs[0].axvline(1.0, color="tab:red", ls="--", lw=1, label="report: 100/100")
    axs[0].legend(loc="lower left", fontsize=8)
    axs[0].set_yticks(range(len(rows)), [r["case"] for r in rows])
    axs[0].invert_yaxis()
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, default=Path("runs"))
    ap.add_argument("--spec", default="dqn_report_ablation")
    ap.add_argument("--base", default="report")
    ap.add_argument("--room", default="room8")
    ap.add_argument("--out", type=Path, default=Path("docs/figures"))
    ap.add_argument("--stem", default="dqn_report_ablation")
    ap.add_argument("--device", default="")
    a = ap.parse_args(argv)
    cases = read_cases(a.runs, a.spec, a.room)
    if not cases:
        raise SystemExit(f"no eval_{a.room}.json under {a.runs}/{a.spec}[@case]")
    s = summarise(cases, a.base)
    s.update(spec=a.spec, room=a.room, device=a.device)
    title = f"{a.spec}: greedy test in {a.room}" + (f" ({a.device})" if a.device else "")
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / f"{a.stem}.json").write_text(json.dumps(s, indent=1) + "\n")
    (a.out / f"{a.stem}_table.md").write_text(table_md(s, f"**{title}**"))
    plot(s, a.out / f"{a.stem}.png", title)
    print(table_md(s, title))


if __name__ == "__main__":
    main()
