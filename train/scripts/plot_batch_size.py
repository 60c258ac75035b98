"""Success vs replay batch size, next to the report's table (section 2.2.2.1).

Reads a finished ``dqn_batch_size`` sweep directory and writes ``<name>.png`` (success vs
batch size, titled with the device and the scale of the sweep) and ``<name>.json`` into it (or
into ``--out``); ``<name>`` is ``--name``, default the spec's name. With ``--out`` elsewhere,
the run's ``summary.csv`` and ``curves.png`` are copied there as ``<name>_summary.csv`` and
``<name>_curves.png``::

    homing-jax sweep train/sweeps/dqn_batch_size_cpu.toml --out runs/dqn_batch_size_cpu
    python train/scripts/plot_batch_size.py runs/dqn_batch_size_cpu --out docs/figures
    homing-jax sweep train/sweeps/dqn_batch_size_gpu.toml --out runs/dqn_batch_size_gpu
    python train/scripts/plot_batch_size.py runs/dqn_batch_size_gpu --out docs/figures \
        --device "1x H100"

Per run, the training success fraction is successes / episodes at the end of the training
budget (the first chunk with ``training_done``; the report counted successful : unsuccessful
episodes over its 100 training episodes). Mean and spread over the seeds per batch size.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np

from homing_jax.io.results import SweepResults

# report: batch size -> (successful, unsuccessful) episodes
REPORT = {2: (26, 45), 8: (24, 37), 10: (23, 50), 16: (12, 32), 32: (30, 15), 64: (50, 50),
          128: (32, 25)}  # fmt: skip


def success_fractions(res: SweepResults) -> dict[int, np.ndarray]:
    """``{batch_size: per-seed success fraction}`` from the sweep's chunk metrics."""
    out: dict[int, np.ndarray] = {}
    for c in res.configs:
        m = res.metrics[c["config_id"]]
        done = m["training_done"].reshape(m["training_done"].shape[0], -1) > 0.5
        k = np.where(done.any(1), done.argmax(1), done.shape[1] - 1)
        succ = m["successes"].reshape(done.shape)[np.arange(len(k)), k]
        eps = m["episodes"].reshape(done.shape)[np.arange(len(k)), k]
        out[int(c["overrides"]["batch_size"])] = succ / np.maximum(eps, 1)
    return dict(sorted(out.items()))


def describe(res: SweepResults, device: str | None = None) -> str:
    """One line on where and at what scale the sweep ran (the figure's title)."""
    ov = res.spec.get("overrides", {})
    if device is None:  # timing.json records str(jax.devices()[0]), e.g. "cpu:0", "cuda:0"
        path = Path(res.run_dir) / "timing.json"
        device = json.loads(path.read_text()).get("device") if path.exists() else None
    n_envs, stack = ov.get("n_envs"), ov.get("stack")
    obs = f"{ov.get('obs', '?')}" + (f" x{stack}" if stack and stack > 1 else "")
    if ov.get("obs") in ("state", "lidar", "lidar_pose") or "privileged" in str(ov.get("obs")):
        obs = f"PRIVILEGED {obs} (true target state)"  # not the report's camera
    if ov.get("scene"):
        obs = f"{ov['scene']}, {obs}"
    else:
        obs = f"room10_partitions (B.2.2), {obs}"
    moves = ov.get("steps_per_chunk", 0) * ov.get("n_chunks", 0)
    parts = [
        str(device or "device ?"),
        f"{obs}, {ov.get('network', '?')}",
        f"{n_envs} robot{'s' if n_envs != 1 else ''}/run" if n_envs else None,
        f"{moves:,} moves/run" if moves else None,
        f"{ov['n_episodes']} episodes/run" if "n_episodes" in ov else None,
    ]
    return " | ".join(p for p in parts if p)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run_dir")
    p.add_argument("--out", default=None, help="folder for the PNG and JSON (default: run_dir)")
    p.add_argument("--name", default=None, help="output file stem (default: the spec's name)")
    p.add_argument(
        "--device", default=None, help="device named in the title (default: timing.json's)"
    )
    a = p.parse_args(argv)
    res = SweepResults(a.run_dir)
    fr = success_fractions(res)
    out = Path(a.out or a.run_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = {
        b: {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max()),
            "seeds": len(v), "report": REPORT[b][0] / sum(REPORT[b]) if b in REPORT else None}
        for b, v in fr.items()
    }  # fmt: skip
    name = a.name or res.spec.get("name", "batch_size")
    (out / f"{name}.json").write_text(json.dumps(table, indent=1))
    if out.resolve() != Path(a.run_dir).resolve():
        for src, dst in (("summary.csv", "_summary.csv"), ("curves.png", "_curves.png")):
            if (Path(a.run_dir) / src).exists():
                shutil.copyfile(Path(a.run_dir) / src, out / f"{name}{dst}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bs = list(fr)
    x = np.arange(len(bs))
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    mean = [table[b]["mean"] for b in bs]
    lo = [table[b]["mean"] - table[b]["min"] for b in bs]
    hi = [table[b]["max"] - table[b]["mean"] for b in bs]
    ax.errorbar(x, mean, yerr=[lo, hi], fmt="o-", capsize=3,
                label=f"homing_jax, mean and range of {table[bs[0]]['seeds']} seeds")  # fmt: skip
    rep = [table[b]["report"] for b in bs]
    if any(r is not None for r in rep):
        ax.plot(x, [np.nan if r is None else r for r in rep], "s--", color="grey",
                label="report (one run each)")  # fmt: skip
    ax.set_xticks(x, [str(b) for b in bs])
    ax.set_xlabel("replay batch size")
    ax.set_ylabel("training success fraction")
    ax.set_ylim(0, 1)
    ax.set_title(describe(res, a.device), fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=120)
    for b in bs:
        print(f"batch {b:4d}: {table[b]['mean']:.3f} [{table[b]['min']:.3f}, {table[b]['max']:.3f}]"
              f"  report {table[b]['report']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
