"""The DSOM paper's facing study (Figs. 4 and 5): all settings x seeds in one vmapped program.

Usage (CPU, ~1-2 min at 10 seeds; ``--seeds 100`` for a GPU)::

    .venv/bin/python train/run_facing_study.py --regime fixed --samples mjx --seeds 10

Writes ``docs/figures/facing_fig4_<tag>.png``, ``facing_fig5_<tag>.png``, a JSON of every curve
and summary (``facing_study_<tag>.json``) and prints the markdown tables of docs/facing.md
(learned settings and hand-made policies).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from homing_jax.sim.robot import DriveHyper
from homing_jax.tasks.facing import FacingHyper
from homing_jax.training import facing_eval as E
from homing_jax.training.facing import PAPER_SETTINGS, build_trainer, scenario_hyper
from homing_jax.training.loop import as_arrays

ROOT = Path(__file__).resolve().parents[1]


def run_all(trainer, seeds: int, eval_noise_w: float, seed: int = 0) -> tuple[dict, dict]:
    """Every paper setting x ``seeds`` runs, vmapped over the flattened (setting, seed) axis."""
    names = list(PAPER_SETTINGS)
    hypers = [scenario_hyper(**PAPER_SETTINGS[n]).replace(eval_noise_w=eval_noise_w) for n in names]
    hyper = jax.tree.map(
        lambda *x: jnp.repeat(jnp.stack(x), seeds, axis=0), *map(as_arrays, hypers)
    )
    keys = jax.random.split(jax.random.PRNGKey(seed), len(names) * seeds)
    init = jax.jit(jax.vmap(trainer.init))
    chunk = jax.jit(jax.vmap(trainer.run_chunk), donate_argnums=0)
    t0 = time.time()
    carry = init(keys, hyper)
    out = []
    for i in range(trainer.n_chunks):
        carry, m = chunk(carry, hyper)
        out.append(jax.tree.map(np.asarray, m))
        if i == 0:
            t_first = time.time() - t0
    total = time.time() - t0
    metrics = {k: np.concatenate([o[k] for o in out], axis=1) for k in out[0]}
    per = {
        n: {k: v[j * seeds : (j + 1) * seeds] for k, v in metrics.items()}
        for j, n in enumerate(names)
    }
    iterations = trainer.static.n_iterations * len(names) * seeds
    timing = {
        "runs": len(names) * seeds,
        "first_chunk_s_incl_compile": t_first,
        "total_s": total,
        "iterations_per_s_after_compile": iterations
        * (1 - 1 / trainer.n_chunks)
        / max(total - t_first, 1e-9),
        "device": str(jax.devices()[0]),
    }
    return per, timing


def hand_made(table, noise_w: float, repeats: int) -> dict:
    """Scores of the hand-made policies with the protocol (noise ``noise_w`` in evaluation)."""
    key = jax.random.PRNGKey(1)
    hyper = FacingHyper(drive=DriveHyper(noise_w=noise_w))
    reps = 1 if noise_w == 0 else repeats
    out = {"rule3": E.evaluate(key, E.rule_policy(3), table, hyper, reps)}
    best = max(
        ((s, E.evaluate(key, E.rule_policy(5, slow_below=s), table, hyper, reps)) for s in
         np.round(np.arange(0.1, 1.01, 0.1), 2)),
        key=lambda x: float(x[1]["success"]),
    )  # fmt: skip
    out[f"rule5(slow_below={best[0]})"] = best[1]
    for acts in ((0, 1, 2), (0, 1, 2, 3, 4)):
        _, m = E.best_planned(key, table, hyper, acts, repeats=reps)
        out[f"planned{len(acts)}"] = m
    return {k: {m: float(v) for m, v in d.items() if m != "per_start"} for k, d in out.items()}


def smooth(y: np.ndarray, w: int = 3) -> np.ndarray:
    """Sliding mean over ``w`` evaluations (edges padded)."""
    k = np.ones(w) / w
    return np.convolve(np.pad(y, (w // 2, w - 1 - w // 2), mode="edge"), k, "valid")


def plot(per: dict, hand: dict, tag: str, out_dir: Path) -> list[Path]:
    """Fig. 4 (3 vs 5 actions, two eps_L) and Fig. 5 (direct vs developmental; N_B)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    it = per["3a_eps0.1"]["iteration"][0] / 1000.0
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, eps in zip(axes, ("0.05", "0.1"), strict=True):
        for name, colour in ((f"3a_eps{eps}", "tab:blue"), (f"5a_eps{eps}", "tab:orange")):
            s = per[name]["eval/success"]
            for j, y in enumerate(s):
                ax.scatter(it, y, s=6, color=colour, alpha=0.35)
                ax.plot(it, smooth(y), color=colour, lw=0.8, alpha=0.7,
                        label=f"{name[:2]} actions" if j == 0 else None)  # fmt: skip
        if "rule3" in hand:
            ax.axhline(hand["rule3"]["success"], color="tab:blue", ls=":", lw=1)
        ax.set(title=f"eps_L = {eps}", xlabel="iterations (x1000)")
        ax.legend(loc="upper left")
    axes[0].set_ylabel("score (mean reward over the 42 starts)")
    fig.tight_layout()
    p4 = out_dir / f"facing_fig4_{tag}.png"
    fig.savefig(p4, dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    left = (
        ("5a_eps0.1", "direct 5 actions", "tab:orange"),
        ("dev_nb5000_eps0.1to0.01", "developmental, eps_L .1->.01", "tab:green"),
    )
    right = (("dev_nb5000_eps0.1", "N_B 5000", "tab:red"),
             ("dev_nb10000_eps0.1", "N_B 10000", "tab:purple"),
             ("dev_nb15000_eps0.1", "N_B 15000", "tab:brown"))  # fmt: skip
    for ax, group in zip(axes, (left, right), strict=True):
        for name, label, colour in group:
            s = per[name]["eval/success"]
            mu, sd = s.mean(0), s.std(0)
            ax.plot(it, mu, color=colour, label=label)
            ax.fill_between(it, mu - sd, mu + sd, color=colour, alpha=0.2)
        ax.set(xlabel="iterations (x1000)")
        ax.legend(loc="upper left")
    axes[0].set(ylabel="score (mean +- std over seeds)", title="direct vs developmental")
    axes[1].set(title="developmental, eps_L = 0.1 kept")
    fig.tight_layout()
    p5 = out_dir / f"facing_fig5_{tag}.png"
    fig.savefig(p5, dpi=110)
    plt.close(fig)
    return [p4, p5]


def markdown(summary: dict, hand: dict) -> str:
    """The README tables."""
    lines = ["| setting | level (last 25 %) | speed (it. to 90 %) | std within | std across"
             " | best eval |", "|---|---|---|---|---|---|"]  # fmt: skip
    for n, s in summary.items():
        lines.append(
            f"| {n} | {s['level']:.3f} | {s['speed']:.0f} | {s['std_within']:.3f} | "
            f"{s['std_across']:.3f} | {s['max']:.3f} |"
        )
    lines += ["", "| hand-made policy | eval noise | success | reward/move | success (40 unique) |",
              "|---|---|---|---|---|"]  # fmt: skip
    for noise, d in hand.items():
        for n, m in d.items():
            lines.append(
                f"| {n} | {noise} | {m['success']:.3f} | {m['reward_per_move']:.3f} | "
                f"{m['success_unique']:.3f} |"
            )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--regime", choices=("fixed", "online"), default="fixed")
    ap.add_argument("--sim", choices=("table", "mjx"), default="table")
    ap.add_argument("--samples", choices=("mjx", "table"), default="mjx")
    ap.add_argument("--seeds", type=int, default=10, help="100 on a GPU")
    ap.add_argument("--iterations", type=int, default=20_000)
    ap.add_argument("--tag", default=None, help="suffix of the output files")
    ap.add_argument("--eval-every", type=int, default=1000)
    ap.add_argument("--eval-noise", type=float, default=0.0, help="turn noise in evaluation")
    ap.add_argument("--hand-repeats", type=int, default=200)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--skip-hand", action="store_true", help="skip the hand-made policies")
    args = ap.parse_args()
    trainer = build_trainer(
        regime=args.regime, sim=args.sim, samples=args.samples,
        n_iterations=args.iterations, eval_every=args.eval_every,
    )  # fmt: skip
    per, timing = run_all(trainer, args.seeds, args.eval_noise)
    it = per["3a_eps0.1"]["iteration"][0]
    summary = {n: E.summarise(it, m["eval/success"]) for n, m in per.items()}
    noises = () if args.skip_hand else (0.0, 0.1)
    hand = {str(nz): hand_made(trainer.table, nz, args.hand_repeats) for nz in noises}
    tag = args.tag or f"{args.regime}_{args.samples if args.regime == 'fixed' else args.sim}"
    args.out.mkdir(parents=True, exist_ok=True)
    figs = [] if args.no_plots else plot(per, hand.get("0.0", {}), tag, args.out)
    record = {
        "args": {k: str(v) for k, v in vars(args).items()},
        "timing": timing,
        "summary": summary,
        "hand_made": hand,
        "curves": {n: m["eval/success"].tolist() for n, m in per.items()},
        "iterations": it.tolist(),
        "figures": [str(f.relative_to(ROOT)) for f in figs],
    }
    (args.out / f"facing_study_{tag}.json").write_text(json.dumps(record, indent=1))
    print(json.dumps(timing))
    print(markdown(summary, hand))


if __name__ == "__main__":
    main()
