"""Summary table and learning curves of the report's (001) one-robot experiments.

Reads the run directories of ``train/report_cpu.sh`` (finished, stopped at their budget, or
cut short: the metrics of every committed chunk are read from the checkpoints, so a partial
run is summarised as far as it got and labelled so) and their ``eval_<room>.json`` greedy tests
(``homing-jax eval``, 100 episodes per seed). Writes ``<stem>_summary.csv`` / ``.json`` (one
row per test: greedy success / collision / SPL mean [min, max] over seeds beside the report's
figure, moves and counted episodes per seed, training seconds, status) and
``<stem>_curves.png`` (training success of the epsilon-greedy robot per chunk against counted
episodes and against wall time, one line per seed)::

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

DEVICE = "cpu (timing.json not written: run cut short)"
SENSORS = "report's: camera (target marked by colour) + lidar, Nature CNN"
# (run dir name, eval name) -> (experiment, the report's figure)
TESTS = {
    ("dqn_room8_table1_cpu", "room8"): ("Table 1: room8, tested in room8", "100/100"),
    ("dqn_room8_table1_cpu", "room10_partitions"): (
        "room8 model tested in room10_partitions", "52/100"),
    ("dqn_partitions_table2_cpu", "room10_partitions"): (
        "Table 2: room10_partitions retrained from the room8 model", "63/100"),
    ("dqn_partitions_table2_cpu", "room8"): (
        "Table 2 (partitions) model tested in room8", "always found"),
}  # fmt: skip


def run_metrics(run: Path) -> dict:
    """Per-chunk metrics of group 0 (all batches), chunks done, the planned chunks, status and
    cumulative wall seconds per chunk."""
    extras = [checkpoint.load_extra(p) for p in sorted((run / "ckpt").glob("g000_b???.msgpack"))]
    if not extras:
        raise SystemExit(f"{run}: no committed chunk yet")
    n = [len(e["runs"]) for e in extras]
    m = {k: np.concatenate([np.asarray(e["metrics"][k])[:k_n] for e, k_n in zip(extras, n,
                                                                               strict=True)])
         for k in extras[0]["metrics"]}  # fmt: skip
    done = min(int(e["chunk"]) for e in extras)
    spec = tomllib.loads((run / "spec.toml").read_text())
    planned = int(spec.get("overrides", {}).get("n_chunks", 0)) or None
    stopped = sorted((run / "ckpt").glob("g000_b???_budget.json"))
    if stopped and len(stopped) == len(extras):
        status = f"budget spent by every seed after {done} chunks"
    elif planned and done >= planned:
        status = f"all {planned} chunks (budget not spent by every seed)"
    else:
        status = f"PARTIAL: cut after {done} of at most {planned} chunks"
    timing = json.loads((run / "timing.json").read_text()) if (run / "timing.json").exists() else {}
    rows = sorted((c for c in timing.get("chunks", []) if c["group"] == 0 and c["batch"] == 0),
                  key=lambda c: c["chunk"])  # fmt: skip
    secs = np.cumsum([c["seconds"] for c in rows])[:done]
    if len(secs) < done:  # cut short: timing.json is written at the end; read the log instead
        secs = log_seconds(run.parent / f"{run.name}.log")[:done]
    return {"m": m, "done": done, "planned": planned, "status": status, "secs": secs, "run": run,
            "device": timing.get("device", DEVICE), "spec": spec}  # fmt: skip


def log_seconds(log: Path) -> np.ndarray:
    """Cumulative training seconds after each chunk of batch 0 from the sweep's progress lines
    (``[HH:MM:SS] group 0 batch 0: chunk k/n; ...``; every launch appends to the log). The first
    chunk of each launch is taken to last as long as its second (its start is not logged)."""
    if not log.exists():
        return np.zeros(0)
    stamps: dict[int, float] = {}
    launches: list[list[tuple[int, float]]] = [[]]
    day = 0.0
    last = None
    for line in log.read_text(errors="replace").splitlines():
        if line.startswith("compiling group 0 init"):
            launches.append([])
        if "] group 0 batch 0: chunk " not in line or not line.startswith("["):
            continue
        h, m, sec = (int(x) for x in line[1:9].split(":"))
        t = h * 3600 + m * 60 + sec + day
        if last is not None and t < last:
            day, t = day + 86400.0, t + 86400.0
        last = t
        k = int(line.split(": chunk ")[1].split("/")[0])
        launches[-1].append((k, t))
    total = 0.0
    for pts in (p for p in launches if p):
        d = [b - a for (_, a), (_, b) in zip(pts, pts[1:], strict=False)]
        first = d[0] if d else 0.0
        for i, (k, _) in enumerate(pts):
            total += first if i == 0 else d[i - 1]
            stamps[k] = total
    return np.asarray([stamps[k] for k in sorted(stamps)], np.float64)


def _spread(rows: list[dict], key: str) -> tuple[float, float, float]:
    v = [r[key] for r in rows]
    return float(np.mean(v)), float(np.min(v)), float(np.max(v))


def summary_rows(runs: Path) -> tuple[list[dict], dict[str, dict]]:
    """One row per (run, eval) of :data:`TESTS` that exists; the runs' metrics by name."""
    out, info = [], {}
    for (name, test), (experiment, report) in TESTS.items():
        run = runs / name
        if not (run / "ckpt").is_dir():
            continue
        if name not in info:
            info[name] = run_metrics(run)
        r = info[name]
        m = r["m"]
        row = {"experiment": experiment, "sensors": SENSORS, "report": report,
               "seeds": int(m["env_steps"].shape[0]), "device": r["device"],
               "training_status": r["status"],
               "moves_per_seed": float(np.mean(m["env_steps"][:, -1])),
               "counted_episodes_min": float(np.min(m["counted_episodes"][:, -1])),
               "counted_episodes_max": float(np.max(m["counted_episodes"][:, -1])),
               "budget_episodes": None, "train_s": float(r["secs"][-1]) if len(r["secs"]) else None,
               "s_per_move_all_seeds": None}  # fmt: skip
        if len(r["secs"]):
            row["s_per_move_all_seeds"] = row["train_s"] / max(row["moves_per_seed"], 1.0)
        path = run / f"eval_{test}.json"
        if path.exists():
            ev = json.loads(path.read_text())[0]
            seeds = ev["per_seed"]
            for key in ("success_rate", "collision_rate", "timeout_rate", "spl", "mean_steps"):
                mean, lo, hi = _spread(seeds, key)
                row.update({key: mean, f"{key}_min": lo, f"{key}_max": hi})
            row["per_seed_success"] = [s["success_rate"] for s in seeds]
        else:
            row["success_rate"] = None  # greedy test not run yet
        out.append(row)
    return out, info


def plot_curves(path: Path, info: dict[str, dict]) -> None:
    """Training success per chunk against counted episodes and against wall time."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.2))
    a1, a2 = fig.subplots(1, 2)
    for i, (name, r) in enumerate(info.items()):
        m, secs = r["m"], r["secs"]
        for s in range(m["success_rate"].shape[0]):
            kw = {"color": f"C{i}", "alpha": 0.8, "lw": 1.2}
            label = f"{name} ({r['status'].split(':')[0]})" if s == 0 else None
            a1.plot(m["counted_episodes"][s], m["success_rate"][s], label=label, **kw)
            if len(secs) == m["success_rate"].shape[1]:
                a2.plot(secs / 3600.0, m["success_rate"][s], **kw)
        for test, marker in (("room8", "*"), ("room10_partitions", "x")):
            ev = Path(r["run"]) / f"eval_{test}.json"
            if ev.exists():  # greedy test of the final model, one marker per seed
                seeds = json.loads(ev.read_text())[0]["per_seed"]
                x = m["counted_episodes"][: len(seeds), -1]
                a1.scatter(
                    x,
                    [e["success_rate"] for e in seeds],
                    marker=marker,
                    s=60,
                    color=f"C{i}",
                    label=f"{name}: greedy test in {test} (100 episodes)",
                )
    a1.set_xlabel("counted training episodes (successes: the epsilon schedule's counter)")
    a2.set_xlabel("wall hours of training, one pinned core of a shared 2-core CPU (load ~10)")
    for a in (a1, a2):
        a.set_ylabel("success (lines: training, epsilon-greedy, per chunk)")
        a.set_ylim(-0.02, 1.02)
    a1.legend(fontsize=7, loc="upper left")
    fig.suptitle("Report's sensors (camera, target marked by colour, + lidar); one line per seed",
                 fontsize=9)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _cell(r: dict, key: str) -> str:
    if r.get(key) is None:
        return "not tested"
    return f"{r[key]:.2f} [{r[key + '_min']:.2f}, {r[key + '_max']:.2f}]"


def markdown(rows: list[dict]) -> str:
    """The summary as a markdown table (README_dqn)."""
    out = ["| experiment | report | greedy success, mean [min, max] over seeds | collision | SPL "
           "| moves per seed | counted episodes [min, max] | training |",
           "|---|---|---|---|---|---:|---|---|"]  # fmt: skip
    for r in rows:
        out.append(
            f"| {r['experiment']} | {r['report']} | {_cell(r, 'success_rate')} "
            f"| {_cell(r, 'collision_rate')} | {_cell(r, 'spl')} | {r['moves_per_seed']:,.0f} "
            f"| {r['counted_episodes_min']:.0f}-{r['counted_episodes_max']:.0f} "
            f"| {r['training_status']} |"
        )
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", default="runs", help="folder holding the run directories")
    p.add_argument("--out", default="docs/figures", help="output folder")
    p.add_argument("--stem", default="dqn_report_cpu", help="file stem")
    args = p.parse_args(argv)
    rows, info = summary_rows(Path(args.runs))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{args.stem}_summary.json").write_text(json.dumps(rows, indent=1) + "\n")
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(out / f"{args.stem}_summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    (out / f"{args.stem}_table.md").write_text(markdown(rows))
    if info:
        plot_curves(out / f"{args.stem}_curves.png", info)
    print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
