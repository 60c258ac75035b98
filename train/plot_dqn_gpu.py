"""Learning curves of the recorded GPU DQN runs (greedy success vs training seconds).

Reads the JSON kept in ``benchmarks/results/`` and writes ``docs/figures/dqn_gpu_curves.png``::

    python train/plot_dqn_gpu.py

Curves: the report's network (camera + lidar frames, Nature CNN) and the lidar + state MLP in
room8 (``benchmarks/dqn.py --time-to-skill``, one H100), and the MLP trained on procedural
variants of room10_partitions (``train/run_dqn_gpu.py --stages layouts``, one H200) with its
greedy tests in the fixed room10_partitions, and the odometry-pose MLP in the fixed
room10_partitions (a fine-tuning run's curve starts where the run it continues ended).
Training seconds exclude compiles and tests.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RES = ROOT / "benchmarks" / "results"
RUNS = (
    ("dqn_skill_cnn_h100.json", "room8, camera+lidar CNN (H100)", None),
    ("dqn_skill_mlp_h100.json", "room8, lidar+state MLP (H100)", None),
    ("dqn_gpu_layouts_h200.json", "procedural partition rooms, MLP, test room10_partitions (H200)",
     "layouts"),
    ("dqn_gpu_partitions_pose_h200.json",
     "room10_partitions, lidar+state+pose MLP 256-256, gamma .99 (H200)", "partitions"),
    ("dqn_gpu_partitions_concurrent_h100.json:partitions_pose_nstep3",
     "room10_partitions, pose MLP, 3-step returns, GPU shared by 3 runs (H100)", "partitions"),
    ("dqn_gpu_partitions_finetune_h100.json",
     "... then fine-tuned alone: lr 1e-4, eps .1 -> .02 (H100)", "partitions"),
)  # fmt: skip
# a run that continues another one's params: its curve starts where that one's training ended
CONTINUES = {"dqn_gpu_partitions_finetune_h100.json":
             "dqn_gpu_partitions_concurrent_h100.json:partitions_pose_nstep3"}  # fmt: skip
REPORT = {"report room8 (100/100)": 1.0, "report partitions (63 %)": 0.63}


def _history(fname: str, stage: str | None) -> list[dict] | None:
    """A run's greedy-test history; ``FILE:RUN`` names one run of a file of several."""
    name, _, run = fname.partition(":")
    if not (RES / name).exists():
        return None
    d = json.loads((RES / name).read_text())
    d = d["runs"][run] if run else d
    return d["stages"][stage]["history"] if stage else d["history"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default=str(ROOT / "docs" / "figures" / "dqn_gpu_curves.png"))
    a = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    ends = {}
    for fname, label, stage in RUNS:
        h = _history(fname, stage)
        if h is None:
            print(f"skip {fname}: not recorded")
            continue
        t0 = ends.get(CONTINUES.get(fname), 0.0)
        ends[fname] = t0 + h[-1]["train_s"]
        xs = [t0 + r["train_s"] for r in h]
        ax.plot(xs, [r["success"] for r in h], marker=".", label=label)
    for (name, level), style in zip(REPORT.items(), ("--", ":"), strict=True):
        ax.axhline(level, color="grey", ls=style, lw=1, label=name)
    ax.set_xlabel("training wall-clock s (compile and tests excluded), 1024 robots")
    ax.set_ylabel("greedy success (100 episodes)")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=120)
    print(a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
