"""The DSOM paper's claims tested with paired statistics and a measured test-noise floor.

Reads facing sweeps run with ``eval_replicate = true`` (``train/facing_collect_*.toml``,
``train/facing_online.toml``): a run directory, or its compact copy ``<prefix>.npz`` /
``.json`` (:func:`compact`: successes out of 42 of each test and of its independent replicate,
as uint8). For each sweep writes into ``--out``:

* ``facing_claims_<name>.json`` / ``.csv`` / ``.md`` (a sweep without sample sets, the online
  regime, pairs over seeds instead): one row per case (level by 15,000
  iterations with a 95 % interval over sample sets, its share of the hand-made optimum, the
  late level, jitter between consecutive tests, the noise floor -- the mean absolute difference
  between a test and its replicate, the same policy scored twice -- and the overall measure
  with its stability term taken above that floor); then each claim of the paper: the paired
  test (differences per sample set, averaged over its seeds, which share their keys across
  cases; t-test over sets, mean difference, 95 % interval, p) and its verdict -- ``holds``,
  ``does not hold``, or ``not decidable`` at this noise floor / sample size;
* ``facing_claims_<name>.png``: mean curves of every case against the hand-made optimum.

With several sweeps, ``--robust NAME`` writes ``facing_claims_<NAME>.json`` / ``.md``: each
claim's verdict in every sweep given (a calibration and its neighbours), robust where all agree.

    python train/scripts/facing_claims.py runs/facing_collect_rule --out docs/figures
    python train/scripts/facing_claims.py docs/figures/facing_collect_rule_runs ...
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np
from scipy import stats

from homing_jax.io.paired import t_interval, t_test_p

N_STARTS = 42
ALPHA = 0.05
# the hand-made optimum (experiments/facing/optimum.py, benchmarks/results/facing_optimum.json) and
# the paper's own hand-made scores, by action count
OPTIMUM = {"3": 0.1385, "5": 0.402}
PAPER = {"3": 0.138, "5": 0.39}
TARGET = {"3": 0.10, "5": 0.29}  # the study's targets by 15,000 iterations


def compact(run: str | Path, prefix: str | Path) -> None:
    """Write the compact copy of a sweep run directory (tests and replicates as uint8)."""
    from homing_jax.io.results import SweepResults

    res = SweepResults(Path(run))
    arrays, configs = {}, []
    for c in res.configs:
        m = res.metrics[c["config_id"]]
        for key, tag in (("eval/success", "s"), ("eval/success_replicate", "r")):
            if key in m:
                arrays[f"{tag}{c['config_id']}"] = np.round(
                    np.asarray(m[key]) * N_STARTS).astype(np.uint8)  # fmt: skip
        arrays["iteration"] = np.asarray(m["iteration"])[0]
        configs.append({"config_id": c["config_id"], "overrides": c["overrides"]})
    np.savez_compressed(f"{prefix}.npz", **arrays)
    timing = json.loads((Path(run) / "timing.json").read_text())
    Path(f"{prefix}.json").write_text(json.dumps(
        {"name": Path(run).name, "configs": configs, "timing": timing}, default=float))  # fmt: skip


def load(src: str | Path):
    """``(name, iterations [T], case -> (tests, replicates) [sets, seeds, T], meta)``."""
    src = Path(src)
    if src.is_dir():
        prefix = Path("/tmp") / f"facing_claims_{src.name}"
        compact(src, prefix)
        src = prefix
    meta = json.loads(Path(f"{src}.json").read_text())
    z = np.load(f"{src}.npz")
    by: dict[str, dict[int, tuple]] = {}
    for c in meta["configs"]:
        o, cid = c["overrides"], c["config_id"]
        rep = z[f"r{cid}"] if f"r{cid}" in z.files else z[f"s{cid}"] * np.nan
        by.setdefault(o.get("case", "all"), {})[int(o.get("data.index", 0))] = (
            z[f"s{cid}"] / N_STARTS, rep / N_STARTS)  # fmt: skip
    cases = {k: tuple(np.stack([v[i][j] for i in sorted(v)]) for j in (0, 1))
             for k, v in by.items()}  # fmt: skip
    if all(y.shape[0] == 1 for y, _ in cases.values()):  # no sample sets (online): seeds are
        cases = {k: (y.transpose(1, 0, 2), r.transpose(1, 0, 2))  # the unit of the tests
                 for k, (y, r) in cases.items()}  # fmt: skip
    return meta["name"], np.asarray(z["iteration"], np.float64), cases, meta


def window(x, y, lo, hi):
    """Per-run mean over tests with ``lo < iteration <= hi`` (``y [..., T]``)."""
    sel = (x > lo) & (x <= hi)
    if not sel.any():
        raise ValueError(f"no test in ({lo}, {hi}]")
    return y[..., sel].mean(-1)


def jitter(y):
    """Per-run mean absolute change between consecutive tests ``[sets, seeds]``."""
    return np.abs(np.diff(y, axis=-1)).mean(-1)


def floor(y, r):
    """Per-run test-noise floor: mean ``|test - replicate|`` (same policy, two test draws)."""
    return np.abs(y - r).mean(-1)


def policy_change(j: float, f: float) -> float:
    """RMS change of the policy's true score between consecutive tests, from the mean absolute
    changes ``j`` (consecutive tests) and ``f`` (test vs replicate): with Gaussian test noise
    E|X| = sd sqrt(2 / pi), so the variance above the noise is (pi / 2)(j^2 - f^2)."""
    return float(np.sqrt(max(np.pi / 2 * (j * j - f * f), 0.0)))


def interval(per_set):
    """Mean and 95 % t interval over sample sets of ``per_set [sets]``."""
    return t_interval(per_set)


def paired(a, b):
    """Paired test of ``a - b`` (each ``[sets, seeds]``): per-set means over seeds, t-test over
    sets -> mean difference, 95 % interval, p (two-sided), sets with a > b."""
    d = (np.asarray(a) - np.asarray(b)).reshape(a.shape[0], -1).mean(1)
    m, lo, hi = interval(d)
    p = t_test_p(d)
    return {"diff": m, "ci": [lo, hi], "p": p, "sets_a_gt_b": int((d > 0).sum()), "sets": len(d)}


EQUIVALENT = 0.1  # "does not change": the 95 % interval within +-10 % of the level


def verdict(test, want: str, level: float | None = None) -> str:
    """``want`` ``">"`` (a > b), ``"<"`` or ``"="`` (no difference: holds when the 95 % interval
    lies within +-:data:`EQUIVALENT` of ``level``, does not when the difference is significant
    and larger than that); significance at 5 %."""
    sig = test["p"] < ALPHA
    if want == "=":
        margin = EQUIVALENT * abs(level)
        if -margin < test["ci"][0] and test["ci"][1] < margin:
            return "holds"
        return "does not hold" if sig and abs(test["diff"]) > margin else "not decidable"
    right = test["diff"] > 0 if want == ">" else test["diff"] < 0
    if sig:
        return "holds" if right else "does not hold"
    return "not decidable"


def first_reach(x, curve, frac=0.9, smooth=3):
    """First iteration where the running mean of ``curve`` reaches ``frac`` of its maximum."""
    k = np.ones(smooth) / smooth
    s = np.convolve(curve, k, mode="valid")
    xs = x[smooth - 1 :]
    return float(xs[np.argmax(s >= frac * s.max())])


def case_rows(x, cases, at=15000.0):
    rows = []
    for case, (y, r) in cases.items():
        n = "3" if case.startswith("3 actions") else "5"
        lvl = window(x, y, at - 1000.0, at) if x[-1] >= at else window(x, y, 0.75 * x[-1], x[-1])
        late = window(x, y, 0.75 * x[-1], x[-1])
        j, f = jitter(y), floor(y, r)
        m, lo, hi = interval(lvl.mean(1))
        auc = float(y.mean())
        row = {
            "case": case, "runs": int(y.shape[0] * y.shape[1]), "sets": int(y.shape[0]),
            "level_15k": m, "level_15k_ci": [lo, hi], "optimum": OPTIMUM[n],
            "of_optimum": m / OPTIMUM[n], "target": TARGET[n], "meets_target": bool(m >= TARGET[n]),
            "level_late": float(late.mean()), "jitter": float(j.mean()),
            "noise_floor": float(f.mean()), "jitter_above_floor": paired(j, f),
            "policy_change_rms": policy_change(float(j.mean()), float(f.mean())),
            "auc": auc, "overall": auc - float(j.mean()),
            "overall_above_floor": auc - max(float(j.mean() - f.mean()), 0.0),
        }  # fmt: skip
        rows.append(row)
    return rows


def claims(x, cases):
    """The paper's Section 5 / 6 claims, each with its paired test and verdict."""
    c = {k: v[0] for k, v in cases.items()}
    rep = {k: v[1] for k, v in cases.items()}
    out = []
    end = x[-1]
    half = (end / 2, end)

    def add(claim, test_text, test, want, extra=None):
        out.append({"claim": claim, "test": test_text, **test, "verdict": verdict(test, want),
                    **(extra or {})})  # fmt: skip

    if {"5 actions, eps_L 0.1", "3 actions, eps_L 0.1"} <= set(c):
        a, b = (window(x, c[k], *half) for k in ("5 actions, eps_L 0.1", "3 actions, eps_L 0.1"))
        add(
            "5 actions learn a better policy than 3 (Fig. 4)",
            "level over the second half, eps_L 0.1: 5 - 3 actions",
            paired(a, b),
            ">",
            {"a": float(a.mean()), "b": float(b.mean())},
        )
    k5 = "5 actions, eps_L 0.1"
    if k5 in c:
        per_set = [first_reach(x, c[k5][s].mean(0)) for s in range(c[k5].shape[0])]
        it = first_reach(x, c[k5].mean((0, 1)))
        m, lo, hi = interval(per_set)
        inside = 5000 <= m <= 15000
        sure = 5000 <= lo and hi <= 15000
        out.append({"claim": "5,000 to 15,000 iterations are needed to learn (Sec. 5)",
                    "test": "5 actions, eps_L 0.1: first test where the 3-test running mean "
                            "reaches 90 % of its maximum (mean over the sets' own curves, "
                            "95 % interval over sets)", "diff": m, "ci": [lo, hi], "p": None,
                    "pooled_curve": it,
                    "verdict": "holds" if sure else ("not decidable" if inside or
                                                     lo <= 15000 and hi >= 5000 else
                                                     "does not hold")})  # fmt: skip
        j, f = jitter(c[k5]), floor(c[k5], rep[k5])
        test = paired(j, f)
        rms = policy_change(float(j.mean()), float(f.mean()))
        level = float(window(x, c[k5], *half).mean())
        v = verdict(test, ">")
        if v == "holds" and rms < 0.2 * level:
            v = "does not hold (real but small)"
        out.append({"claim": "performance changes a lot between tests (Sec. 6: 'in only 100 "
                             "iterations')",
                    "test": f"5 actions, eps_L 0.1: jitter between consecutive tests "
                            f"({x[1] - x[0]:g} iterations apart) minus the test-noise floor "
                            "(|test - replicate|), paired over sets; 'a lot' = the policy's own "
                            "change (rms, sqrt(pi/2 (jitter^2 - floor^2))) >= 20 % of the "
                            "second-half level", **test, "verdict": v, "jitter": float(j.mean()),
                    "noise_floor": float(f.mean()), "policy_change_rms": rms,
                    "level": level})  # fmt: skip
    for n in ("3", "5"):
        lo_k, hi_k = f"{n} actions, eps_L 0.05", f"{n} actions, eps_L 0.1"
        if {lo_k, hi_k} <= set(c):
            ex = [jitter(c[k]) - floor(c[k], rep[k]) for k in (lo_k, hi_k)]
            add(
                f"a lower eps_L limits the variability, {n} actions (Fig. 4)",
                "jitter above the noise floor: eps_L 0.05 - eps_L 0.1",
                paired(*ex),
                "<",
                {"a": float(ex[0].mean()), "b": float(ex[1].mean())},
            )
    dev = "developmental N_B 5000, eps_L 0.1 -> 0.01"
    if {dev, k5} <= set(c):
        half_lvl = window(x, c[k5], *half).mean((0, 1)) / 2

        def reach(y):
            k = np.ones(3) / 3
            s = np.convolve(y, k, mode="valid")
            hit = s >= half_lvl
            return float(x[2:][np.argmax(hit)]) if hit.any() else float(end)

        a = np.array([[reach(c[k5][s, i]) for i in range(c[k5].shape[1])]
                      for s in range(c[k5].shape[0])])  # fmt: skip
        b = np.array([[reach(c[dev][s, i]) for i in range(c[dev].shape[1])]
                      for s in range(c[dev].shape[0])])  # fmt: skip
        add(
            "direct 5-action learning is quicker than developmental (Fig. 5 left)",
            "iterations until a run's 3-test running mean reaches half the direct runs' "
            "second-half level: direct - developmental (0.1 -> 0.01)",
            paired(a, b),
            "<",
            {"a": float(a.mean()), "b": float(b.mean())},
        )
        a, b = (window(x, c[k], 10000, 20000) for k in (dev, k5))
        add(
            "developmental (0.1 -> 0.01) reaches better performance around 10,000 (Fig. 5 left)",
            "mean over 10,000-20,000: developmental - direct",
            paired(a, b),
            ">",
            {"a": float(a.mean()), "b": float(b.mean())},
        )
        kept = "developmental N_B 5000, eps_L 0.1"
        if kept in c:
            a, b = (window(x, c[k], 10000, 20000) for k in (kept, dev))
            add(
                "keeping eps_L at 0.1 in the developmental scenario reduces performance (Fig. 5)",
                "mean over 10,000-20,000: kept 0.1 - lowered to 0.01",
                paired(a, b),
                "<",
                {"a": float(a.mean()), "b": float(b.mean())},
            )
    nbs = [f"developmental N_B {n}, eps_L 0.1" for n in (5000, 10000, 15000)]
    if set(nbs) <= set(c):
        lv = [window(x, c[k], *half) for k in nbs]
        tests = [paired(lv[i], lv[j]) for i, j in ((0, 1), (0, 2), (1, 2))]
        worst = min(tests, key=lambda t: t["p"])
        p_holm = min(1.0, worst["p"] * 3)
        level = float(np.mean([v.mean() for v in lv]))
        test = {**worst, "p": p_holm}
        out.append({"claim": "N_B does not change the performance reached (Fig. 5 right)",
                    "test": "second-half levels of N_B 5000 / 10000 / 15000, eps_L 0.1: the "
                            "most different pair (Holm-corrected p); equal = its 95 % interval "
                            f"within +-{EQUIVALENT:.0%} of the level", **test,
                    "verdict": verdict(test, "=", level),
                    "levels": [float(v.mean()) for v in lv]})  # fmt: skip
    if end > 20000:
        for k in (k5, "developmental N_B 5000, eps_L 0.1"):
            if k in c:
                a = window(x, c[k], end - 5000, end)
                b = window(x, c[k], 15000, 20000)
                add(
                    f"performance decreases after 20,000 iterations ({k}; Sec. 5)",
                    f"mean over {end - 5000:g}-{end:g} - mean over 15,000-20,000",
                    paired(a, b),
                    "<",
                    {"a": float(a.mean()), "b": float(b.mean())},
                )
    return out


def fmt_ci(ci):
    return f"[{ci[0]:+.3f}, {ci[1]:+.3f}]"


def markdown(name, rows, cl, meta):
    lines = [f"### {name}", "",
             "| setting | runs | level by 15k [95 % CI over sets] | of optimum | target | "
             "late level | jitter | noise floor | jitter - floor [95 % CI], p | policy change "
             "(rms) | overall | overall, stability above the floor |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        ja = r["jitter_above_floor"]
        lines.append(
            f"| {r['case']} | {r['runs']} | {r['level_15k']:.3f} [{r['level_15k_ci'][0]:.3f}, "
            f"{r['level_15k_ci'][1]:.3f}] | {100 * r['of_optimum']:.0f}% | {r['target']:.2f} "
            f"{'met' if r['meets_target'] else 'missed'} | {r['level_late']:.3f} | "
            f"{r['jitter']:.4f} | {r['noise_floor']:.4f} | {ja['diff']:+.4f} {fmt_ci(ja['ci'])}, "
            f"{ja['p']:.2g} | {r['policy_change_rms']:.4f} | {r['overall']:.3f} | "
            f"{r['overall_above_floor']:.3f} |"
        )
    lines += ["", "| claim | test | measured (mean difference) | 95 % CI | p | sets a > b | "
              "verdict |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for c in cl:
        p = "-" if c.get("p") is None else f"{c['p']:.2g}"
        sets = f"{c['sets_a_gt_b']} / {c['sets']}" if "sets" in c else "-"
        diff = f"{c['diff']:+.4f}" if abs(c["diff"]) < 100 else f"{c['diff']:.0f}"
        ci = fmt_ci(c["ci"]) if abs(c["diff"]) < 100 else f"[{c['ci'][0]:.0f}, {c['ci'][1]:.0f}]"
        lines.append(
            f"| {c['claim']} | {c['test']} | {diff} | {ci} | {p} | {sets} | **{c['verdict']}** |"
        )
    t = meta.get("timing", {}).get("phases", {}).get("total_s")
    if t:
        lines += ["", f"Launcher time: {t:.0f} s."]
    return "\n".join(lines) + "\n"


def figure(path, name, x, cases):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for case, (y, _) in cases.items():
        ax.plot(x, y.mean((0, 1)), label=case, lw=1.2)
    for n, v in OPTIMUM.items():
        ax.axhline(v, ls="--", c="k" if n == "5" else "grey", lw=0.8)
        ax.text(x[0], v + 0.005, f"hand-made optimum, {n} actions ({v:g})", fontsize=7)
    ax.axvline(15000, c="grey", lw=0.5, ls=":")
    ax.set(xlabel="iterations", ylabel="greedy success (42 starts)", title=name, ylim=(0, 0.45))
    ax.legend(fontsize=6, loc="center right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


KEY_CASES = ("5 actions, eps_L 0.1", "3 actions, eps_L 0.1",
             "developmental N_B 5000, eps_L 0.1 -> 0.01")  # fmt: skip


def compare(out, name, loaded, verdicts):
    """The runs side by side (e.g. one per recording policy): level by 15,000 of the key cases
    with 95 % intervals over sets, the difference to the first run (Welch over sets: the runs
    use different sets), the claims that hold; ``<name>.json`` / ``.md`` / ``.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(loaded)
    base = names[0]
    rows = []
    for n in names:
        x, cases = loaded[n]
        row = {"run": n, "claims_hold": sum(c["verdict"] == "holds" for c in verdicts[n]),
               "claims": len(verdicts[n])}  # fmt: skip
        for k in KEY_CASES:
            if k not in cases:
                continue
            per_set = window(x, cases[k][0], 14000, 15000).mean(1)
            bx, bcases = loaded[base]
            b = window(bx, bcases[k][0], 14000, 15000).mean(1)
            m, lo, hi = interval(per_set)
            w = stats.ttest_ind(per_set, b, equal_var=False) if n != base else None
            row[k] = {"level_15k": m, "ci": [lo, hi], "sets": len(per_set),
                      "minus_first": float(m - b.mean()),
                      "p_welch": None if w is None else float(w.pvalue)}  # fmt: skip
        rows.append(row)
    (out / f"{name}.json").write_text(json.dumps(rows, indent=1))
    md = ["| run | " + " | ".join(f"{k}: level by 15k [95 % CI] (vs {base}, p)" for k in
                                  KEY_CASES) + " | claims that hold |",
          "|---" * (len(KEY_CASES) + 2) + "|"]  # fmt: skip
    for r in rows:
        cells = []
        for k in KEY_CASES:
            c = r.get(k)
            if c is None:
                cells.append("-")
                continue
            vs = "" if c["p_welch"] is None else f" ({c['minus_first']:+.3f}, p {c['p_welch']:.2g})"
            cells.append(
                f"{c['level_15k']:.3f} [{c['ci'][0]:.3f}, {c['ci'][1]:.3f}], {c['sets']} sets{vs}"
            )
        md.append(
            f"| {r['run']} | " + " | ".join(cells) + f" | {r['claims_hold']} of {r['claims']} |"
        )
    (out / f"{name}.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    fig, axes = plt.subplots(1, len(KEY_CASES), figsize=(13, 4), sharey=True)
    for ax, k in zip(axes, KEY_CASES, strict=True):
        for n in names:
            x, cases = loaded[n]
            if k in cases:
                y = cases[k][0]
                per_set = y.mean(1)
                ax.plot(x, y.mean((0, 1)), label=n, lw=1.3)
                ax.fill_between(x, per_set.min(0), per_set.max(0), alpha=0.15)
        nact = "3" if k.startswith("3") else "5"
        ax.axhline(OPTIMUM[nact], c="k", ls="--", lw=0.8)
        ax.axhline(TARGET[nact], c="r", ls=":", lw=0.8)
        ax.set(title=k, xlabel="iterations", ylim=(0, 0.45))
    axes[0].set_ylabel("greedy success (42 starts); band: range of set means")
    axes[0].legend(fontsize=7)
    axes[-1].text(
        0.02,
        0.93,
        "dashed: hand-made optimum; dotted: target",
        fontsize=7,
        transform=axes[-1].transAxes,
    )
    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", help="run directories or compact prefixes")
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--robust", default=None, help="name of the robustness table over the runs")
    ap.add_argument(
        "--compare",
        default=None,
        help="name of the comparison of the runs (recording policies): table + PNG",
    )
    ap.add_argument("--compact", action="store_true", help="also write <out>/<name>_runs.npz/json")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    verdicts, loaded = {}, {}
    for src in a.runs:
        if a.compact and Path(src).is_dir():
            compact(src, out / f"{Path(src).name}_runs")
        name, x, cases, meta = load(src)
        loaded[name] = (x, cases)
        rows, cl = case_rows(x, cases), claims(x, cases)
        verdicts[name] = cl
        (out / f"facing_claims_{name}.json").write_text(json.dumps(
            {"name": name, "cases": rows, "claims": cl}, indent=1, default=float))  # fmt: skip
        with open(out / f"facing_claims_{name}.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["kind", "name", "value", "ci_lo", "ci_hi", "p", "verdict"])
            for r in rows:
                w.writerow(["level_15k", r["case"], r["level_15k"], *r["level_15k_ci"], "", ""])
                ja = r["jitter_above_floor"]
                w.writerow(["jitter", r["case"], r["jitter"], "", "", "", ""])
                w.writerow(["noise_floor", r["case"], r["noise_floor"], "", "", "", ""])
                w.writerow(["jitter_minus_floor", r["case"], ja["diff"], *ja["ci"], ja["p"], ""])
            for c in cl:
                w.writerow(["claim", c["claim"], c["diff"], *c["ci"], c["p"], c["verdict"]])
        (out / f"facing_claims_{name}.md").write_text(markdown(name, rows, cl, meta))
        figure(out / f"facing_claims_{name}.png", name, x, cases)
        print(markdown(name, rows, cl, meta))
    if a.compare:
        compare(out, a.compare, loaded, verdicts)
    if a.robust:
        names = list(verdicts)
        claim_names = [c["claim"] for c in verdicts[names[0]]]
        table = []
        for cn in claim_names:
            v = {n: next((c["verdict"] for c in verdicts[n] if c["claim"] == cn), "-")
                 for n in names}  # fmt: skip
            same = len(set(v.values())) == 1
            table.append(
                {
                    "claim": cn,
                    **v,
                    "robust": v[names[0]]
                    if same
                    else "flips: " + ", ".join(f"{n}: {x}" for n, x in v.items()),
                }
            )
        (out / f"facing_claims_{a.robust}.json").write_text(json.dumps(table, indent=1))
        md = ["| claim | " + " | ".join(names) + " | robust |", "|---" * (len(names) + 2) + "|"]
        for t in table:
            rob = t["robust"] if t["robust"].startswith("flips") else f"**{t['robust']}**"
            md.append(f"| {t['claim']} | " + " | ".join(t[n] for n in names) + f" | {rob} |")
        (out / f"facing_claims_{a.robust}.md").write_text("\n".join(md) + "\n")
        print("\n".join(md))


if __name__ == "__main__":
    main()
