"""The DSOM paper's Figs. 4 and 5, its Section 5 claims and the study tables, from outputs.

Reads a facing sweep -- a run directory, or the compact copy ``<prefix>.npz`` /
``<prefix>.json`` written by :func:`compact` (successes out of 42 per evaluation as uint8, the
configs, the launcher's summary and timing) -- and the committed references:
``benchmarks/results/facing_optimum.json`` (the planned optimum of the calibration) and
``benchmarks/results/facing_ceiling_<samples>.json`` (each sample set's certainty-equivalent
reference). Writes into ``--out``, for ``--name`` (default: the sweep's name):

* ``<name>_table.json`` / ``.md``: per case, pooled over sample sets and seeds -- the level by
  15,000 iterations (mean of the evaluations in (14,000, 15,000]), its share of the data
  ceiling and of the optimum, the late level (last 25 %), jitter (mean absolute change between
  consecutive evaluations), the launcher's overall measure (``io/summary.py::overall_measure``)
  and its rank on each half of the sample sets (0-4, 5-9);
* with ``--paper`` (the Figs. 4 / 5 study): ``<name>_fig4.png``, ``<name>_fig5.png`` and
  ``<name>_claims.json`` / ``.md`` (each claim of the paper's Section 5: holds / does not hold,
  with the numbers); otherwise ``<name>_curves.png``.

    python train/scripts/facing_paper.py runs/facing_study --paper --out docs/figures
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr, ttest_rel

from homing_jax.io.summary import overall_measure

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "benchmarks" / "results"
N_STARTS = 42


def compact(run: str | Path, prefix: str | Path) -> None:
    """Write the compact copy of a sweep run directory (see the module docstring)."""
    from homing_jax.io.results import SweepResults

    res = SweepResults(Path(run))
    arrays, configs = {}, []
    for c in res.configs:
        m = res.metrics[c["config_id"]]
        arrays[f"s{c['config_id']}"] = np.round(np.asarray(m["eval/success"]) * N_STARTS
                                                ).astype(np.uint8)  # fmt: skip
        arrays["iteration"] = np.asarray(m["iteration"])[0]
        configs.append({"config_id": c["config_id"], "overrides": c["overrides"]})
    np.savez_compressed(f"{prefix}.npz", **arrays)
    timing = json.loads((Path(run) / "timing.json").read_text())
    Path(f"{prefix}.json").write_text(json.dumps(
        {"name": Path(run).name, "configs": configs, "summary": res.summary, "timing": timing},
        default=float))  # fmt: skip


def load(src: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray], dict]:
    """``(iterations [T], case -> success [sets, seeds, T], meta)`` of a sweep."""
    src = Path(src)
    if src.is_dir():
        prefix = Path("/tmp") / f"facing_compact_{src.name}"
        compact(src, prefix)
        src = prefix
    meta = json.loads(Path(f"{src}.json").read_text())
    z = np.load(f"{src}.npz")
    by: dict[str, dict[int, np.ndarray]] = {}
    for c in meta["configs"]:
        o = c["overrides"]
        case = o.get("case", "all")
        by.setdefault(case, {})[int(o.get("data.index", 0))] = z[f"s{c['config_id']}"] / N_STARTS
    cases = {k: np.stack([v[i] for i in sorted(v)]) for k, v in by.items()}
    return np.asarray(z["iteration"], np.float64), cases, meta


def window(x: np.ndarray, y: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Per-run mean over evaluations with ``lo < iteration <= hi`` (``y [..., T]``)."""
    sel = (x > lo) & (x <= hi)
    if not sel.any():
        raise ValueError(f"no evaluation in ({lo}, {hi}]")
    return y[..., sel].mean(-1)


def set_se(v: np.ndarray) -> float:
    """Standard error of a mean over runs ``v [sets, seeds]``, sets as the unit (runs of one
    set share its data, so they are not independent)."""
    per_set = v.mean(1)
    return float(per_set.std(ddof=1) / np.sqrt(len(per_set))) if len(per_set) > 1 else 0.0


def references(samples: str) -> tuple[dict, dict | None]:
    opt = json.loads((RESULTS / "facing_optimum.json").read_text())["chosen"]
    path = RESULTS / f"facing_ceiling_{samples}.json"
    ceil = json.loads(path.read_text()) if path.is_file() else None
    return opt, ceil


def n_actions(case: str) -> str:
    return "3" if case.startswith("3 actions") else "5"


def case_table(x, cases, opt, ceil, at: float = 15000.0) -> list[dict]:
    """One row per case (see the module docstring)."""
    rows, half = [], {}
    for case, y in cases.items():
        n = n_actions(case)
        lvl = window(x, y, at - 1000.0, at) if x[-1] >= at else window(x, y, 0.75 * x[-1], x[-1])
        late = window(x, y, 0.75 * x[-1], x[-1])
        om = overall_measure(y.reshape(-1, y.shape[-1]))
        row = {"case": case, "runs": int(y.shape[0] * y.shape[1]), "level_15k": float(lvl.mean()),
               "level_15k_se": set_se(lvl), "level_late": float(late.mean()),
               "late_se": set_se(late), "jitter": om["jitter"], "auc": om["auc"],
               "overall": om["overall"], f"optimum{n}": opt[f"opt{n}"],
               "of_optimum": float(lvl.mean()) / opt[f"opt{n}"]}  # fmt: skip
        if ceil is not None:
            c = np.asarray([s[f"ceiling{n}"] for s in ceil["sets"]])[: y.shape[0]]
            row["ceiling"] = float(c.mean())
            row["of_ceiling"] = float(lvl.mean()) / float(c.mean()) if c.mean() > 0 else None
        for h, sl in (("a", slice(0, y.shape[0] // 2)), ("b", slice(y.shape[0] // 2, None))):
            half.setdefault(h, []).append(
                overall_measure(y[sl].reshape(-1, y.shape[-1]))["overall"]
            )
        rows.append(row)
    for h, vals in half.items():
        ranks = np.argsort(np.argsort(-np.asarray(vals))) + 1
        for r, k in zip(rows, ranks, strict=True):
            r[f"rank_half_{h}"] = int(k)
    if len(rows) > 2:
        rho = spearmanr(half["a"], half["b"]).statistic
        for r in rows:
            r["rank_spearman_halves"] = float(rho)
    return rows


def markdown(rows: list[dict]) -> str:
    ceil = "ceiling" in rows[0]
    head = (
        "| setting | runs | level by 15k (+- se) | of optimum | "
        + ("CE reference | of CE reference | " if ceil else "")
        + "late level | jitter (consecutive tests) | overall | rank (sets 0-4 / 5-9) |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        cells = [
            r["case"],
            str(r["runs"]),
            f"{r['level_15k']:.3f} +- {r['level_15k_se']:.3f}",
            f"{r['of_optimum']:.0%}",
        ]
        if ceil:
            oc = "-" if r["of_ceiling"] is None else f"{r['of_ceiling']:.0%}"
            cells += [f"{r['ceiling']:.3f}", oc]
        cells += [
            f"{r['level_late']:.3f} +- {r['late_se']:.3f}",
            f"{r['jitter']:.3f}",
            f"{r['overall']:.3f}",
            f"{r['rank_half_a']} / {r['rank_half_b']}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    rho = rows[0].get("rank_spearman_halves")
    tail = "" if rho is None else f"\nSpearman correlation of the halves' rankings: {rho:.2f}\n"
    return "\n".join(lines) + "\n" + tail


# ----------------------------------------------------------------------------- the paper


def _get(cases: dict, prefix: str) -> np.ndarray:
    if prefix in cases:
        return cases[prefix]
    hits = [k for k in cases if k.startswith(prefix)]
    if len(hits) != 1:
        raise KeyError(f"case {prefix!r}: {hits or 'none'} among {list(cases)}")
    return cases[hits[0]]


def _speed(x: np.ndarray, y: np.ndarray, frac: float = 0.9) -> float:
    """First iteration at which the run-mean curve (smoothed over 10 evaluations) reaches
    ``frac`` of its maximum."""
    m = y.reshape(-1, y.shape[-1]).mean(0)
    k = min(10, len(m))
    sm = np.convolve(np.pad(m, (k - 1, 0), mode="edge"), np.ones(k) / k, "valid")
    return float(x[int(np.argmax(sm >= frac * sm.max()))])


def claims(x: np.ndarray, cases: dict) -> list[dict]:
    """The paper's Section 5 claims against the study (the tests were written before the
    study was read; ``holds`` is their verdict)."""
    s3, s3b = _get(cases, "3 actions, eps_L 0.05"), _get(cases, "3 actions, eps_L 0.1")
    s5a, s5 = _get(cases, "5 actions, eps_L 0.05"), _get(cases, "5 actions, eps_L 0.1")
    d01 = _get(cases, "developmental N_B 5000, eps_L 0.1 -> 0.01")
    dev = {nb: _get(cases, f"developmental N_B {nb}, eps_L 0.1") for nb in (5000, 10000, 15000)}
    end = x[-1]
    out = []

    def add(claim, test, holds, **numbers):
        out.append({"claim": claim, "test": test, "holds": bool(holds),
                    **{k: round(float(v), 4) for k, v in numbers.items()}})  # fmt: skip

    l3, l5 = window(x, s3b, end / 2, end), window(x, s5, end / 2, end)
    add("5 actions learn a better policy than 3 (Fig. 4)",
        "level over the second half, eps_L 0.1: 5 actions > 3 actions by > 2 se",
        l5.mean() - l3.mean() > 2 * np.hypot(set_se(l5), set_se(l3)),
        level3=l3.mean(), level5=l5.mean())  # fmt: skip
    sp = _speed(x, s5)
    add("5,000 to 15,000 iterations are needed to learn (Sec. 5)",
        "5 actions, eps_L 0.1: the smoothed mean curve reaches 90 % of its maximum "
        "between 5,000 and 15,000 iterations", 5000 <= sp <= 15000, iterations=sp)  # fmt: skip
    jit = {
        k: overall_measure(v.reshape(-1, v.shape[-1]))["jitter"]
        for k, v in (("3a", s3b), ("5a", s5), ("5a_0.05", s5a), ("3a_0.05", s3))
    }
    late5 = window(x, s5, end / 2, end).mean()
    add("performance changes a lot within 100 iterations (Sec. 6)",
        "5 actions, eps_L 0.1: mean absolute change between consecutive evaluations "
        "(100 iterations) >= 20 % of the second-half level", jit["5a"] >= 0.2 * late5,
        jitter=jit["5a"], level=late5)  # fmt: skip
    add("a lower eps_L limits the variability (Fig. 4)",
        "jitter at eps_L 0.05 below eps_L 0.1, for 3 and for 5 actions",
        jit["5a_0.05"] < jit["5a"] and jit["3a_0.05"] < jit["3a"],
        jitter5_005=jit["5a_0.05"], jitter5_01=jit["5a"], jitter3_005=jit["3a_0.05"],
        jitter3_01=jit["3a"])  # fmt: skip
    thr = 0.5 * window(x, s5, end / 2, end).mean()
    t_dir, t_dev = _first(x, s5, thr), _first(x, d01, thr)
    add("direct 5-action learning is quicker than developmental (Fig. 5 left)",
        "iterations until the mean curve reaches half the direct run's second-half level: "
        "direct < developmental (N_B 5000, eps_L 0.1 -> 0.01)", t_dir < t_dev,
        direct=t_dir, developmental=t_dev)  # fmt: skip
    a, b = window(x, d01, 10000, 20000), window(x, s5, 10000, 20000)
    add(
        "developmental (0.1 -> 0.01) reaches better performance around 10,000 (Fig. 5 left)",
        "mean over 10,000-20,000: developmental > direct by > 2 se",
        a.mean() - b.mean() > 2 * np.hypot(set_se(a), set_se(b)),
        developmental=a.mean(),
        direct=b.mean(),
    )
    c = window(x, dev[5000], 10000, 20000)
    add("keeping eps_L at 0.1 in the developmental scenario reduces performance (Fig. 5)",
        "mean over 10,000-20,000: eps_L 0.1 kept < 0.1 -> 0.01 by > 2 se",
        a.mean() - c.mean() > 2 * np.hypot(set_se(a), set_se(c)),
        kept=c.mean(), lowered=a.mean())  # fmt: skip
    lv = {nb: window(x, v, end / 2, end) for nb, v in dev.items()}
    spread = max(v.mean() for v in lv.values()) - min(v.mean() for v in lv.values())
    se = max(set_se(v) for v in lv.values())
    add("N_B does not change the performance reached (Fig. 5 right)",
        "second-half levels of N_B 5000 / 10000 / 15000 (eps_L 0.1) within 2 se of each other",
        spread <= 2 * np.sqrt(2) * se, spread=spread, se=se,
        **{f"level_nb{nb}": v.mean() for nb, v in lv.items()})  # fmt: skip
    for label, v in (("5 actions, eps_L 0.1", s5), ("developmental N_B 5000, eps_L 0.1",
                                                    dev[5000])):  # fmt: skip
        if end < 40000:
            break
        early, lateish = window(x, v, 15000, 20000), window(x, v, 35000, 40000)
        diff = (lateish - early).mean(1)  # per sample set
        t = ttest_rel(lateish.mean(1), early.mean(1))
        add(f"performance decreases after 20,000 iterations ({label}; Sec. 5)",
            "mean over 35,000-40,000 below 15,000-20,000, paired over the sample sets, p < 0.05",
            diff.mean() < 0 and t.pvalue < 0.05, early=early.mean(), late=lateish.mean(),
            p=t.pvalue)  # fmt: skip
    return out


def _first(x: np.ndarray, y: np.ndarray, thr: float) -> float:
    m = y.reshape(-1, y.shape[-1]).mean(0)
    hit = m >= thr
    return float(x[int(np.argmax(hit))]) if hit.any() else float("inf")


def last_step_check(x: np.ndarray, cases: dict) -> dict:
    """Mean change at the last evaluation against the mean change at every other step."""
    y = np.concatenate([v.reshape(-1, v.shape[-1]) for v in cases.values()])
    d = np.diff(y, axis=1).mean(0)
    out = {"last_step_mean_change": float(d[-1]), "other_steps_mean_change": float(d[:-1].mean()),
           "other_steps_std_of_mean_change": float(d[:-1].std())}  # fmt: skip
    at = np.flatnonzero(x[1:] == 20000.0)
    if at.size and at[0] + 1 < len(x) - 1:  # 20,000 is not the last evaluation here
        out["step_to_20000_mean_change"] = float(d[at[0]])
    return out


def claims_markdown(rows: list[dict]) -> str:
    lines = ["| claim | test | holds | numbers |", "|---|---|---|---|"]
    for r in rows:
        nums = ", ".join(f"{k} {v:g}" for k, v in r.items() if k not in ("claim", "test", "holds"))
        lines.append(f"| {r['claim']} | {r['test']} | {'yes' if r['holds'] else 'no'} | {nums} |")
    return "\n".join(lines) + "\n"


def _smooth(y: np.ndarray, k: int = 10) -> np.ndarray:
    return np.stack([np.convolve(np.pad(r, (k - 1, 0), mode="edge"), np.ones(k) / k, "valid")
                     for r in y])  # fmt: skip


def fig4(path: Path, x, cases, opt, ceil) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 7))
    axes = fig.subplots(2, 2, sharex=True)
    panels = [("3 actions, eps_L 0.05", "3"), ("3 actions, eps_L 0.1", "3"),
              ("5 actions, eps_L 0.05", "5"), ("5 actions, eps_L 0.1", "5")]  # fmt: skip
    for ax, (name, n) in zip(axes.ravel(), panels, strict=True):
        y = _get(cases, name)
        ten = y[0]  # sample set 0: 10 trajectories, as the paper's panels
        for r, sm in zip(ten, _smooth(ten), strict=True):
            line = ax.plot(x, sm, lw=0.9)[0]
            ax.scatter(x, r, s=2, color=line.get_color(), alpha=0.35)
        ax.plot(x, y.reshape(-1, y.shape[-1]).mean(0), color="k", lw=1.4,
                label=f"mean of {y.shape[0] * y.shape[1]} runs (all sets)")  # fmt: skip
        ax.axhline(
            opt[f"opt{n}"], ls="--", color="grey", lw=0.8, label=f"optimum {opt[f'opt{n}']:.3f}"
        )
        if ceil is not None:
            c = ceil["mean"][f"ceiling{n}"]
            label = f"certainty-equivalent reference (mean) {c:.3f}"
            ax.axhline(c, ls=":", color="grey", lw=0.8, label=label)
        ax.set_title(f"{name}: 10 trajectories of sample set 0 (points every 100 it.)", fontsize=9)
        ax.legend(fontsize=7, loc="upper left")
    for ax in axes[1]:
        ax.set_xlabel("iterations")
    for ax in axes[:, 0]:
        ax.set_ylabel("greedy success (42 starts)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def fig5(path: Path, x, cases) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 4.5))
    left, right = fig.subplots(1, 2, sharey=True)
    groups = [
        (left, ["5 actions, eps_L 0.1", "developmental N_B 5000, eps_L 0.1 -> 0.01"]),
        (
            right,
            [
                "developmental N_B 5000, eps_L 0.1 -> 0.01",
                "developmental N_B 5000, eps_L 0.1",
                "developmental N_B 10000, eps_L 0.1",
                "developmental N_B 15000, eps_L 0.1",
            ],
        ),
    ]
    for ax, names in groups:
        for name in names:
            y = _get(cases, name).reshape(-1, len(x))
            m, s = _smooth(y.mean(0)[None])[0], _smooth(y.std(0)[None])[0]
            line = ax.plot(x, m, label=name)[0]
            ax.fill_between(x, m - s, m + s, color=line.get_color(), alpha=0.12)
        ax.set_xlabel("iterations")
        ax.legend(fontsize=7, loc="upper left")
    left.set_ylabel("greedy success: mean +- std over runs (smoothed 1,000 it.)")
    left.set_title("Fig. 5 left: direct vs developmental", fontsize=9)
    right.set_title("Fig. 5 right: growth iteration N_B", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def curves(path: Path, x, cases, title: str) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.8))
    ax = fig.subplots()
    for name, y in cases.items():
        y = y.reshape(-1, len(x))
        line = ax.plot(x, _smooth(y.mean(0)[None])[0], label=name)[0]
        sd = _smooth(y.std(0)[None])[0]
        ax.fill_between(x, _smooth(y.mean(0)[None])[0] - sd, _smooth(y.mean(0)[None])[0] + sd,
                        color=line.get_color(), alpha=0.1)  # fmt: skip
    ax.set_xlabel("iterations")
    ax.set_ylabel("greedy success (42 starts): mean +- std over runs")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv: list[str] | None = None) -> int:
    argv = list(__import__("sys").argv[1:] if argv is None else argv)
    if argv[:1] == ["--compact-only"]:  # RUN_DIR PREFIX: write the compact copy and stop
        compact(argv[1], argv[2])
        print("compact", argv[2])
        return 0
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", help="run directory or compact prefix (<prefix>.npz / .json)")
    p.add_argument("--out", default="docs/figures")
    p.add_argument("--name", default=None)
    p.add_argument("--samples", default="mjx", help="which ceiling file to read")
    p.add_argument("--paper", action="store_true", help="the Figs. 4/5 study: figures, claims")
    args = p.parse_args(argv)
    x, cases, meta = load(args.run)
    name = args.name or meta.get("name", Path(args.run).name)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    opt, ceil = references(args.samples)
    rows = case_table(x, cases, opt, ceil)
    info = {
        "device": meta.get("timing", {}).get("device"),
        "iterations": x.tolist()[-1],
        "eval_every": float(x[1] - x[0]),
        "last_step": last_step_check(x, cases),
    }
    (out / f"{name}_table.json").write_text(json.dumps({**info, "rows": rows}, indent=1))
    (out / f"{name}_table.md").write_text(markdown(rows))
    print(markdown(rows))
    print(json.dumps(info["last_step"]))
    if args.paper:
        cl = claims(x, cases)
        (out / f"{name}_claims.json").write_text(json.dumps(cl, indent=1))
        (out / f"{name}_claims.md").write_text(claims_markdown(cl))
        print(claims_markdown(cl))
        fig4(out / f"{name}_fig4.png", x, cases, opt, ceil)
        fig5(out / f"{name}_fig5.png", x, cases)
    else:
        curves(
            out / f"{name}_curves.png",
            x,
            cases,
            f"{name}: {sum(v.shape[0] * v.shape[1] for v in cases.values())} runs",
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
