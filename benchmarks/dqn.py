"""DQN homing throughput and time-to-skill; prints JSON (one object per line, then a summary).

End-to-end env steps/s counts everything of a generic-trainer chunk
(``engine/trainer.py`` via ``build_dqn_homing``): acting, physics, rendering of the
observations (camera + lidar for ``camera_lidar``), replay writes, sampling and gradient
updates. Compile time is measured separately (AOT ``lower().compile()``)::

    python benchmarks/dqn.py --n-envs 256 1024 4096 --batch-sizes 32 256
    python benchmarks/dqn.py --obs lidar --network mlp --n-envs 64        # CPU sanity run
    python benchmarks/dqn.py --time-to-skill --n-envs 1024 --target 0.95  # room8, greedy eval
    python benchmarks/dqn.py --breakdown                                  # where a move goes

``--breakdown`` times each part of one training move
alone at the same batch -- physics (the task's ``move``), sensors (its ``sense``), acting
(``learner.act`` on the stacked obs), replay add, replay sample, updates (``learner.update``
on a sampled batch) -- against the whole generic-trainer iteration.

Targets on one H100: >= 100,000 env steps/s with learning; < 5 min to 95 % success in room8.
"""

from __future__ import annotations

import homing_jax

homing_jax.import_mjx_quietly()  # mujoco.mjx prints import notes: keep the JSON on stdout clean

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from homing_jax.engine.loop import as_arrays
from homing_jax.engine.trainer import Trainer
from homing_jax.experiments.homing.build import build_dqn_homing
from homing_jax.learners import replay as rp


def _static(a, n_envs: int, batch: int, **kw) -> dict:
    """The benchmark's DQN homing keys (report's CNN by default, learning from step 0)."""
    return dict(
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
        strategy="episodic_action",
        n_episodes=a.n_episodes,
        count_only_successes=True,
        **kw,
    )


def _hyper(tr: Trainer):
    """``dqn_fast``'s hyper values (gamma .975, target period 500, eps 1 -> .02)."""
    h = tr.default_hyper()
    return as_arrays(
        h.replace(
            learner=h.learner.replace(gamma=0.975, target_period=500),
            exploration=h.exploration.replace(eps_start=1.0, eps_end=0.02),
        )
    )


def _compile(tr: Trainer, hyper):
    t0 = time.perf_counter()
    init = jax.jit(tr.init).lower(jax.random.PRNGKey(0), hyper).compile()
    carry = init(jax.random.PRNGKey(0), hyper)
    chunk = jax.jit(tr.run_chunk, donate_argnums=0).lower(carry, hyper).compile()
    return init, chunk, carry, time.perf_counter() - t0


def throughput(a, n_envs: int, batch: int) -> dict:
    """Steady-state env steps/s and updates/s of training chunks (learning from step 0)."""
    tr = build_dqn_homing(**_static(a, n_envs, batch))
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
    tr = build_dqn_homing(**_static(a, n_envs, batch, learning_starts=a.learning_starts))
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


def _part(fn, args, a, donate: tuple[int, ...] = (), chain: int | None = None):
    """Compile ``fn`` (AOT) and warm it up; then ``a.repeats`` times, ``a.calls`` calls
    dispatched back to back and one block: the median ms per call (dispatch overlapped, as
    in a chunk, where nothing waits between parts).

    With ``chain`` the output replaces argument ``chain`` for the next call (a donated
    buffer, as inside the trainer's scan, where the update happens in place).
    """
    t0 = time.perf_counter()
    compiled = jax.jit(fn, donate_argnums=donate).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    args = list(args)
    times = []
    for i in range(a.repeats + 1):  # round 0 is the warm-up
        t0 = time.perf_counter()
        for _ in range(1 if i == 0 else a.calls):
            out = compiled(*args)
            if chain is not None:
                args[chain] = out
        jax.block_until_ready(out)
        if i:
            times.append((time.perf_counter() - t0) / a.calls)
    return out, {"compile_s": round(compile_s, 3), "ms": 1e3 * float(np.median(times))}


def breakdown(a, n_envs: int, batch: int) -> dict:
    """ms per training move of each part alone vs the generic trainer's iteration."""
    tr = build_dqn_homing(**_static(a, n_envs, batch))
    hyper = _hyper(tr)
    task, learner, rs = tr.task, tr.learner, tr.replay_static
    _, chunk, carry, compile_s = _compile(tr, hyper)
    carry, m = chunk(carry, hyper)  # warm-up: the replay holds a chunk, learning is on
    jax.block_until_ready(m)
    times = []
    for _ in range(a.chunks):
        t0 = time.perf_counter()
        carry, m = chunk(carry, hyper)
        jax.block_until_ready(m)
        times.append(time.perf_counter() - t0)
    iteration_ms = 1e3 * float(np.median(times)) / a.steps_per_chunk
    n, model = n_envs, tr.model
    keys = jax.random.split(jax.random.PRNGKey(7), n)
    action = jax.random.randint(jax.random.PRNGKey(8), (n,), 0, task.num_actions)
    es = carry.env_state
    parts = {}

    def physics(keys, data, action):
        return jax.vmap(task.move, (0, None, 0, 0, None))(keys, model, data, action, hyper.task)

    (data, _), parts["physics"] = _part(physics, (keys, es.data, action), a)

    def sensors(keys, data, task_state):
        return jax.vmap(task.sense, (0, None, 0, 0, None))(
            keys, model, data, task_state, hyper.task
        )

    sensed, parts["sensors"] = _part(sensors, (keys, data, es.task), a)

    def act(key, ls, obs, eps):
        return learner.act(key, ls, obs, hyper.learner, eps)

    eps = carry.explore.epsilon
    _, parts["acting"] = _part(act, (jax.random.PRNGKey(9), carry.learner, carry.obs, eps), a)
    zeros = jnp.zeros((n,), bool)
    reward = jnp.zeros((n,), jnp.float32)

    def add(replay, frame, action):
        return rp.replay_add(rs, replay, frame, action, reward, zeros, zeros, autoreset=zeros)

    replay, parts["replay_add"] = _part(
        add, (carry.replay, sensed.obs, action), a, donate=(0,), chain=0
    )

    def sample(replay, key):
        b = rp.replay_sample(rs, replay, key, hyper.learner.gamma)
        if tr.static.stack == 0:  # as the trainer: the ring stores one-frame stacks
            b = b.replace(obs=b.obs[..., 0], next_obs=b.next_obs[..., 0])
        return b

    sampled, parts["replay_sample"] = _part(sample, (replay, jax.random.PRNGKey(10)), a)

    def update(ls, b):
        return learner.update(jax.random.PRNGKey(11), ls, b, hyper.learner)[0]

    _, parts["update"] = _part(update, (carry.learner, sampled), a, donate=(0,), chain=0)
    ups = a.updates_per_step
    per_move = {k: v["ms"] for k, v in parts.items()}
    per_move["replay_sample"] *= ups
    per_move["update"] *= ups
    total = sum(per_move.values())
    return {
        "bench": "dqn_breakdown",
        "device": str(jax.devices()[0].device_kind),
        "jax": jax.__version__,
        "scene": a.scene,
        "obs": a.obs,
        "network": a.network,
        "n_envs": n_envs,
        "batch_size": batch,
        "updates_per_step": ups,
        "replay_size": tr.config.replay_size,
        "steps_per_chunk": a.steps_per_chunk,
        "chunk_compile_s": round(compile_s, 2),
        "compile_s": {k: v["compile_s"] for k, v in parts.items()},
        "ms_per_move": {k: round(v, 4) for k, v in per_move.items()},
        "ms_per_call": {k: round(v["ms"], 4) for k, v in parts.items()},
        "sum_parts_ms": round(total, 4),
        "iteration_ms": round(iteration_ms, 4),
        "sum_over_iteration": round(total / iteration_ms, 3),
        "env_steps_per_s": round(n_envs / iteration_ms * 1e3, 1),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scene", default="room8")
    p.add_argument("--obs", default="camera_lidar")
    p.add_argument("--network", default="nature_cnn")
    p.add_argument("--n-envs", type=int, nargs="+", default=None,
                   help="robot counts (default 256 1024 4096; --breakdown: 1024 4096 16384 "
                   "on a GPU, 4 16 on CPU)")  # fmt: skip
    p.add_argument("--batch-sizes", type=int, nargs="+", default=[256])
    p.add_argument("--updates-per-step", type=int, default=1)
    p.add_argument("--replay-per-env", type=int, default=200, help="replay slots per robot")
    p.add_argument("--steps-per-chunk", type=int, default=50)
    p.add_argument("--chunks", type=int, default=5, help="timed chunks per throughput point")
    p.add_argument("--n-episodes", type=int, default=20_000, help="epsilon schedule length")
    p.add_argument("--time-to-skill", action="store_true")
    p.add_argument("--breakdown", action="store_true", help="time each part of a move alone")
    p.add_argument("--repeats", type=int, default=7, help="timed rounds per --breakdown part")
    p.add_argument("--calls", type=int, default=5, help="calls per --breakdown round")
    p.add_argument("--target", type=float, default=0.95)
    p.add_argument("--learning-starts", type=int, default=20_000)
    p.add_argument("--eval-every", type=int, default=4, help="chunks between greedy tests")
    p.add_argument("--max-chunks", type=int, default=2000)
    p.add_argument("--budget-s", type=float, default=600.0)
    a = p.parse_args()
    if a.n_envs is None:
        gpu = jax.default_backend() != "cpu"
        a.n_envs = ([1024, 4096, 16384] if gpu else [4, 16]) if a.breakdown else [256, 1024, 4096]
    bench = time_to_skill if a.time_to_skill else breakdown if a.breakdown else throughput
    rows = []
    for n in a.n_envs:
        for b in a.batch_sizes:
            row = bench(a, n, b)
            rows.append(row)
            print(json.dumps({k: v for k, v in row.items() if k != "history"}), flush=True)
    best = max((r.get("env_steps_per_s", 0.0) for r in rows), default=0.0)
    summary = {"summary": True, "device": str(jax.devices()[0]), "jax": jax.__version__,
               "runs": len(rows), "best_env_steps_per_s": best}  # fmt: skip
    if a.breakdown:
        summary["breakdown"] = rows
    print(json.dumps(summary))


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    main()
