"""Multi-host sweeps for real: 2 processes x 2 fake CPU devices on localhost (``jax.distributed``,
gloo collectives) against one process of 4 devices.

Each run goes through ``homing-jax --distributed sweep`` (tests/multihost_worker.py), with the
coordinator, process count and id in ``JAX_COORDINATOR_ADDRESS`` / ``JAX_NUM_PROCESSES`` /
``JAX_PROCESS_ID`` as on a cluster. Both layouts have 4 devices, so every batch has the same
padded size and every device runs the same program on the same rows: the run directories are
compared bit for bit (metrics, summary, configs, learner and batch checkpoints; only
``timing.json`` differs). With another device count the pad lanes change and so may XLA's
vectorisation of the per-run maths: equality would then hold to float32 rounding only, which
these tests do not rely on.

* a DSOM-Q facing sweep (2 configs x 3 seeds, 6 chunks) and a tiny DQN facing sweep (its
  carry all-gathered in pieces of 64 kB);
* process 1 writes nothing into the run directory (every write it attempts is audited);
* process 1 killed (SIGKILL) after chunk 2: process 0 stops within seconds with a
  ``ProcessLostError`` naming ``--resume``, and ``--resume`` on both processes ends with the
  run directory of the uninterrupted run.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from homing_jax.io.results import to_toml
from homing_jax.launch import sweep

WORKER = Path(__file__).with_name("multihost_worker.py")
TIMEOUT_S = 150  # per launch: a hung collective fails the test instead of hanging CI
HEARTBEAT_S = 5  # JAX's default is 100 s; short here so a dead peer is noticed quickly

FACING = {
    "name": "facing-mh", "preset": "facing", "seeds": 3,
    "overrides": {"regime": "fixed", "samples": "table", "n_samples": 200, "n_iterations": 300,
                  "eval_every": 50, "n_units": 16, "calibration": "legacy_noise_free"},
    "axes": {"grid": {"learner.eps_l": [0.1, 0.3]}},
}  # fmt: skip
DQN = {
    "name": "dqn-mh", "preset": "dqn_facing", "seeds": 2,
    "overrides": {"n_envs": 2, "n_episodes": 40, "n_iterations": 160, "eval_every": 40,
                  "batch_size": 16, "learning_starts": 32, "replay_size": 200,
                  "network": "mlp", "network_kwargs": {"hidden_sizes": [16]}},
}  # fmt: skip
# differs between runs by nature: wall-clock seconds
UNCOMPARED = {"timing.json"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(i: int, port: int, cache: Path) -> dict[str, str]:
    # the test process's flags (conftest's), with 2 devices per process instead of 4
    kept = [f for f in os.environ.get("XLA_FLAGS", "").split()
            if not f.startswith("--xla_force_host_platform_device_count")]  # fmt: skip
    flags = " ".join([*kept, "--xla_force_host_platform_device_count=2"])
    return {
        **os.environ, "XLA_FLAGS": flags, "JAX_PLATFORMS": "cpu",
        "JAX_COORDINATOR_ADDRESS": f"127.0.0.1:{port}", "JAX_NUM_PROCESSES": "2",
        "JAX_PROCESS_ID": str(i), "JAX_COMPILATION_CACHE_DIR": str(cache),
        "TF_CPP_MIN_LOG_LEVEL": "3", "PYTHONUNBUFFERED": "1",
    }  # fmt: skip


def _launch(spec: Path, out: Path, cache: Path, *args: list[str]) -> list[dict]:
    """Run the two processes (``args[i]``: process i's extra worker arguments); return each
    one's exit code, output and the seconds it ran."""
    port = _free_port()
    procs, t0 = [], time.monotonic()
    for i, extra in enumerate(args):
        cmd = [sys.executable, str(WORKER), str(spec), str(out), *extra]
        out_err = {"stdout": subprocess.PIPE, "stderr": subprocess.STDOUT}
        procs.append(subprocess.Popen(cmd, env=_env(i, port, cache), text=True, **out_err))
    res = []
    for p in procs:
        try:
            text, _ = p.communicate(timeout=max(1.0, TIMEOUT_S - (time.monotonic() - t0)))
        except subprocess.TimeoutExpired:
            for q in procs:
                q.kill()
            pytest.fail(f"multi-process sweep still running after {TIMEOUT_S} s (hung)")
        res.append({"rc": p.returncode, "out": text, "s": time.monotonic() - t0})
    return res


def _ok(res: list[dict]) -> None:
    for i, r in enumerate(res):
        assert r["rc"] == 0, f"process {i} failed (rc {r['rc']}):\n{r['out'][-4000:]}"


def _files(root: Path) -> dict[str, Path]:
    return {str(p.relative_to(root)): p for p in sorted(root.rglob("*")) if p.is_file()}


def assert_same_run_dir(ref: Path, got: Path) -> None:
    """Every file of two run directories equal: npz arrays exactly, others byte for byte."""
    a, b = _files(ref), _files(got)
    assert sorted(set(a) - UNCOMPARED) == sorted(set(b) - UNCOMPARED)
    assert any(k.startswith("learner/") for k in a) and "summary.csv" in a
    for name in sorted(set(a) - UNCOMPARED):
        if name.endswith(".npz"):
            with np.load(a[name]) as x, np.load(b[name]) as y:
                assert sorted(x.files) == sorted(y.files), name
                for k in x.files:
                    np.testing.assert_array_equal(x[k], y[k], err_msg=f"{name}: {k}")
        else:
            assert a[name].read_bytes() == b[name].read_bytes(), name


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A folder of specs, reference runs (one process, 4 devices) and a compile cache."""
    root = tmp_path_factory.mktemp("multihost")
    for spec in (FACING, DQN):
        (root / f"{spec['name']}.toml").write_text(to_toml(spec))
        sweep.run_sweep(spec, root / f"ref-{spec['name']}", quiet=True)
    return root


@pytest.mark.parametrize("spec", [FACING, DQN], ids=["facing", "dqn"])
def test_two_processes_write_the_run_dir_of_one(work, spec):
    name = spec["name"]
    out, audit = work / f"mh-{name}", work / f"audit-{name}.json"
    # the DQN carry is gathered in pieces of at most 64 kB (as a big carry is), on both
    pieces = ["--gather-bytes", str(64 * 1024)] if spec is DQN else []
    res = _launch(work / f"{name}.toml", out, work / "cache", pieces,
                  [*pieces, "--audit", str(audit)])  # fmt: skip
    _ok(res)
    assert_same_run_dir(work / f"ref-{name}", out)
    # process 1 took part in every chunk but wrote nothing into the run directory
    assert json.loads(audit.read_text())["writes"] == []


def test_a_killed_process_stops_the_other_and_resume_finishes(work):
    spec, out = work / f"{FACING['name']}.toml", work / "mh-killed"
    hb = ["--heartbeat-s", str(HEARTBEAT_S)]
    res = _launch(spec, out, work / "cache", hb, [*hb, "--die-after-chunk", "2"])
    assert res[1]["rc"] == -9 and "SIGKILL after chunk 2" in res[1]["out"]
    assert res[0]["rc"] != 0, "process 0 went on without process 1"
    # ProcessLostError's message (a traceback, or the CLI's one line)
    assert "another process has probably died" in res[0]["out"]
    assert "--resume on every host" in res[0]["out"]
    assert res[0]["s"] < 60, f"process 0 took {res[0]['s']:.0f} s to stop"
    assert not (out / "summary.csv").exists()  # stopped mid-sweep: chunks 1-2 committed
    _ok(_launch(spec, out, work / "cache", [*hb, "--resume"], [*hb, "--resume"]))
    assert_same_run_dir(work / f"ref-{FACING['name']}", out)
