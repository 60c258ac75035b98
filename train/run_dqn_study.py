"""The report's DQN study end to end: Table 1, cross-scene tests, Table 2 retrain, JSON summary.

Steps (one seed; the TOML presets next to this file run seed sweeps through ``homing-jax sweep``):

1. train room8 with ``dqn_room8_table1`` (or ``dqn_fast`` with ``--fast``), test 100 greedy
   episodes in room8 (report: 100/100), save the params (msgpack) for transfer;
2. test that model in room10_partitions (report: 52/100) and house (unseen);
3. retrain in room10_partitions from those params with ``dqn_partitions_table2`` (report: 63/100)
   and test it in room10_partitions, room8 and house.

Usage::

    python train/run_dqn_study.py --out results/dqn_study              # the report's settings
    python train/run_dqn_study.py --fast --n-envs 1024 --out results/dqn_fast
    python train/run_dqn_study.py --obs lidar --network mlp --n-envs 16 --tiny   # CPU check
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import numpy as np

from homing_jax.learners.dqn import params_to_bytes
from homing_jax.training import presets
from homing_jax.training.evaluate import evaluate_in_scene
from homing_jax.training.loop import as_arrays, run_trainer

MAX_STEPS = {"room8": 60, "room10_partitions": 100, "house": 100}


def _train(preset: str, overrides: dict, seed: int, log_every: int = 5):
    trainer, hyper, _, _ = presets.resolve(preset, overrides)
    t0 = time.perf_counter()

    def on_chunk(i, m):
        if i % log_every == 0 or i == trainer.n_chunks - 1:
            keys = ("env_steps", "counted_episodes", "success_rate", "collision_rate", "loss",
                    "epsilon", "lr")  # fmt: skip
            row = {k: round(float(m[k][-1]), 5) for k in keys}
            print(f"[{preset}] chunk {i} t={time.perf_counter() - t0:.0f}s {row}", flush=True)

    carry, metrics = run_trainer(trainer, as_arrays(hyper), jax.random.PRNGKey(seed), on_chunk)
    return trainer, carry, metrics, time.perf_counter() - t0


def _tests(trainer, learner, scenes, n_episodes: int, seed: int) -> dict:
    out = {}
    for scene in scenes:
        m = evaluate_in_scene(
            trainer, learner, scene, MAX_STEPS[scene], n_episodes=n_episodes,
            key=jax.random.PRNGKey(10_000 + seed),
        )  # fmt: skip
        out[scene] = m
        print(f"  test in {scene}: {json.dumps({k: round(v, 4) for k, v in m.items()})}")
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default="results/dqn_study")
    p.add_argument("--fast", action="store_true", help="dqn_fast presets (GPU scale)")
    p.add_argument("--n-envs", type=int, default=None)
    p.add_argument("--obs", default=None, help="state | lidar | camera_lidar")
    p.add_argument("--network", default=None, help="mlp | nature_cnn")
    p.add_argument("--tiny", action="store_true", help="few chunks, for a CPU smoke run")
    p.add_argument("--episodes", type=int, default=100, help="greedy test episodes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-episodes", type=int, default=None, help="counted training episodes")
    p.add_argument("--chunks", type=int, default=None, help="n_chunks of both trainings")
    a = p.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)

    common: dict = {}
    if a.n_envs:
        common["n_envs"] = a.n_envs
    if a.obs:
        common["obs"] = a.obs
        common["stack"] = 4 if a.obs == "camera_lidar" else 1
    if a.network:
        common["network"] = a.network
    if a.tiny:
        common.update(n_chunks=4, steps_per_chunk=200)
    if a.chunks:
        common["n_chunks"] = a.chunks
    if a.n_episodes:
        common["n_episodes"] = a.n_episodes
    pre1, pre2 = (
        ("dqn_fast", "dqn_fast") if a.fast else ("dqn_room8_table1", "dqn_partitions_table2")
    )
    ov1 = {**common, **({"scene": "room8"} if a.fast else {})}
    ov2 = {**common, **({"scene": "room10_partitions"} if a.fast else {})}
    if a.fast:  # the Table 2 schedule on top of the fast preset
        ov2.update({"exploration.eps_start": 0.1, "exploration.eps_end": 0.01, "dqn.gamma": 0.99})

    summary: dict = {"device": str(jax.devices()[0]), "presets": [pre1, pre2], "common": common}
    tr1, c1, m1, s1 = _train(pre1, ov1, a.seed)
    params_path = out / "room8_params.msgpack"
    params_path.write_bytes(params_to_bytes(c1.learner.params))
    summary["room8_train"] = {"wall_s": s1, "final": {k: float(v[-1]) for k, v in m1.items()}}
    summary["room8_model"] = _tests(tr1, c1.learner, MAX_STEPS, a.episodes, a.seed)

    tr2, c2, m2, s2 = _train(pre2, {**ov2, "init_params_path": str(params_path)}, a.seed)
    (out / "partitions_params.msgpack").write_bytes(params_to_bytes(c2.learner.params))
    summary["partitions_train"] = {"wall_s": s2, "final": {k: float(v[-1]) for k, v in m2.items()}}
    summary["partitions_model"] = _tests(tr2, c2.learner, MAX_STEPS, a.episodes, a.seed)
    summary["report"] = {"room8": 1.0, "room8_model_in_partitions": 0.52, "partitions": 0.63}
    np.savez(out / "train_metrics.npz", **{f"room8/{k}": v for k, v in m1.items()},
             **{f"partitions/{k}": v for k, v in m2.items()})  # fmt: skip
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps({k: summary[k] for k in ("room8_model", "partitions_model")}, indent=1))


if __name__ == "__main__":
    main()
