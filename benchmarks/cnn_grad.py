"""The Nature CNN's training step on XLA:CPU: in a loop, and over several runs; prints JSON.

Two CPU costs of the report's one-robot experiments (``dqn_room8_table1``: batch-32 updates of
the Nature CNN on 4x85x84 frames, one per move), each timed against its baseline in one run:

* ``conv``: one DQN update alone (``jit``) and 20 inside a ``lax.scan`` (as in a training
  chunk), with the convolutions differentiated by ``lax``'s own rule and by
  :func:`homing_jax.learners.networks.loop_safe_conv` (same numbers; canonical kernel
  gradient). XLA:CPU rewrites lax's kernel gradient to a fast form only outside loops.
* ``first_layer``: the same update in a scan with the first conv's unused input gradient
  computed (``loop_safe_conv``) and skipped (``data_conv``, the default), in one run.
* ``trainer``: ms per move of a whole training chunk of ``dqn_room8_table1`` (act, physics,
  camera + lidar, replay, update), one run, and ``--runs`` runs vmapped side by side or one
  after another (``lax.map``, the sweep's ``vmap_width = 1``).

    python benchmarks/cnn_grad.py                 # both parts
    python benchmarks/cnn_grad.py --part conv
    python benchmarks/cnn_grad.py --part first_layer --rounds 3
"""

from __future__ import annotations

import homing_jax

homing_jax.import_mjx_quietly()

import argparse
import json
import time

import jax

from homing_jax.engine.loop import as_arrays
from homing_jax.experiments.homing.presets import table1
from homing_jax.learners import networks
from homing_jax.learners import replay as rp

_LOOP_SAFE = networks.loop_safe_conv
_DATA = networks.data_conv


def _lax_conv(x, w, stride):
    dn = ("NHWC", "HWIO", "NHWC")
    return jax.lax.conv_general_dilated(x, w, (stride, stride), "VALID", dimension_numbers=dn)


def _use(conv) -> None:
    networks.loop_safe_conv = conv  # NatureCNN's Conv looks the function up when traced


def _timed(fn, *args, n: int = 1, repeats: int = 3) -> float:
    out = fn(*args)
    jax.block_until_ready(out)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best / n


def _trainer(steps: int, learning_starts: int = 40):
    tr, _ = table1(steps_per_chunk=steps, learning_starts=learning_starts, replay_size=10_000)
    return tr, as_arrays(tr.default_hyper())


def _update_times(updates: int) -> dict:
    tr, h = _trainer(20)
    c = jax.jit(tr.init)(jax.random.PRNGKey(0), h)
    chunk = jax.jit(tr.run_chunk)  # one compile: the replay fills over two chunks
    c, _ = chunk(c, h)
    c, _ = chunk(c, h)
    batch = rp.replay_sample(tr.replay_static, c.replay, jax.random.PRNGKey(1), 0.975)
    learner = tr.learner

    def one(ls, b):
        return learner.update(jax.random.PRNGKey(2), ls, b, h.learner)[0]

    def scanned(ls, b):
        def body(s, k):
            return learner.update(k, s, b, h.learner)[0], None

        return jax.lax.scan(body, ls, jax.random.split(jax.random.PRNGKey(3), updates))[0]

    return {
        "update_ms": round(_timed(jax.jit(one), c.learner, batch), 2),
        "update_in_scan_ms": round(_timed(jax.jit(scanned), c.learner, batch, n=updates), 2),
    }


def conv_part(updates: int = 20) -> dict:
    """One DQN update alone and inside a scan, with lax's and the loop-safe conv gradient."""
    out = {}
    for name, conv in (("lax", _lax_conv), ("loop_safe", _LOOP_SAFE)):
        _use(conv)
        out[name] = _update_times(updates)
    _use(_LOOP_SAFE)
    out["in_scan_speedup"] = round(
        out["lax"]["update_in_scan_ms"] / out["loop_safe"]["update_in_scan_ms"], 2
    )
    return out


def first_layer_part(updates: int = 20, rounds: int = 3) -> dict:
    """The update in a scan with the first layer's input gradient computed and skipped,
    interleaved over ``rounds`` (medians), with the ratio."""
    times = {"input_grad_computed": [], "input_grad_skipped": []}
    for _ in range(rounds):
        for name, conv in (("input_grad_computed", _LOOP_SAFE), ("input_grad_skipped", _DATA)):
            networks.data_conv = conv
            times[name].append(_update_times(updates)["update_in_scan_ms"])
    networks.data_conv = _DATA
    med = {k: sorted(v)[len(v) // 2] for k, v in times.items()}
    speedup = round(med["input_grad_computed"] / med["input_grad_skipped"], 3)
    return {"update_in_scan_ms": times, "median_ms": med, "speedup": speedup}


def _move_times(runs: int, steps: int) -> dict:
    tr, h = _trainer(steps)
    keys = jax.random.split(jax.random.PRNGKey(0), runs)

    def map_init(k, hh):
        return jax.lax.map(lambda kk: tr.init(kk, hh), k)

    def map_chunk(c, hh):
        return jax.lax.map(lambda cc: tr.run_chunk(cc, hh), c)

    modes = {
        "one_run": (jax.jit(tr.init), jax.jit(tr.run_chunk), keys[0], 1),
        f"{runs}_runs_vmap": (
            jax.jit(jax.vmap(tr.init, (0, None))),
            jax.jit(jax.vmap(tr.run_chunk, (0, None))),
            keys,
            runs,
        ),
        f"{runs}_runs_map": (jax.jit(map_init), jax.jit(map_chunk), keys, runs),
    }
    res = {}
    for mode, (init, chunk, k, n) in modes.items():
        c = init(k, h)
        for _ in range(3):  # past learning_starts: every move updates
            c, m = chunk(c, h)
        jax.block_until_ready(m)
        t0 = time.perf_counter()
        c, m = chunk(c, h)
        jax.block_until_ready(m)
        ms = 1e3 * (time.perf_counter() - t0) / steps
        res[mode] = {"ms_per_move": round(ms, 1), "ms_per_run_move": round(ms / n, 1)}
    return res


def trainer_part(runs: int, steps: int = 20) -> dict:
    """ms per move of a training chunk: one run, ``runs`` vmapped, ``runs`` one by one."""
    out = {}
    for name, conv in (("lax", _lax_conv), ("loop_safe", _LOOP_SAFE)):
        _use(conv)
        out[name] = _move_times(runs, steps)
    _use(_LOOP_SAFE)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--part", choices=("conv", "first_layer", "trainer", "all"), default="all")
    p.add_argument("--runs", type=int, default=4)
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds of first_layer")
    a = p.parse_args()
    res = {"bench": "cnn_grad", "device": str(jax.devices()[0].device_kind), "jax": jax.__version__}
    if a.part in ("conv", "all"):
        res["conv"] = conv_part()
        print(json.dumps({"part": "conv", **res["conv"]}), flush=True)
    if a.part in ("first_layer", "all"):
        res["first_layer"] = first_layer_part(rounds=a.rounds)
        print(json.dumps({"part": "first_layer", **res["first_layer"]}), flush=True)
    if a.part in ("trainer", "all"):
        res["trainer"] = trainer_part(a.runs)
        print(json.dumps({"part": "trainer", **res["trainer"]}), flush=True)
    print(json.dumps(res))


if __name__ == "__main__":
    main()
