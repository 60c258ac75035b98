"""Batched evaluation on a small CPU: LAPACK batch sizes read off the jaxpr, and a DQN eval.

MJX's batched Cholesky factorisations hang XLA:CPU's thread pool when a call's batch is big
enough for jaxlib to parallelise them (``launch/lapack_batch.py``); ``evaluate_sweep`` keeps
every call below that size. The subprocess test runs ``homing-jax sweep`` and ``eval`` under the
CLI's own XLA settings (one host device, as many pool threads as cores: 2 here), not the
suite's four fake devices; it fails when the child's CPU time stops advancing for two minutes
(the hang sat at 0 % CPU), however slow a loaded machine makes it. The hang is a race (both
pool threads must enter a parallel LAPACK kernel at once): the 36-run eval hung every time
tried, while one call of this test's 4 runs (1200 robots) finished once when tried; the test
therefore checks that the calls are split (3 runs each, below the limit) and finish, and the
guarantee rests on jaxlib's serial path below the limit, which the jaxpr tests pin down.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import jax
import jax.numpy as jnp

from homing_jax.launch import lapack_batch


def _per_run(m, b):  # 100 robots of one run: an 8 x 8 factorisation and solve each
    c = jax.scipy.linalg.cho_factor(m)
    return jax.scipy.linalg.cho_solve(c, b)


def test_lapack_calls_read_from_the_jaxpr():
    fn = jax.vmap(jax.vmap(_per_run))  # runs x robots
    m = jnp.broadcast_to(4.0 * jnp.eye(8), (1, 100, 8, 8))
    b = jnp.ones((1, 100, 8))
    calls = lapack_batch.lapack_calls(jax.make_jaxpr(fn)(m, b).jaxpr)
    names = sorted({n for n, _, _ in calls})
    assert names == ["cholesky", "triangular_solve"]
    chol = [c for c in calls if c[0] == "cholesky"]
    assert chol == [("cholesky", 100, 8**3 // 3)]  # jaxlib's estimate: n^3 / 3 = 170 flop
    # 100 x 170 = 17000 flop per run: 11 runs stay below 200000, 12 would not
    assert lapack_batch.safe_runs_per_call(fn, m, b) == 11
    assert 11 * 100 * 170 < lapack_batch.SERIAL_FLOP <= 12 * 100 * 170


def test_lapack_calls_inside_loops_and_without_any():
    def looped(m):
        return jax.lax.fori_loop(0, 3, lambda i, x: jax.scipy.linalg.cho_factor(x)[0], m)

    m = jnp.broadcast_to(4.0 * jnp.eye(20), (1, 50, 20, 20))
    calls = lapack_batch.lapack_calls(jax.make_jaxpr(jax.vmap(jax.vmap(looped)))(m).jaxpr)
    assert ("cholesky", 50, 20**3 // 3) in calls
    assert lapack_batch.safe_runs_per_call(jax.vmap(jnp.sin), jnp.ones((1, 3))) is None


SPEC = """
name = "threads"
preset = "dqn_homing"
seeds = 2
primary_metric = "success_rate"

[overrides]
n_envs = 1
steps_per_chunk = 2
n_chunks = 1
learning_starts = 1
batch_size = 2
replay_size = 16
max_steps = 5
eval_episodes = 300
adaptive_lr = false
# the physics (its Cholesky factorisations) is what the split is about: vector observations
# and a small MLP keep the child's two compiles short
obs = "state"
network = "mlp"

[axes.grid]
"learner.lr" = [1e-3, 3e-3]
"""


def _cpu_s(pid: int) -> float | None:
    try:  # Linux: utime + stime of the process, in clock ticks
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _wait_unless_stuck(p: subprocess.Popen, idle_s: float = 120.0, limit_s: float = 1800.0):
    # A deadlock sits at 0 % CPU; a loaded machine only makes the child slow. The child fails
    # when its CPU time stops advancing for idle_s (or after limit_s in all).
    t0 = last_t = time.monotonic()
    last_cpu = -1.0
    while p.poll() is None:
        time.sleep(2.0)
        now, cpu = time.monotonic(), _cpu_s(p.pid)
        if cpu is not None and cpu > last_cpu + 0.05:
            last_cpu, last_t = cpu, now
        if now - last_t > idle_s or now - t0 > limit_s:
            p.kill()
            p.wait()
            raise AssertionError(f"stuck: no CPU progress for {now - last_t:.0f} s "
                                 f"({now - t0:.0f} s in all)")  # fmt: skip
    return p.returncode


def test_dqn_eval_finishes_under_the_cli_xla_settings(tmp_path):
    # 4 runs x 300 test robots = 1200 Cholesky factorisations of 8 x 8 per physics step:
    # 204000 flop, above jaxlib's serial limit; the evaluation must split the runs (3 per call).
    (tmp_path / "spec.toml").write_text(SPEC)
    code = textwrap.dedent(f"""
        import sys
        from homing_jax.cli import main
        run = {str(tmp_path / "run")!r}
        assert main(["sweep", {str(tmp_path / "spec.toml")!r}, "--out", run, "--quiet"]) == 0
        sys.exit(main(["eval", run]))
    """)
    # the CLI's own device and thread settings (one host device, a pool thread per core); the
    # suite's compile-speed flags only (the fusion emitters, the optimisation level), which
    # change no thread count
    flags = [f for f in os.environ.get("XLA_FLAGS", "").split() if "device_count" not in f]
    env = {**os.environ, "XLA_FLAGS": " ".join(flags)}
    env.update(JAX_PLATFORMS="cpu", JAX_COMPILATION_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=str(Path(__file__).parents[1]))  # fmt: skip
    with tempfile.TemporaryFile("w+") as err:
        p = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.DEVNULL,
                             stderr=err, text=True)  # fmt: skip
        rc = _wait_unless_stuck(p)
        err.seek(0)
        stderr = err.read()
    assert rc == 0, stderr[-2000:]
    assert "tested 3/4 runs" in stderr and "tested 4/4 runs" in stderr
    rows = json.loads((tmp_path / "run" / "eval.json").read_text())
    assert [r["config_id"] for r in rows] == [0, 1]
    assert all(r["episodes"] == 300 and len(r["per_seed"]) == 2 for r in rows)
