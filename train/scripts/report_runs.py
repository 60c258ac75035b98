"""Summary tables and learning curves of the report's (001) one-robot experiments.

Reads the run directories in ``--runs`` of the report's specs, on any device:
``train/report_cpu.sh`` (``*_cpu`` specs), ``benchmarks/run_gpu.sh report`` (the same specs,
other chunking), ``train/dqn_batch_size.toml`` and ``train/dqn_room8_table1_long.toml``. A
finished run is read from ``metrics/``; a run cut short from the metrics of every committed
chunk in its checkpoints, and labelled PARTIAL. Greedy tests are the runs' ``eval_<room>.json``
(``homing-jax eval``, 100 episodes per seed). Writes, under ``--out``:

* ``<stem>_summary.csv`` / ``.json`` / ``_table.md``: one row per test, greedy success /
  collision / SPL mean [min, max] over seeds beside the report's figure, moves and counted
  episodes per seed, training seconds, status, device and sensors;
* ``<stem>_curves.png``: training success per chunk (epsilon-greedy) against counted episodes
  and against wall time, one line per seed, the greedy tests as markers; with a
  ``dqn_room8_table1_long`` run, its greedy test per chunk (``eval/success_rate``);
* ``<stem>_batch_size.png`` with a ``dqn_batch_size`` run: greedy and training success per
  batch size beside the report's Success:Unsuccessful ratios;
* with runs of the comparison specs (adaptive lr, epsilon strategies, reward systems; one
  directory for all of a spec's groups, or one ``<spec>@<value>`` directory per group):
  seed-mean training curves per value and the greedy room8 tests, in ``<stem>_comparisons.png``
  (``<stem>_curves.png`` when only comparisons were read).

    python train/scripts/report_runs.py --runs runs --out docs/figures --stem dqn_report_cpu
"""

from __future__ import annotations

import argparse
import csv
import json
import tomllib
from pathlib import Path

import numpy as np

from homing_jax.io import checkpoint

SENSORS = "report's: camera (target marked by colour) + lidar, Nature CNN"
# (spec name without a _cpu suffix, eval name) -> (experiment, the report's figure)
TESTS = {
    ("dqn_room8_table1", "room8"): ("Table 1: room8, tested in room8", "100/100"),
    ("dqn_room8_table1", "room10_partitions"): (
        "room8 model tested in room10_partitions",
        "52/100",
    ),
    ("dqn_partitions_table2", "room10_partitions"): (
        "Table 2: room10_partitions retrained from the room8 model",
        "63/100",
    ),
    ("dqn_partitions_table2", "room8"): (
        "Table 2 (partitions) model tested in room8",
        "always found",
    ),
}
# Section 2.2.2.1 (environment B.2.2 = room10_partitions, 100 episodes): Success:Unsuccessful
REPORT_BATCH = {2: (26, 45), 8: (24, 37), 10: (23, 50), 16: (12, 32), 32: (30, 15), 64: (50, 50),
                128: (32, 25)}  # fmt: skip


# The report's comparisons in its Table 1 setting (room8): spec name -> (what, the static key,
# what the report says of it: none of them has a figure in the report)
COMPARISONS = {
    "dqn_adaptive_lr": ("adaptive lr", "adaptive_lr",
                        "qualitative (section 3.1: the adaptive lr was used for the final models; "
                        "no on/off figure)"),
    "dqn_epsilon_strategies": ("epsilon strategy", "strategy",
                               "qualitative (2.2.2.4: reward-based worked better with the more "
                               "complex reward systems; the final models used episodic + "
                               "per-action decay, 3.1; no figure)"),
    "dqn_reward_systems": ("reward system", "reward",
                           "qualitative (2.1.4: dynamic misleads out of sight, in-sight fixes it, "
                           "max-distance explores better and was the final system, 3.1; simple "
                           "converges slowly; no figure)"),
}  # fmt: skip


def _base(name: str) -> str:
    """The spec name of a run directory: without a ``_cpu`` suffix or an ``@<value>`` tail (one
    static group of a comparison run on its own, ``benchmarks/run_gpu.sh comparisons``)."""
    name = name.split("@", 1)[0]
    return name[: -len("_cpu")] if name.endswith("_cpu") else name


def _from_checkpoints(run: Path, group: int) -> tuple[dict, int]:
    extras = [
        checkpoint.load_extra(p) for p in sorted((run / "ckpt").glob(f"g{group:03d}_b???.msgpack"))
    ]
    if not extras:
        raise SystemExit(f"{run}: no committed chunk of group {group} yet")
    n = [len(e["runs"]) for e in extras]
    m = {
        k: np.concatenate(
            [np.asarray(e["metrics"][k])[:k_n] for e, k_n in zip(extras, n, strict=True)]
        )
        for k in extras[0]["metrics"]
    }
    return m, min(int(e["chunk"]) for e in extras)


def _finished_status(spec: dict, done: int, planned: int | None) -> str:
    if spec.get("overrides", {}).get("stop_at_budget") is False:
        return f"all {done} chunks (learning past the budget)"
    if planned and done >= planned:
        return f"all {planned} chunks (budget not spent by every seed)"
    # a group ends early only once every seed has spent its budget
    return f"budget spent by every seed after {done} chunks"


def _chunk_seconds(timing: dict, group: int, done: int) -> np.ndarray:
    """Cumulative wall seconds after each of a group's first ``done`` chunks; empty when the
    timing file does not hold every one of them (a resumed sweep records its last session's)."""
    rows = {c["chunk"]: c["seconds"] for c in timing.get("chunks", [])
            if c["group"] == group and c["batch"] == 0}  # fmt: skip
    if any(k not in rows for k in range(done)):
        return np.zeros(0)
    return np.cumsum([rows[k] for k in range(done)])


def run_metrics(run: Path, device: str) -> dict:
    """Per-chunk metrics of every group, chunks done, status, wall seconds per chunk (group 0)."""
    spec = tomllib.loads((run / "spec.toml").read_text())
    planned = int(spec.get("overrides", {}).get("n_chunks", 0)) or None
    groups = []
    if (run / "metrics" / "index.json").exists():  # finished
        index = json.loads((run / "metrics" / "index.json").read_text())
        for g in index["groups"]:
            with np.load(run / "metrics" / g["file"]) as z:
                groups.append({"m": {k: z[k] for k in z.files}, "static": g["static"]})
        for g in groups:
            g["status"] = _finished_status(spec, int(g["m"]["env_steps"].shape[1]), planned)
        done = int(groups[0]["m"]["env_steps"].shape[1])
        status = groups[0]["status"]
    else:
        m, done = _from_checkpoints(run, 0)
        stopped = sorted((run / "ckpt").glob("g000_b???_budget.json"))
        status = (
            f"budget spent by every seed after {done} chunks"
            if stopped
            else f"PARTIAL: cut after {done} of at most {planned} chunks"
        )
        groups.append({"m": m, "static": {}, "status": status})
    timing = json.loads((run / "timing.json").read_text()) if (run / "timing.json").exists() else {}
    for i, g in enumerate(groups):  # wall seconds per chunk of each group (its first batch)
        g["secs"] = _chunk_seconds(timing, i, int(g["m"]["env_steps"].shape[1]))
    secs = groups[0]["secs"]
    return {"groups": groups, "m": groups[0]["m"], "done": done, "status": status, "secs": secs,
            "run": run, "device": device, "spec": spec}  # fmt: skip


def _spread(rows: list[dict], key: str) -> tuple[float, float, float]:
    v = [r[key] for r in rows]
    return float(np.mean(v)), float(np.min(v)), float(np.max(v))


def _eval_cells(row: dict, seeds: list[dict]) -> None:
    for key in ("success_rate", "collision_rate", "timeout_rate", "spl", "mean_steps"):
        mean, lo, hi = _spread(seeds, key)
        row.update({key: mean, f"{key}_min": lo, f"{key}_max": hi})
    row["per_seed_success"] = [round(s["success_rate"], 3) for s in seeds]


def _base_row(r: dict, experiment: str, report: str, group: dict | None = None) -> dict:
    """The training cells of a row: of ``group`` (one static group of run ``r``), by default
    the run's first."""
    g = r["groups"][0] if group is None else group
    m, secs = g["m"], g["secs"]
    row = {"experiment": experiment, "sensors": SENSORS, "report": report,
           "seeds": int(m["env_steps"].shape[0]), "device": r["device"],
           "training_status": g["status"],
           "moves_per_seed": float(np.mean(m["env_steps"][:, -1])),
           "counted_episodes_min": float(np.min(m["counted_episodes"][:, -1])),
           "counted_episodes_max": float(np.max(m["counted_episodes"][:, -1])),
           "train_s": float(secs[-1]) if len(secs) else None}  # fmt: skip
    row["s_per_move_all_seeds"] = (
        row["train_s"] / max(row["moves_per_seed"], 1.0) if row["train_s"] else None
    )
    return row


def report_ratio(m: dict, n_episodes: int) -> tuple[float, float]:
    """The report's Success:Unsuccessful of a run's training (section 2.2.2.1: successes to
    negative terminal states, i.e. collisions; timeouts count in neither), over its first
    ``n_episodes`` training episodes, seed mean. Chunks are whole: the chunk in which a seed
    passes ``n_episodes`` counts in proportion to the episodes it had left."""
    eps = m["episodes_chunk"]  # [seeds, chunks]
    succ, coll = m["success_rate"] * eps, m["collision_rate"] * eps
    before = np.cumsum(eps, axis=1) - eps  # episodes before each chunk
    share = np.clip((n_episodes - before) / np.maximum(eps, 1.0), 0.0, 1.0)
    won, lost = np.sum(succ * share, axis=1), np.sum(coll * share, axis=1)
    return float(np.mean(won)), float(np.mean(lost))


def summary_rows(runs: Path, device: str) -> tuple[list[dict], dict[str, dict]]:
    """One row per test that exists (TESTS, the batch sizes, the long run); metrics by name."""
    out, info = [], {}
    for run in sorted(p for p in runs.iterdir() if (p / "spec.toml").is_file()):
        info[run.name] = run_metrics(run, device)
    for (base, test), (experiment, report) in TESTS.items():
        for name, r in info.items():
            if _base(name) != base:
                continue
            row = _base_row(r, experiment, report)
            path = r["run"] / f"eval_{test}.json"
            if path.exists():
                _eval_cells(row, json.loads(path.read_text())[0]["per_seed"])
            else:
                row["success_rate"] = None  # greedy test not run yet
            out.append(row)
    for name, r in info.items():
        if _base(name) == "dqn_batch_size":
            path = r["run"] / "eval_room10_partitions.json"
            evals = json.loads(path.read_text()) if path.exists() else []
            for i, g in enumerate(r["groups"]):
                bs = int(g["static"]["batch_size"])
                won, lost = REPORT_BATCH.get(bs, (0, 0))
                row = _base_row(r, f"batch size {bs}, room10_partitions (B.2.2)",
                                f"{won}:{lost} ({won / max(won + lost, 1):.2f})", g)  # fmt: skip
                m = g["m"]
                succ, eps = m["successes"][:, -1], np.maximum(m["episodes"][:, -1], 1)
                row["training_success"] = float(np.mean(succ / eps))
                won_t, lost_t = report_ratio(m, 100)
                row["training_success_ratio"] = f"{won_t:.0f}:{lost_t:.0f}"
                row["training_ratio"] = won_t / max(won_t + lost_t, 1.0)
                if i < len(evals):
                    _eval_cells(row, evals[i]["per_seed"])
                out.append(row)
        if name.endswith("_long") and "eval/success_rate" in r["m"]:
            e = r["m"]["eval/success_rate"]
            row = _base_row(r, "Table 1 past its budget: greedy test (50 episodes) after "
                            "the last chunk", "100/100 at the budget")  # fmt: skip
            last = [{"success_rate": float(v), "collision_rate": float(c), "timeout_rate": 0.0,
                     "spl": float(s), "mean_steps": 0.0}
                    for v, c, s in zip(e[:, -1], r["m"]["eval/collision_rate"][:, -1],
                                       r["m"]["eval/spl"][:, -1], strict=True)]  # fmt: skip
            _eval_cells(row, last)
            row["best_chunk_mean"] = float(np.max(np.mean(e, axis=0)))
            row["best_seed_value"] = float(np.max(e))
            out.append(row)
    for base, groups in comparison_groups(info).items():
        what, key, claim = COMPARISONS[base]
        for value, r, g, seeds in groups:
            row = _base_row(r, f"{what} {key}={value}, room8 (Table 1 setting)", claim, g)
            if seeds:
                _eval_cells(row, seeds)
            else:
                row["success_rate"] = None
            out.append(row)
    return out, info


def plot_curves(path: Path, info: dict[str, dict], device: str) -> None:
    """Training success per chunk against counted episodes and against wall time."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 4.4))
    a1, a2 = fig.subplots(1, 2)
    for i, (name, r) in enumerate(info.items()):
        if _base(name) == "dqn_batch_size" or _base(name) in COMPARISONS:
            continue
        m, secs = r["m"], r["secs"]
        long = name.endswith("_long") and "eval/success_rate" in m
        for s in range(m["success_rate"].shape[0]):
            kw = {"color": f"C{i}", "alpha": 0.7, "lw": 1.0}
            label = f"{name}: training ({r['status'].split(':')[0]})" if s == 0 else None
            a1.plot(m["counted_episodes"][s], m["success_rate"][s], label=label, **kw)
            if len(secs) == m["success_rate"].shape[1]:
                a2.plot(secs / 60.0, m["success_rate"][s], **kw)
        if long:  # greedy tests after every chunk: mean over seeds
            x = np.mean(m["counted_episodes"], axis=0)
            a1.plot(x, np.mean(m["eval/success_rate"], axis=0), color=f"C{i}", lw=2.5, ls="--",
                    label=f"{name}: greedy test after each chunk, seed mean")  # fmt: skip
        for test, marker in (("room8", "*"), ("room10_partitions", "x")):
            ev = Path(r["run"]) / f"eval_{test}.json"
            if ev.exists():  # greedy test of the final model, one marker per seed
                seeds = json.loads(ev.read_text())[0]["per_seed"]
                x = m["counted_episodes"][: len(seeds), -1]
                y = [e["success_rate"] for e in seeds]
                a1.scatter(x, y, marker=marker, s=50, color=f"C{i}",
                           label=f"{name}: greedy test in {test} (100 episodes)")  # fmt: skip
    a1.axhline(1.0, color="k", lw=0.8, ls=":", label="report, Table 1 (room8): 100/100")
    a1.axhline(0.63, color="grey", lw=0.8, ls=":", label="report, Table 2 (partitions): 63/100")
    a1.set_xlabel("counted training episodes (the epsilon schedule's counter)")
    a2.set_xlabel(f"minutes of training ({device})")
    for a in (a1, a2):
        a.set_ylabel("success rate")
        a.set_ylim(-0.02, 1.05)
    a1.legend(fontsize=6, loc="lower right")
    fig.suptitle(f"Report's sensors (camera, target marked by colour, + lidar), one robot per run, "
                 f"one line per seed; {device}", fontsize=9)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def comparison_groups(info: dict[str, dict]) -> dict[str, list[tuple[str, dict, dict, list]]]:
    """``{comparison spec: [(value, run, group, greedy room8 tests per seed), ...]}`` of the
    runs read, whether one directory holds every group or each group has its own
    (``name@value``)."""
    out: dict[str, list[tuple[str, dict, dict, list]]] = {}
    for name, r in info.items():
        if _base(name) not in COMPARISONS:
            continue
        key = COMPARISONS[_base(name)][1]
        path = r["run"] / "eval_room8.json"
        evals = json.loads(path.read_text()) if path.exists() else []
        for i, g in enumerate(r["groups"]):
            seeds = evals[i]["per_seed"] if i < len(evals) else []
            value = str(g["static"].get(key, "?"))
            out.setdefault(_base(name), []).append((value, r, g, seeds))
    return out


def plot_comparisons(path: Path, info: dict[str, dict], device: str) -> bool:
    """One row per comparison: seed-mean training success per chunk against counted episodes
    and against wall time, one line per value, and its greedy room8 test (seed mean, min-max
    bar) at the counted episodes it ended with. False when no comparison run was read."""
    from matplotlib.figure import Figure

    comps = comparison_groups(info)
    if not comps:
        return False
    fig = Figure(figsize=(12, 3.6 * len(comps)))
    axes = fig.subplots(len(comps), 2, squeeze=False)
    for (base, groups), (a1, a2) in zip(comps.items(), axes, strict=True):
        what = COMPARISONS[base][0]
        for j, (value, _, g, seeds) in enumerate(groups):
            m, kw = g["m"], {"color": f"C{j}", "lw": 1.4}
            x, y = np.mean(m["counted_episodes"], axis=0), np.mean(m["success_rate"], axis=0)
            n = m["success_rate"].shape[0]
            a1.plot(x, y, label=f"{value}: training, mean of {n} seeds", **kw)
            if len(g["secs"]) == len(y):
                a2.plot(g["secs"] / 60.0, y, **kw)
            if seeds:
                v = np.array([e["success_rate"] for e in seeds])
                err = [[v.mean() - v.min()], [v.max() - v.mean()]]
                a1.errorbar([x[-1]], [v.mean()], yerr=err, fmt="*", ms=11, capsize=4,
                            color=f"C{j}", label=f"{value}: greedy room8 test {v.mean():.2f} "
                            f"[{v.min():.2f}, {v.max():.2f}]")  # fmt: skip
        a1.axhline(1.0, color="k", lw=0.8, ls=":", label="report, Table 1 (room8): 100/100")
        a1.set_title(f"{what} ({base})", fontsize=9)
        a1.set_xlabel("counted training episodes (seed mean)")
        a2.set_xlabel(f"minutes of training of the group ({device})")
        for a in (a1, a2):
            a.set_ylabel("success rate")
            a.set_ylim(-0.02, 1.05)
        a2.legend(*a1.get_legend_handles_labels(), fontsize=6, loc="upper left")
    fig.suptitle("The report's comparisons in its Table 1 setting (room8, report's sensors: camera "
                 f"with the target marked by colour + lidar, one robot per run); {device}",
                 fontsize=9)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return True


def plot_batch(path: Path, rows: list[dict], device: str) -> None:
    """Greedy and training success per batch size beside the report's ratios."""
    from matplotlib.figure import Figure

    rows = [r for r in rows if r["experiment"].startswith("batch size")]
    if not rows:
        return
    sizes = [int(r["experiment"].split()[2].rstrip(",")) for r in rows]
    x = np.arange(len(sizes))
    fig = Figure(figsize=(7.5, 3.8))
    ax = fig.subplots()
    rep = [REPORT_BATCH[s][0] / sum(REPORT_BATCH[s]) for s in sizes]
    ax.bar(x - 0.27, rep, 0.27, color="grey", label="report: success / (success + unsuccessful)")
    ax.bar(x, [r["training_ratio"] for r in rows], 0.27, color="C0",
           label="ours: the same ratio over our first 100 training episodes")  # fmt: skip
    g = [r.get("success_rate") or 0.0 for r in rows]
    err = [[v - r.get("success_rate_min", v) for v, r in zip(g, rows, strict=True)],
           [r.get("success_rate_max", v) - v for v, r in zip(g, rows, strict=True)]]  # fmt: skip
    ax.bar(x + 0.27, g, 0.27, yerr=err, color="C1", label="ours: greedy test, seed mean [min, max]")
    ax.set_xticks(x, [str(s) for s in sizes])
    ax.set_xlabel("minibatch size")
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7)
    ax.set_title(f"Batch size in room10_partitions, 100 training episodes ({device})", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _cell(r: dict, key: str) -> str:
    if r.get(key) is None:
        return "not tested"
    return f"{r[key]:.2f} [{r[key + '_min']:.2f}, {r[key + '_max']:.2f}]"


def markdown(rows: list[dict]) -> str:
    """The summary as a markdown table (README_dqn)."""
    batch = any("training_success_ratio" in r for r in rows)
    extra = " training Success:Unsuccessful, first 100 episodes, seed mean |" if batch else ""
    out = ["| experiment | report | greedy success, mean [min, max] over seeds | collision | SPL "
           "| seeds | moves per seed | counted episodes [min, max] | training |" + extra,
           "|---|---|---|---|---|---:|---:|---|---|" + ("---|" if batch else "")]  # fmt: skip
    for r in rows:
        cell = ""
        if batch:
            ratio = r.get("training_success_ratio")
            cell = f" {ratio} ({r['training_ratio']:.2f}) |" if ratio else " |"
        out.append(
            f"| {r['experiment']} | {r['report']} | {_cell(r, 'success_rate')} "
            f"| {_cell(r, 'collision_rate')} | {_cell(r, 'spl')} | {r['seeds']} "
            f"| {r['moves_per_seed']:,.0f} "
            f"| {r['counted_episodes_min']:.0f}-{r['counted_episodes_max']:.0f} "
            f"| {r['training_status']} |" + cell
        )
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", default="runs", help="folder holding the run directories")
    p.add_argument("--out", default="docs/figures", help="output folder")
    p.add_argument("--stem", default="dqn_report_cpu", help="file stem")
    p.add_argument("--device", default="2-core CPU", help="device named in the tables/figures")
    args = p.parse_args(argv)
    rows, info = summary_rows(Path(args.runs), args.device)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{args.stem}_summary.json").write_text(json.dumps(rows, indent=1) + "\n")
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(out / f"{args.stem}_summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    (out / f"{args.stem}_table.md").write_text(markdown(rows))
    others = any(_base(n) != "dqn_batch_size" and _base(n) not in COMPARISONS for n in info)
    if others:
        plot_curves(out / f"{args.stem}_curves.png", info, args.device)
    plot_batch(out / f"{args.stem}_batch_size.png", rows, args.device)
    # the comparisons' curves: <stem>_curves.png when nothing else was read
    plot_comparisons(out / f"{args.stem}_{'comparisons' if others else 'curves'}.png", info,
                     args.device)  # fmt: skip
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
