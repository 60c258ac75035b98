"""Sweep checkpoints of a DQN homing run: bytes, seconds, and the launcher's overhead (JSON).

Prints two JSON lines (the first survives a timeout of the second part). Two measurements on
one ``dqn_fast``-like config (preset ``dqn_fast``, sizes from the
arguments), in one process, on the launcher's own compiled programs:

* ``per_checkpoint``: the launcher's checkpoint unit (``launch/carry_store.py::save_unit``:
  carry to the host, learner file, batch checkpoint) written ``--repeats`` times at the
  library's default cadence -- the core carry *without* its replay buffer -- and with the
  replay (what ``replay_checkpoint_every`` adds when due): median seconds and the bytes
  written, next to the in-memory bytes of core and replay;
* ``launcher``: :func:`homing_jax.launch.sweep.run_sweep` with the library's default
  checkpoint cadence (every chunk, no replay) against a ``baseline`` loop that dispatches the
  same compiled chunk program ``n_chunks`` times and blocks once at the end (what a bare
  jitted loop costs, not one that waits on every chunk). Steady time is the chunks after the
  first (the launcher's per-chunk periods of ``timing.json``, which include the checkpoints
  written between chunks; the baseline's chunks after a warm-up chunk). The two sides take
  turns ``--rounds`` times (launcher, baseline, baseline, launcher, ...) so that load from
  other processes falls on both; ``overhead_pct`` compares their summed steady times.
  ``checkpoint_pct_of_chunk`` is one default checkpoint against one baseline chunk (the
  issue's target: at most 5 % at GPU size); ``run_dir_bytes`` the launcher's disk use.

    python benchmarks/checkpoint.py                      # GPU: room8, 1024 robots, replay 1M
    python benchmarks/checkpoint.py --n-envs 4 --replay-size 2000 --steps-per-chunk 8 \\
        --n-chunks 6 --obs lidar --network mlp           # CPU, small
"""

from __future__ import annotations

import homing_jax

homing_jax.import_mjx_quietly()  # mujoco.mjx prints import notes: keep the JSON on stdout clean

import argparse
import json
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from homing_jax.io.run_store import RunStore
from homing_jax.launch import carry_store, programs, sweep


def _spec(a) -> dict:
    ov = {"n_envs": a.n_envs, "steps_per_chunk": a.steps_per_chunk, "n_chunks": a.n_chunks,
          "obs": a.obs, "network": a.network, "batch_size": a.batch_size,
          "updates_per_step": a.updates_per_step, "learning_starts": a.learning_starts}  # fmt: skip
    if a.obs != "camera_lidar":
        ov["stack"] = 1
    if a.replay_size is not None:
        ov["replay_size"] = a.replay_size
    # checkpoint_every / replay_checkpoint_every left out: the library's defaults
    return {"name": "ckpt_bench", "preset": "dqn_fast", "seeds": a.seeds, "overrides": ov}


def _nbytes(tree) -> int:
    return int(sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(tree)))


def _dir_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())


def _setup(spec: dict):
    groups, records = sweep.plan(sweep.parse_spec(spec))
    g = groups[0]
    devices = jax.devices()
    sharding = NamedSharding(Mesh(np.array(devices), ("runs",)), PartitionSpec("runs"))
    batches, size = sweep._batches(g, spec["seeds"], None, len(devices))
    keys, hyper = sweep._batch_inputs(g, batches[0], size, 0, sharding)
    init, chunk = programs._programs(g.trainer, sharding)  # the launcher's (cached) programs
    return g, records, batches[0], keys, hyper, init, chunk


def per_checkpoint(spec: dict, repeats: int, replay_repeats: int) -> dict:
    """Seconds and bytes of one checkpoint unit without and with the replay."""
    g, records, runs, keys, hyper, init, chunk = _setup(spec)
    t0 = time.perf_counter()
    carry = init(keys, hyper)
    carry, m = chunk(carry, hyper)  # the replay holds a chunk's frames (bytes do not depend)
    jax.block_until_ready((carry, m))
    compile_s = time.perf_counter() - t0
    metrics = {k: np.asarray(v) for k, v in jax.device_get(m).items()}
    core, bulk = carry_store.split_carry(carry)
    out = {"compile_plus_first_chunk_s": round(compile_s, 3), "core_nbytes": _nbytes(core),
           "replay_nbytes": _nbytes(bulk) if bulk is not None else 0}  # fmt: skip
    for name, with_bulk, n in (("core", False, repeats), ("with_replay", True, replay_repeats)):
        times, written = [], []
        for i in range(n):
            with tempfile.TemporaryDirectory() as tmp:
                store = RunStore(Path(tmp) / "run")
                store.begin(sweep.parse_spec(spec).to_dict(), records, spec["seeds"], False)
                base = _dir_bytes(store.root)
                t0 = time.perf_counter()
                carry_store.save_unit(store, g, 0, i + 1, carry, metrics, runs, with_bulk)
                times.append(time.perf_counter() - t0)
                written.append(_dir_bytes(store.root) - base)
        out[f"{name}_s"] = round(float(np.median(times)), 4)
        out[f"{name}_s_all"] = [round(t, 4) for t in times]
        out[f"{name}_bytes"] = int(written[-1])
    return out


def baseline(spec: dict) -> float:
    """Steady seconds of chunks 2..n dispatched back to back, one block at the end."""
    g, _, _, keys, hyper, init, chunk = _setup(spec)
    carry = init(keys, hyper)
    carry, m = chunk(carry, hyper)  # warm-up (compiled already by the launcher's first use)
    jax.block_until_ready((carry, m))
    t0 = time.perf_counter()
    ms = []
    for _ in range(g.trainer.n_chunks - 1):
        carry, m = chunk(carry, hyper)
        ms.append(m)
    jax.device_get(ms)  # the metrics reach the host, as in the launcher
    jax.block_until_ready(carry)
    return time.perf_counter() - t0


def launcher(spec: dict) -> dict:
    """One quiet sweep at the default cadence: steady seconds, phases, disk use."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = sweep.run_sweep(spec, Path(tmp) / "run", quiet=True)
        total_s = time.perf_counter() - t0
        doc = json.loads((res.run_dir / "timing.json").read_text())
        learner = list((res.run_dir / "learner").glob("*.msgpack"))
        disk = {"run_dir_bytes": _dir_bytes(res.run_dir),
                "ckpt_dir_bytes": _dir_bytes(res.run_dir / "ckpt"),
                "learner_files": len(learner),
                "learner_dir_bytes": sum(p.stat().st_size for p in learner)}  # fmt: skip
    chunks = doc["chunks"]
    return {"total_s": total_s, "steady_s": sum(c["seconds"] for c in chunks[1:]),
            "first_chunk_s": chunks[0]["seconds"], "phases": doc.get("phases", {}),
            "n_checkpoints": len(chunks), **disk}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n-envs", type=int, default=1024)
    p.add_argument("--replay-size", type=int, default=None, help="default: dqn_fast's (1M)")
    p.add_argument("--steps-per-chunk", type=int, default=50)
    p.add_argument("--n-chunks", type=int, default=8, help="chunks per launcher round (>= 2)")
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--updates-per-step", type=int, default=2)
    p.add_argument("--learning-starts", type=int, default=20_000)
    p.add_argument("--obs", default="camera_lidar")
    p.add_argument("--network", default="nature_cnn")
    p.add_argument("--seeds", type=int, default=1, help="runs in the batch")
    p.add_argument("--repeats", type=int, default=3, help="default checkpoints timed")
    p.add_argument("--replay-repeats", type=int, default=None, help="with replay (def. --repeats)")
    p.add_argument("--rounds", type=int, default=2, help="launcher/baseline turns")
    a = p.parse_args()
    if a.n_chunks < 2:
        p.error("--n-chunks must be >= 2 (the first chunk compiles)")
    spec = _spec(a)
    jax.block_until_ready(jnp.zeros(8) + 1.0)  # backend start-up is paid by neither side
    import matplotlib.font_manager  # noqa: F401  (its first import: not the launcher's cost)

    ck = per_checkpoint(spec, a.repeats, a.replay_repeats or a.repeats)
    dev = jax.devices()[0]
    device = f"{dev.platform}:{dev.device_kind}"
    print(json.dumps({"benchmark": "checkpoint_unit", "device": device, **ck}), flush=True)
    lau, base = [], []
    for r in range(a.rounds):
        if r % 2:
            base.append(baseline(spec))
        lau.append(launcher(spec))
        if r % 2 == 0:
            base.append(baseline(spec))
    steady_l, steady_b = sum(x["steady_s"] for x in lau), sum(base)
    n_steady = a.rounds * (a.n_chunks - 1)
    chunk_b = steady_b / n_steady
    first = lau[0]
    ckpt_s = first["phases"].get("checkpoint_s", float("nan")) / first["n_checkpoints"]
    print(json.dumps({
        "benchmark": "checkpoint", "device": device,
        "jax": jax.__version__, "preset": "dqn_fast", "overrides": spec["overrides"],
        "runs": a.seeds, "chunks": a.n_chunks, "rounds": a.rounds,
        "checkpoint_every": sweep.parse_spec(spec).checkpoint_every,
        "replay_checkpoint_every": sweep.parse_spec(spec).replay_checkpoint_every,
        "per_checkpoint": ck,
        "launcher_steady_chunk_s": round(steady_l / n_steady, 5),
        "baseline_steady_chunk_s": round(chunk_b, 5),
        "overhead_pct": round(100 * (steady_l / steady_b - 1), 2),
        "overhead_pct_per_round": [round(100 * (x["steady_s"] / b - 1), 2)
                                   for x, b in zip(lau, base, strict=True)],
        "launcher_checkpoint_s": round(ckpt_s, 4),
        "checkpoint_pct_of_chunk": round(100 * ckpt_s / chunk_b, 2),
        "launcher_total_s": round(first["total_s"], 3),
        "launcher_first_chunk_s": round(first["first_chunk_s"], 3),
        "launcher_phases_s": {k: round(v, 3) for k, v in first["phases"].items()},
        "disk": {k: first[k] for k in ("run_dir_bytes", "ckpt_dir_bytes", "learner_files",
                                       "learner_dir_bytes")},
    }))  # fmt: skip


if __name__ == "__main__":
    main()
