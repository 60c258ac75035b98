"""Where a DQN training move goes: each part as its own scanned program against the whole chunk.

The report's Table 1 setting (preset ``dqn_room8_table1``: room8, camera + lidar 4x85x84 uint8
frames, Nature CNN, batch 32, one update per move) at ``--n-envs`` robots (1 by default on
CPU, 1,024 / 4,096 / 16,384 on a GPU). Every part below is one jitted program that runs it
``--steps`` times in a ``lax.scan`` (as the trainer's chunk does), compiled ahead of time,
warmed up, then timed with ``block_until_ready``; the parts are timed in interleaved rounds
(one call of each part per round), and the median over ``--repeats`` rounds is reported in ms
per move and in % of the measured chunk:

* ``physics``: the task's ``move`` (the drive's physics substeps), all robots;
* ``camera``: the grey 84x84 uint8 image and its target mask (``render_grey_u8``);
* ``lidar``: the 84-beam scan;
* ``env_other``: the rest of ``task.step`` (reset spawn + kinematics, judge, autoreset
  selection), measured as the whole vmapped ``task.step`` minus the three parts above;
* ``acting``: the epsilon-greedy forward on the stacked frames (``learner.act``);
* ``target_forward``: the bootstrapped targets of a batch (the target network's forward);
* ``update``: the rest of ``learner.update`` (online forward, backward, Adam, target copy),
  measured as the whole update minus ``target_forward``;
* ``replay_add`` / ``replay_sample``: one ring write of all robots / one batch gathered;
* ``bookkeeping``: the trainer's own per-move work (keys, frame stacks, the epsilon schedule,
  the step metrics and totals).

``chunk`` is the trainer's whole ``run_chunk`` of the same length with learning on (replay
past ``learning_starts``); ``chunk_not_learning`` the same before ``learning_starts`` (the
update's ``lax.cond`` skips sampling and the update); ``learn_replay`` the trainer's own
sampling + update step (its ``lax.cond``), a check of ``replay_sample + target_forward +
update``. ``sum_over_chunk`` checks the parts against the whole. Prints one JSON object
(device, versions, git commit, command)::

    python benchmarks/move_breakdown.py                                    # one robot, CPU
    python benchmarks/move_breakdown.py --n-envs 1024 4096 16384 --steps 10 --repeats 5  # GPU
    homing-jax bench move_breakdown --n-envs 1 4

``--set key=value`` passes preset overrides (flat keys of ``experiments/homing/build.py::ALIASES``,
e.g. ``--set batch_size=64``); ``--ab key=value`` adds chunk timings of that override beside the
default, interleaved in the same rounds (same process, same machine), with their ratio.
"""

from __future__ import annotations

import homing_jax

homing_jax.import_mjx_quietly()  # keep stdout for the JSON

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from homing_jax.engine import metrics as tm
from homing_jax.engine import updates
from homing_jax.engine.loop import as_arrays
from homing_jax.experiments.homing.presets import table1
from homing_jax.learners import dqn as dqn_mod
from homing_jax.learners import replay as rp
from homing_jax.learners.framestack import framestack_push
from homing_jax.sensors.camera import render_grey_u8
from homing_jax.sensors.lidar import scan as lidar_scan

PARTS = (
    "physics",
    "camera",
    "lidar",
    "env_other",
    "acting",
    "target_forward",
    "update",
    "replay_add",
    "replay_sample",
    "bookkeeping",
)


def _versions() -> dict:
    import flax
    import jaxlib
    import mujoco
    import optax

    return {
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        "mujoco": mujoco.__version__,
        "flax": flax.__version__,
        "optax": optax.__version__,
        "python": platform.python_version(),
    }


def _git() -> dict:
    root = Path(__file__).resolve().parent.parent

    def git(*args):
        try:
            return subprocess.run(
                ["git", *args], cwd=root, capture_output=True, text=True, timeout=10
            ).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    dirty = [x for x in git("status", "--porcelain", "-uno").splitlines() if x]
    return {"commit": git("rev-parse", "HEAD"), "dirty_files": len(dirty)}


def _device() -> dict:
    d = jax.devices()[0]
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {
        "platform": d.platform,
        "device_kind": d.device_kind,
        "n_devices": jax.device_count(),
        "cpu_cores": cores,
        "machine": platform.machine(),
    }


def _overrides(pairs: list[str]) -> dict:
    out = {}
    for p in pairs:
        k, _, v = p.partition("=")
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def _trainer(n_envs: int, steps: int, learning_starts: int, over: dict):
    kw = dict(over)
    replay = max(10_000, 16 * n_envs)  # the report's 1e4, at least 16 moves of every robot
    tr, hyper = table1(
        n_envs=n_envs,
        steps_per_chunk=steps,
        learning_starts=learning_starts,
        replay_size=replay,
        n_chunks=1_000_000,
        n_episodes=10**9,
        **kw,
    )
    h = tr.default_hyper()
    h = h.replace(
        learner=h.learner.replace(gamma=hyper["learner.gamma"]),
        exploration=h.exploration.replace(
            eps_start=hyper["exploration.eps_start"], eps_end=hyper["exploration.eps_end"]
        ),
    )
    return tr, as_arrays(h)


def _scanned(body, steps: int):
    """``f(carry, keys) -> carry`` running ``body`` ``steps`` times in a ``lax.scan``."""

    def f(carry, keys):
        return jax.lax.scan(lambda c, k: (body(c, k), None), carry, keys, length=steps)[0]

    return f


def _fold(acc, *outs):
    """A scalar that depends on every output (nothing is dead code), added to ``acc``."""
    s = acc
    for x in jax.tree.leaves(outs):
        s = s + jnp.sum(x.astype(jnp.float32)) * 1e-30
    return s


def _nudge(data, acc):
    """``data`` with its sensor sites moved by ``acc`` (~0): each iteration's render depends
    on the previous one, so XLA cannot hoist it out of the loop (no copy of big carries)."""
    return data.replace(site_xpos=data.site_xpos + acc * 1e-30)


class _Chunk:
    """The trainer's chunk program and its carry, advanced by every call."""

    def __init__(self, tr, hyper, warm_chunks: int):
        self.tr, self.hyper = tr, hyper
        t0 = time.perf_counter()
        init = jax.jit(tr.init).lower(jax.random.PRNGKey(0), hyper).compile()
        self.carry = init(jax.random.PRNGKey(0), hyper)
        self.init_compile_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        self.fn = jax.jit(tr.run_chunk, donate_argnums=0).lower(self.carry, hyper).compile()
        self.compile_s = time.perf_counter() - t0
        for _ in range(warm_chunks):
            self()

    def __call__(self):
        self.carry, m = self.fn(self.carry, self.hyper)
        jax.block_until_ready(m)
        return m


def _programs(tr, hyper, carry, steps: int) -> dict:
    """name -> (program, args, chained argument or None): every part as a scanned program."""
    task, learner, rs, st = tr.task, tr.learner, tr.replay_static, tr.static
    model, n, obs = tr.model, st.n_envs, task.observer
    keys = jax.random.split(jax.random.PRNGKey(7), steps)
    action = jax.random.randint(jax.random.PRNGKey(8), (n,), 0, task.num_actions)
    es = carry.env_state
    vmove = jax.vmap(task.move, (0, None, 0, 0, None))

    def physics(data, k):
        return vmove(jax.random.split(k, n), model, data, action, hyper.task)[0]

    def camera(c, k):
        data, acc = c
        img = jax.vmap(render_grey_u8, (None, None, 0, None))(
            obs.camera, model, _nudge(data, acc), obs.static.mark_target
        )
        return data, _fold(acc, img)

    def lidar(c, k):
        data, acc = c
        ranges = jax.vmap(lidar_scan, (None, None, 0))(obs.lidar, model, _nudge(data, acc))
        return data, _fold(acc, ranges)

    vstep = jax.vmap(task.step, (0, 0, 0, None, None))

    def env_step(state, k):
        return vstep(jax.random.split(k, n), state, action, hyper.task, model)[0]

    def acting(stack, k):
        a = learner.act(k, carry.learner, stack, hyper.learner, carry.explore.epsilon)
        return stack.at[(0,) * stack.ndim].set(a[0].astype(stack.dtype))  # the next depends

    batch = rp.replay_sample(rs, carry.replay, jax.random.PRNGKey(10), hyper.learner.gamma)
    ls0 = carry.learner

    def target_forward(b, k):
        t = dqn_mod.compute_targets(
            learner.static, ls0.params, ls0.target_params, b, hyper.learner.gamma
        )
        flag = (t[0] > 1e30).astype(b.next_obs.dtype)  # 0, but the next call depends on it
        return b.replace(next_obs=b.next_obs.at[(0,) * b.next_obs.ndim].set(flag))

    def update(c, k):
        ls, b = c
        return learner.update(k, ls, b, hyper.learner)[0], b

    zeros = jnp.zeros((n,), bool)
    reward = jnp.zeros((n,), jnp.float32)

    def replay_add(replay, k):
        return rp.replay_add(rs, replay, carry.frame, action, reward, zeros, zeros, autoreset=zeros)

    def replay_sample(c, k):
        replay, acc = c
        return replay, _fold(acc, rp.replay_sample(rs, replay, k, hyper.learner.gamma))

    _, ts = vstep(jax.random.split(jax.random.PRNGKey(12), n), es, action, hyper.task, model)
    _, lm_shapes = jax.eval_shape(learner.update, jax.random.PRNGKey(0), ls0, batch, hyper.learner)
    lm0 = {
        k: jnp.zeros((st.updates_per_step,), jnp.float32)
        for k, v in lm_shapes.items()
        if v.ndim == 0 and k != "lr"
    }  # as updates.scalars
    success = tr._success

    def bookkeeping(c, k):
        # what _env_iteration does besides acting, the env step, the replay and the learner
        cr, tsx = c
        key, *_ = jax.random.split(cr.key, 4)
        done = tsx.terminated | tsx.truncated
        moved = ~tsx.first | done
        stack = framestack_push(cr.obs, tsx.obs, tsx.first)
        explore, counted = tm.schedule_step(st.exploration, hyper.exploration, cr, tsx, success)
        lm = {**lm0, "_applied": jnp.ones((st.updates_per_step,), jnp.float32)}
        succ = tm._metric(tsx, success) * done
        totals = cr.totals + jnp.stack([jnp.float32(n), jnp.sum(done), jnp.sum(succ), 1.0])
        m = tm.step_metrics(tsx, done, moved, jnp.mean(cr.explore.epsilon), lm, success)
        cr = cr.replace(
            key=key,
            obs=stack,
            explore=explore,
            counted=counted,
            totals=totals,
            iteration=cr.iteration + 1,
            frame=tsx.obs,
        )
        return cr.replace(totals=cr.totals.at[0].add(_fold(0.0, m))), tsx

    def learn_replay(c, k):  # the trainer's own: lax.cond(active) around sample + update
        ls, replay = c
        gamma = hyper.learner.gamma
        args = (tr.learner, tr.static, tr.replay_static, replay, ls, hyper.learner, gamma, k)
        return updates.learn_replay(*args, jnp.bool_(True))[0], replay

    book_carry = carry.replace(replay=None, learner=None, env_state=None)
    acc = jnp.float32(0.0)
    return {
        "physics": (physics, (es.data, keys), 0),
        "camera": (camera, ((es.data, acc), keys), None),
        "lidar": (lidar, ((es.data, acc), keys), None),
        "env_step": (env_step, (es, keys), 0),
        "acting": (acting, (carry.obs, keys), 0),
        "target_forward": (target_forward, (batch, keys), 0),
        "update_whole": (update, ((ls0, batch), keys), 0),
        "replay_add": (replay_add, (carry.replay, keys), 0),
        "replay_sample": (replay_sample, ((carry.replay, acc), keys), None),
        "bookkeeping": (bookkeeping, ((book_carry, ts), keys), 0),
        "learn_replay": (learn_replay, ((ls0, carry.replay), keys), 0),
    }


def breakdown(a, n_envs: int) -> dict:
    over = _overrides(a.set)
    tr, hyper = _trainer(n_envs, a.steps, 0, over)
    warm = max(2, -(-(2 * tr.static.batch_size) // (a.steps * n_envs)) + 1)
    chunk = _Chunk(tr, hyper, warm)  # learning on from here (replay past one batch)
    tr_off, hyper_off = _trainer(n_envs, a.steps, 10**9, over)
    chunk_off = _Chunk(tr_off, hyper_off, 1)
    ab = {}
    for spec in a.ab:
        tr_b, hyper_b = _trainer(n_envs, a.steps, 0, {**over, **_overrides([spec])})
        ab[spec] = _Chunk(tr_b, hyper_b, warm)
    progs, compile_s = {}, {}
    carry = jax.tree.map(jnp.copy, chunk.carry)  # the chunk donates its own
    for name, (fn, args, chain) in _programs(tr, hyper, carry, a.steps).items():
        args = jax.tree.map(jnp.copy, args)  # a donated argument is each program's own
        t0 = time.perf_counter()
        donate = () if chain is None else (chain,)
        compiled = (
            jax.jit(lambda c, k, f=fn: _scanned(f, a.steps)(c, k), donate_argnums=donate)
            .lower(*args)
            .compile()
        )
        compile_s[name] = round(time.perf_counter() - t0, 3)
        args = list(args)
        out = compiled(*args)  # warm-up
        jax.block_until_ready(out)
        if chain is not None:
            args[chain] = out
        progs[name] = [compiled, args, chain]
    before = float(chunk.carry.totals[3])
    times = {k: [] for k in [*progs, "chunk", "chunk_not_learning", *ab]}
    for _ in range(a.repeats):
        for name, p in progs.items():
            compiled, args, chain = p
            t0 = time.perf_counter()
            out = compiled(*args)
            jax.block_until_ready(out)
            times[name].append(time.perf_counter() - t0)
            if chain is not None:
                args[chain] = out
        for name, c in [("chunk", chunk), ("chunk_not_learning", chunk_off), *ab.items()]:
            t0 = time.perf_counter()
            c()
            times[name].append(time.perf_counter() - t0)
    updates_per_move = (float(chunk.carry.totals[3]) - before) / (a.repeats * a.steps)
    ms = {k: 1e3 * float(np.median(v)) / a.steps for k, v in times.items()}
    ups = tr.static.updates_per_step
    per = {
        "physics": ms["physics"],
        "camera": ms["camera"],
        "lidar": ms["lidar"],
        "env_other": ms["env_step"] - ms["physics"] - ms["camera"] - ms["lidar"],
        "acting": ms["acting"],
        "target_forward": ups * ms["target_forward"],
        "update": ups * (ms["update_whole"] - ms["target_forward"]),
        "replay_add": ms["replay_add"],
        "replay_sample": ups * ms["replay_sample"],
        "bookkeeping": ms["bookkeeping"],
    }
    total = sum(per.values())
    row = {
        "n_envs": n_envs,
        "batch_size": tr.static.batch_size,
        "updates_per_step": ups,
        "replay_size": tr.static.replay_size,
        "physics_substeps": tr.task.static.drive.substeps,
        "overrides": over,
        "steps_per_chunk": a.steps,
        "repeats": a.repeats,
        "updates_per_move_in_timed_chunks": round(updates_per_move, 3),
        "ms_per_move": {k: round(v, 3) for k, v in per.items()},
        "pct_of_chunk": {k: round(100 * v / ms["chunk"], 1) for k, v in per.items()},
        "measured_ms_per_move": {k: round(v, 3) for k, v in ms.items()},
        "sum_parts_ms": round(total, 3),
        "chunk_ms": round(ms["chunk"], 3),
        "chunk_not_learning_ms": round(ms["chunk_not_learning"], 3),
        "sum_over_chunk": round(total / ms["chunk"], 3),
        "env_steps_per_s": round(n_envs / ms["chunk"] * 1e3, 1),
        "compile_s": {
            "chunk": round(chunk.compile_s, 2),
            "init": round(chunk.init_compile_s, 2),
            **compile_s,
        },
        "all_ms_per_move": {k: [round(1e3 * x / a.steps, 3) for x in v] for k, v in times.items()},
    }
    if ab:
        row["ab"] = {
            k: {"chunk_ms": round(ms[k], 3), "ratio_to_default": round(ms[k] / ms["chunk"], 3)}
            for k in ab
        }
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument(
        "--n-envs",
        type=int,
        nargs="+",
        default=None,
        help="robot counts (default: 1 on CPU, 1024 4096 16384 on a GPU)",
    )
    p.add_argument(
        "--steps",
        type=int,
        default=None,
        help="moves per scanned program and per chunk (default 20 CPU, 10 GPU)",
    )
    p.add_argument("--repeats", type=int, default=5, help="interleaved timed rounds")
    p.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="preset overrides of dqn_room8_table1 (its flat keys, e.g. n_envs)",
    )
    p.add_argument(
        "--ab",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="chunk variants timed beside the default in the same rounds",
    )
    a = p.parse_args()
    gpu = jax.default_backend() != "cpu"
    a.n_envs = a.n_envs or ([1024, 4096, 16384] if gpu else [1])
    a.steps = a.steps or (10 if gpu else 20)
    t0 = time.perf_counter()
    rows = []
    for n in a.n_envs:
        print(f"move_breakdown: {n} robots ...", file=sys.stderr, flush=True)
        rows.append(breakdown(a, n))
    out = {
        "bench": "move_breakdown",
        "preset": "dqn_room8_table1",
        "parts": list(PARTS),
        "device": _device(),
        "versions": _versions(),
        "git": _git(),
        "command": " ".join(["python", "benchmarks/move_breakdown.py", *sys.argv[1:]]),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "wall_s": None,
        "rows": rows,
    }
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
