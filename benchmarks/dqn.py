"""DQN homing throughput and time-to-skill; prints JSON (one object per line, then a summary).

End-to-end env steps/s counts everything of a training chunk: acting, physics, rendering of
the observations (camera + lidar for ``camera_lidar``), replay writes, sampling and gradient
updates. Compile time is measured separately (AOT ``lower().compile()``)::

    python benchmarks/dqn.py --n-envs 256 1024 4096 --batch-sizes 32 256
    python benchmarks/dqn.py --obs lidar --network mlp --n-envs 64        # CPU sanity run
    python benchmarks/dqn.py --time-to-skill --n-envs 1024 --target 0.95  # room8, greedy eval

Targets on one H100: >= 100,000 env steps/s with learning; < 5 min to 95 % success in room8.
"""

from __future__ import annotations

import homing_jax

homing_jax.import_mjx_quietly()  # mujoco.mjx prints import notes: keep the JSON on stdout clean

import argparse
import json
import time

import jax
import numpy as np

from homing_jax.learners import exploration as ex
from homing_jax.training.dqn_homing import DQNHomingStatic, DQNHomingTrainer
from homing_jax.training.loop import as_arrays


def _static(a, n_envs: int, batch: int, **kw) -> DQNHomingStatic:
    return DQNHomingStatic(
        scene=a.scene,
        obs=a.obs,
        network=a.network,
        stack=4 if a.obs == "camera_lidar" else 1,
        max_steps=60 if a.scene == "room8" else 100,
        n_envs=n_envs,
        batch_size=batch,
        updates_per_step=a.updates_per_step,
        replay_size=max(a.replay_per_env * n_envs, 10 * batch),
        learning_starts=kw.pop("learning_starts", 0),
        steps_per_chunk=a.steps_per_chunk,
        exploration=ex.ExplorationStatic("episodic_action", a.n_episodes, True),
        **kw,
    )


def _hyper(tr: DQNHomingTrainer):
    h = tr.default_hyper()
    return as_arrays(
        h.replace(
            dqn=h.dqn.replace(gamma=0.975, target_period=500),
            exploration=h.exploration.replace(eps_start=1.0, eps_end=0.02),
        )
    )


def _compile(tr: DQNHomingTrainer, hyper):
    t0 = time.perf_counter()
    init = jax.jit(tr.init).lower(jax.random.PRNGKey(0), hyper).compile()
    carry = init(jax.random.PRNGKey(0), hyper)
    chunk = jax.jit(tr.run_chunk, donate_argnums=0).lower(carry, hyper).compile()
    return init, chunk, carry, time.perf_counter() - t0


def throughput(a, n_envs: int, batch: int) -> dict:
    """Steady-state env steps/s and updates/s of training chunks (learning from step 0)."""
    tr = DQNHomingTrainer(_static(a, n_envs, batch))
    hyper = _hyper(tr)
    _, chunk, carry, compile_s = _compile(tr, hyper)
    carry, m = chunk(carry, hyper)  # warm-up: fills the replay past one batch
    jax.block_until_ready(m)
    t0 = time.perf_counter()
    for _ in range(a.chunks):
        carry, m = chunk(carry, hyper)
    jax.block_until_ready(m)
    dt = time.perf_counter() - t0
    steps = a.chunks * a.steps_per_chunk * n_envs
    updates = a.chunks * a.steps_per_chunk * a.updates_per_step
    return {
        "bench": "dqn_train_throughput",
        "device": str(jax.devices()[0].device_kind),
        "obs": a.obs,
        "network": a.network,
        "n_envs": n_envs,
        "batch_size": batch,
        "updates_per_step": a.updates_per_step,
        "compile_s": round(compile_s, 2),
        "env_steps_per_s": round(steps / dt, 1),
        "updates_per_s": round(updates / dt, 1),
        "samples_per_s": round(updates * batch / dt, 1),
        "final_loss": float(m["loss"][-1]),
    }


def time_to_skill(a, n_envs: int, batch: int) -> dict:
    """Wall time (compile excluded) until greedy success >= ``a.target`` over 100 episodes."""
    tr = DQNHomingTrainer(_static(a, n_envs, batch, learning_starts=a.learning_starts))
    hyper = _hyper(tr)
    _, chunk, carry, compile_s = _compile(tr, hyper)
    t0 = time.perf_counter()
    ev = jax.jit(tr.evaluate).lower(carry.learner, hyper, jax.random.PRNGKey(1)).compile()
    eval_compile_s = time.perf_counter() - t0
    t_train, t_eval, history, ok = 0.0, 0.0, [], False
    for i in range(a.max_chunks):
        t0 = time.perf_counter()
        carry, m = chunk(carry, hyper)
        jax.block_until_ready(m)
        t_train += time.perf_counter() - t0
        if (i + 1) % a.eval_every:
            continue
        t0 = time.perf_counter()
        e = jax.device_get(ev(carry.learner, hyper, jax.random.PRNGKey(100 + i)))
        t_eval += time.perf_counter() - t0
        row = {"chunk": i, "train_s": round(t_train, 1), "env_steps": float(m["env_steps"][-1]),
               "success": float(e["success_rate"]), "spl": float(e["spl"])}  # fmt: skip
        history.append(row)
        print(json.dumps(row), flush=True)
        if e["success_rate"] >= a.target:
            ok = True
            break
        if t_train > a.budget_s:
            break
    return {
        "bench": "dqn_time_to_skill",
        "device": str(jax.devices()[0].device_kind),
        "scene": a.scene,
        "obs": a.obs,
        "n_envs": n_envs,
        "batch_size": batch,
        "target_success": a.target,
        "reached": ok,
        "train_s": round(t_train, 1),
        "eval_s": round(t_eval, 1),
        "compile_s": round(compile_s, 1),
        "eval_compile_s": round(eval_compile_s, 1),
        "env_steps": history[-1]["env_steps"] if history else 0.0,
        "history": history,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scene", default="room8")
    p.add_argument("--obs", default="camera_lidar")
    p.add_argument("--network", default="nature_cnn")
    p.add_argument("--n-envs", type=int, nargs="+", default=[256, 1024, 4096])
    p.add_argument("--batch-sizes", type=int, nargs="+", default=[256])
    p.add_argument("--updates-per-step", type=int, default=1)
    p.add_argument("--replay-per-env", type=int, default=200, help="replay slots per robot")
    p.add_argument("--steps-per-chunk", type=int, default=50)
    p.add_argument("--chunks", type=int, default=5, help="timed chunks per throughput point")
    p.add_argument("--n-episodes", type=int, default=20_000, help="epsilon schedule length")
    p.add_argument("--time-to-skill", action="store_true")
    p.add_argument("--target", type=float, default=0.95)
    p.add_argument("--learning-starts", type=int, default=20_000)
    p.add_argument("--eval-every", type=int, default=4, help="chunks between greedy tests")
    p.add_argument("--max-chunks", type=int, default=2000)
    p.add_argument("--budget-s", type=float, default=600.0)
    a = p.parse_args()
    rows = []
    for n in a.n_envs:
        for b in a.batch_sizes:
            row = time_to_skill(a, n, b) if a.time_to_skill else throughput(a, n, b)
            rows.append(row)
            print(json.dumps({k: v for k, v in row.items() if k != "history"}), flush=True)
    best = max((r.get("env_steps_per_s", 0.0) for r in rows), default=0.0)
    print(json.dumps({"summary": True, "device": str(jax.devices()[0]), "runs": len(rows),
                      "best_env_steps_per_s": best}))  # fmt: skip


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    main()
