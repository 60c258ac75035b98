"""Trace / compile / run time of vmapped loops, their flags tied or not (``sim/carry.py``); JSON.

Under ``jax.vmap``, ``lax.scan`` batches its body once per step of the carry's fixed point, and a
carry leaf that enters unbatched (a flag or counter the loop starts at a constant, a field of a
freshly reset ``mjx.Data`` that no robot's key reached yet) costs another pass over the whole
body (an MJX step: thousands of equations). ``batched_like`` ties the flags and counters the
code's loops create (the drive loop's collision flag, the greedy test's episode flags) to a
batched value. This script measures, in one process and alternating, each program with the
ties on (the code as it is) and off (``batched_like`` patched to the identity where it is used):
``batch_passes`` (calls of JAX's ``batch_jaxpr``), ``trace_s`` (trace + lower), ``compile_s``
and ``run_s`` (the fastest of 3 calls: a tie must cost no run time).

Programs: ``homing_scan`` (``--robots`` robots, a 7-move scan of homing steps from a reset),
``dqn_init_chunk`` (init + one 32-move chunk of a small DQN homing trainer, vmapped over 2 runs:
the one-program pattern of purejaxrl-style loops), ``homing_eval`` (the greedy test of 16 robots
vmapped over 2 runs, as ``launch.sweep`` evaluates). The facing move's one loop (turn, then
settle, in one ``drive`` call) is measured against its earlier two loops.

    python benchmarks/scan_batching.py [--repeats 2] [--robots 4] [--programs NAME ...]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from jax._src.interpreters import batching  # noqa: E402

import homing_jax.sim.robot as robot_mod  # noqa: E402
import homing_jax.tasks.homing_eval as eval_mod  # noqa: E402
from homing_jax.sim.carry import batched_like  # noqa: E402

USERS = (robot_mod, eval_mod)
N_ROBOTS = 4  # robots of homing_scan (--robots)
PASSES = [0]
_batch_jaxpr = batching.batch_jaxpr


def _counting(*args, **kwargs):
    PASSES[0] += 1
    return _batch_jaxpr(*args, **kwargs)


def _ties(on: bool) -> None:
    for mod in USERS:
        mod.batched_like = batched_like if on else (lambda tree, ref: tree)


def homing_scan():
    from homing_jax.tasks.homing import make_homing

    env = make_homing("room8", obs="state", reward="simple")
    hyper, model = env.default_hyper(), env.scene.mjx_model

    def run(key):
        state, _ = env.reset(key, hyper, model)

        def body(st, k):
            return env.step(k, st, jnp.int32(2), hyper, model)[0], None

        return jax.lax.scan(body, state, jax.random.split(key, 7))[0]

    return jax.vmap(run), (jax.random.split(jax.random.key(0), N_ROBOTS),)


def dqn_init_chunk():
    from homing_jax.engine.loop import as_arrays
    from homing_jax.experiments.homing.build import build_dqn_homing

    tr = build_dqn_homing(obs="state", network="mlp", n_envs=2, steps_per_chunk=32, n_chunks=1,
                          learning_starts=4, batch_size=4, replay_size=64)  # fmt: skip
    hyper = as_arrays(tr.default_hyper())
    hypers = jax.tree.map(lambda x: jnp.stack([x, x]), hyper)

    def first_chunk(key, h):
        return tr.run_chunk(tr.init(key, h), h)[1]

    return jax.vmap(first_chunk), (jax.random.split(jax.random.PRNGKey(0), 2), hypers)


def homing_eval():
    from homing_jax.tasks.homing import make_homing
    from homing_jax.tasks.homing_eval import greedy_episodes
    from homing_jax.types import EvalPolicy

    env = make_homing("room8", obs="state", reward="simple", max_steps=20)
    run = greedy_episodes(env, 16)
    policy = EvalPolicy(init=lambda obs: obs, act=lambda p, obs, first: (jnp.zeros(16, int), p))
    hyper, model = env.default_hyper(), env.scene.mjx_model
    keys = jax.random.split(jax.random.key(1), 2)
    return jax.vmap(lambda k: run(k, policy, hyper, model)), (keys,)


def facing_move(loops: int):
    from homing_jax.sim.robot import DriveHyper, DriveStatic, drive
    from homing_jax.tasks import facing as F

    task = F.make_facing(F.calibration("paper_rule").scene)
    hyper, model = F.task_hyper("paper_rule"), task.scene.mjx_model

    def two_loops(key, data, action):  # the facing move before it was one loop
        v, w = task.command(action, hyper)
        st = task.static
        data, hit = drive(key, model, data, v, w, task.info, st.drive, hyper.drive)
        settle = DriveStatic(substeps=st.settle_substeps)
        data, hit2 = drive(key, model, data, 0.0, 0.0, task.info, settle, DriveHyper())
        return data, hit | hit2

    def one_loop(key, data, action):
        return task.move(key, model, data, action, hyper)

    datas = jax.vmap(lambda y: F.posed_data(task, model, y))(jnp.linspace(-3.0, 3.0, 4))
    args = (jax.random.split(jax.random.PRNGKey(2), 4), datas, jnp.arange(4))
    return jax.vmap(one_loop if loops == 1 else two_loops), args


def measure(make) -> dict:
    jax.clear_caches()
    fn, args = make()
    PASSES[0] = 0
    t0 = time.perf_counter()
    lowered = jax.jit(fn).trace(*args).lower()
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    runs = []
    for _ in range(3):  # the program's own run time: a tied leaf that never flips costs work
        t = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        runs.append(time.perf_counter() - t)
    return {"batch_passes": PASSES[0], "trace_s": round(t1 - t0, 2),
            "compile_s": round(t2 - t1, 2), "run_s": round(min(runs), 4)}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--robots", type=int, default=4, help="robots of homing_scan")
    p.add_argument("--programs", nargs="*", default=None, help="a subset (default: all)")
    args = p.parse_args()
    global N_ROBOTS
    N_ROBOTS = args.robots
    batching.batch_jaxpr = _counting
    import jax._src.lax.control_flow.loops as loops

    loops.batching.batch_jaxpr = _counting
    rows = []
    programs = {"homing_scan": homing_scan, "dqn_init_chunk": dqn_init_chunk,
                "homing_eval": homing_eval}  # fmt: skip
    chosen = args.programs or [*programs, "facing_move"]
    for rep in range(args.repeats):
        for name, make in programs.items():
            if name not in chosen:
                continue
            for on in (True, False) if rep % 2 == 0 else (False, True):
                _ties(on)
                rows.append({"program": name, "ties": on, "repeat": rep, **measure(make)})
                print(json.dumps(rows[-1]), flush=True)
        _ties(True)
        for loops_n in () if "facing_move" not in chosen else (1, 2) if rep % 2 == 0 else (2, 1):
            r = measure(lambda n=loops_n: facing_move(n))
            rows.append({"program": "facing_move", "loops": loops_n, "repeat": rep, **r})
            print(json.dumps(rows[-1]), flush=True)
    device = f"cpu ({os.cpu_count()} cores, {platform.machine()})"
    out = {"device": device, "jax": jax.__version__, "rows": rows}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
