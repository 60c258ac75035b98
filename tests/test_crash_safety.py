"""Crash safety of the run directory: a kill at every write point of a chunk, damaged files.

The fault-injection test runs a tiny sweep in child processes (forked from one helper that has
done the imports) that ``os._exit`` at one named write point each (a real hard kill: no
``finally``, no flush), the next child resuming where the previous one died, and checks that
the resumed sweep equals an uninterrupted one bit for bit, with the complete file set. The
trainer is the toy bandit of ``test_sweep`` with a replay ring in its carry (checkpointed every
chunk), so the replay's restore is part of the check.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from homing_jax.io import checkpoint
from homing_jax.launch import presets, sweep

sys.path.insert(0, str(Path(__file__).parent))
import test_sweep  # noqa: E402  (registers the toy preset)


@struct.dataclass
class ReplayCarry:
    learner: dict
    replay: dict
    key: jax.Array
    t: jax.Array


class ReplayToy(test_sweep.ToyTrainer):
    """The toy bandit learning from the mean reward in a replay ring (so the replay counts)."""

    name = "toy_replay"

    def init(self, key, hyper):
        n = self.static.n_arms
        ring = {"arm": jnp.zeros(self.static.buffer_size, jnp.int32),
                "r": jnp.zeros(self.static.buffer_size)}  # fmt: skip
        return ReplayCarry({"q": jnp.zeros(n)}, ring, key, jnp.int32(0))

    def _step(self, c, hyper):
        key, k1, k2 = jax.random.split(c.key, 3)
        arm = jax.random.randint(k1, (), 0, self.static.n_arms)
        r = self.means[arm] + 0.3 * jax.random.normal(k2)
        i = c.t % self.static.buffer_size
        ring = {"arm": c.replay["arm"].at[i].set(arm), "r": c.replay["r"].at[i].set(r)}
        hit = ring["arm"] == arm
        mean = jnp.where(hit, ring["r"], 0.0).sum() / jnp.maximum(hit.sum(), 1)
        q = c.learner["q"].at[arm].add(hyper.lr * (mean - c.learner["q"][arm]))
        return ReplayCarry({"q": q}, ring, key, c.t + 1)

    def run_chunk(self, carry, hyper):
        inner = self.static.iterations_per_chunk // self.static.evals_per_chunk

        def eval_point(c, _):
            c = jax.lax.fori_loop(0, inner, lambda _, c: self._step(c, hyper), c)
            return c, {"eval/score": c.learner["q"].max(), "iteration": c.t}

        return jax.lax.scan(eval_point, carry, None, length=self.static.evals_per_chunk)

    def learner_state(self, carry):
        return carry.learner


def replay_toy_preset(n_chunks: int = 3, buffer_size: int = 8):
    """Toy bandit with a replay ring, for crash-safety tests."""
    static = test_sweep.ToyStatic(n_chunks=n_chunks, buffer_size=buffer_size)
    return ReplayToy(static), {}


presets.register_preset("toy_replay", replay_toy_preset, replace=True)

SPEC = {"preset": "toy_replay", "seeds": 2, "replay_checkpoint_every": 1,
        "axes": {"grid": {"lr": [0.1, 0.4]}}}  # fmt: skip

# The children: each wraps the run directory's three file operations; FAULT_LOG lists every
# write point reached, FAULT_AT names the one to die at. A point is
# "<context>:<op>:<file>:<mode>": the context is the chunk whose unit is being written (from the
# learner/replay file names) or "finish"; mode "before" dies before the operation, "torn" leaves
# a half-written temporary file of an atomic write behind (what a kill inside it leaves).
#
# The children are forked from one helper process that has imported JAX, the launcher and
# matplotlib but not started JAX's backend (no XLA client, no thread: a fork is safe there), so
# each child starts where a fresh process would be after its imports: its own XLA client,
# in-memory caches empty, the compiled programs read from the persistent cache as a new process
# would. That saves the ~2 s of imports per child (25 children).
CHILD = """
import os, re
from homing_jax.io import checkpoint
from homing_jax.launch.sweep import run_sweep

ctx, at, log = ["begin"], os.environ.get("FAULT_AT"), os.environ.get("FAULT_LOG")
FINISH = ("metrics", "summary.csv", "summary.json", "curves.png", "timing.json")

def point(op, path, mode):
    path = os.fspath(path)
    m = re.search(r"_c(\\d{4})\\.msgpack$", path)
    if op == "write" and m:
        ctx[0] = "c" + str(int(m.group(1)))
    elif op == "write" and any(f in path for f in FINISH):
        ctx[0] = "finish"
    # a prune's removals depend on what earlier kills left: its point is its first removal
    key = ":".join([ctx[0], op, "*" if op == "remove" else os.path.basename(path), mode])
    if log:
        with open(log, "a") as f:
            f.write(key + "\\n")
    return key == at

def wrap(name):
    real = getattr(checkpoint, name)
    op = {"atomic_write_bytes": "write", "replace_file": "replace", "remove_file": "remove"}[name]
    def fn(path, *args):
        if point(op, path, "before"):
            os._exit(9)
        if op == "write" and point(op, path, "torn"):
            p = os.fspath(path)
            name = "." + os.path.basename(p) + f".tmp{os.getpid()}"
            tmp = os.path.join(os.path.dirname(p), name)
            os.makedirs(os.path.dirname(p), exist_ok=True)
            with open(tmp, "wb") as f:
                f.write(args[0][: len(args[0]) // 2])
            os._exit(9)
        return real(path, *args)
    setattr(checkpoint, name, fn)

for name in ("atomic_write_bytes", "replace_file", "remove_file"):
    wrap(name)
run_sweep(SPEC, OUT, quiet=True, resume=os.path.exists(os.path.join(OUT, "spec.toml")))
"""

# The helper: one JSON job per stdin line ({"out", "env", "log"}), answered with the child's
# exit code once it has ended. A child's stdout and stderr go to the job's log file.
FORKER = """
import json, os, sys, traceback
sys.path.insert(0, {tests!r})
import test_crash_safety  # registers the preset
import homing_jax.launch.sweep, matplotlib.backends.backend_agg, matplotlib.figure  # noqa
from jax._src import xla_bridge
assert not xla_bridge._backends, "the helper started JAX's backend: forking it is unsafe"
for line in sys.stdin:
    job = json.loads(line)
    pid = os.fork()
    if pid == 0:
        os.environ.update(job["env"])
        fd = os.open(job["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        try:
            exec(test_crash_safety.CHILD, {{"SPEC": test_crash_safety.SPEC, "OUT": job["out"]}})
        except BaseException:
            traceback.print_exc()
            sys.stderr.flush()
            os._exit(1)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)
    _, status = os.waitpid(pid, 0)
    print(json.dumps({{"rc": os.waitstatus_to_exitcode(status)}}), flush=True)
"""


TIMEOUT_S = 120  # per child


class Forker:
    """The helper process: ``run(out, **env)`` forks one child and returns its exit code and
    output."""

    def __init__(self, tmp: Path):
        cache = {"JAX_COMPILATION_CACHE_DIR": str(tmp / "jax_cache"),
                 "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
                 "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0"}  # fmt: skip
        code = FORKER.format(tests=str(Path(__file__).parent))
        self.tmp, self.n = tmp, 0
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code], env={**os.environ, **cache}, text=True,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, start_new_session=True,
        )  # fmt: skip

    def run(self, out: Path, **env) -> tuple[int, str]:
        self.n += 1
        log = self.tmp / f"child{self.n}.log"
        job = {"out": str(out), "env": env, "log": str(log)}
        self.proc.stdin.write(json.dumps(job) + "\n")
        self.proc.stdin.flush()
        if not select.select([self.proc.stdout], [], [], TIMEOUT_S)[0]:  # a hung child
            os.killpg(self.proc.pid, signal.SIGKILL)  # the helper and its child
            raise AssertionError(f"child {self.n} still running after {TIMEOUT_S} s")
        line = self.proc.stdout.readline()
        if not line:
            raise AssertionError(f"the fork helper died (rc {self.proc.wait()})")
        return json.loads(line)["rc"], log.read_text() if log.exists() else ""

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


@pytest.fixture
def forker(tmp_path):
    f = Forker(tmp_path)
    yield f
    f.close()


def _points(log: Path) -> list[str]:
    """The write points to kill at, in order: every operation of chunk 2 (a chunk with a unit
    before it) in both modes; every one of chunk 3 (the last) and of the finish before it
    runs; chunk 1's commit (no unit before it). A torn write elsewhere takes the same code
    path as chunk 2's (kept few: each point costs two seconds of a child process)."""
    points = []
    for key in dict.fromkeys(log.read_text().split()):
        ctx, op, name, mode = key.split(":")
        if ctx in ("c2", "c3", "finish") and mode == "before":
            points.append(key)
        elif ctx == "c2":
            points.append(key)
        elif ctx == "c1" and name == "g000_b000.msgpack":
            points.append(key)
    return points


def _files(run: Path) -> dict[str, bytes]:
    skip = ("timing.json",)  # seconds differ between runs
    return {p.relative_to(run).as_posix(): p.read_bytes() for p in sorted(run.rglob("*"))
            if p.is_file() and p.name not in skip}  # fmt: skip


def test_kill_at_every_write_point_resumes_identically(tmp_path, forker):
    full = tmp_path / "full"
    log = tmp_path / "points.log"
    rc, err = forker.run(full, FAULT_LOG=str(log))
    assert rc == 0, err
    points = _points(log)
    kinds = {k.split(":")[1] for k in points}
    assert kinds == {"write", "replace", "remove"} and len(points) >= 20, points
    for c in (2, 3):
        for op in (f"write:g000_b000_replay_c000{c}.msgpack", f"write:g000_b000_c000{c}.msgpack",
                   "replace:g000_b000.msgpack", "write:g000_b000.msgpack", "remove:*"):  # fmt: skip
            assert f"c{c}:{op}:before" in points, op
    run = tmp_path / "killed"
    for key in points:  # each child resumes where the previous died, then dies at `key`
        rc, err = forker.run(run, FAULT_AT=key)
        assert rc == 9, f"{key} not reached: {err[-2000:]}"
    rc, err = forker.run(run)  # the last resume
    assert rc == 0, err
    assert not list(run.rglob(".*.tmp*")), "stale temporary files left"
    for name in ("summary.csv", "summary.json", "curves.png", "timing.json"):
        assert (run / name).is_file(), name
    assert (run / "learner" / "g000_b000_c0003.msgpack").is_file()
    got, want = _files(run), _files(full)
    assert sorted(got) == sorted(want)
    for name in want:  # metrics, learners, replay and records: bit for bit
        if name != "curves.png":  # PNG metadata may carry the matplotlib build
            assert got[name] == want[name], name


TOY = {"preset": "toy", "seeds": 2, "overrides": {"n_chunks": 3},
       "axes": {"grid": {"lr": [0.1, 0.4]}}}  # fmt: skip


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _resume_after(tmp_path, capsys, name: str, damage) -> str:
    full = sweep.run_sweep(TOY, tmp_path / name / "full", quiet=True)
    run = tmp_path / name / "run"
    sweep.run_sweep(TOY, run, quiet=True)
    damage(run)
    capsys.readouterr()
    res = sweep.run_sweep(TOY, run, quiet=True, resume=True)
    err = capsys.readouterr().err
    test_sweep._assert_same(test_sweep._npz(full), test_sweep._npz(res))
    assert res.summary == full.summary
    assert (run / "learner" / "g000_b000_c0003.msgpack").is_file()
    assert (run / "timing.json").is_file()
    return err


def test_truncated_record_falls_back_to_previous_unit(tmp_path, capsys):
    err = _resume_after(tmp_path, capsys, "rec", lambda r: _truncate(r / "ckpt/g000_b000.msgpack"))
    assert err.count("\n") == 1, err
    assert "ckpt/g000_b000.msgpack: truncated or corrupt" in err
    assert "resumes from ckpt/g000_b000.prev.msgpack (chunk 2)" in err


def test_truncated_learner_falls_back_to_previous_unit(tmp_path, capsys):
    damage = lambda r: _truncate(r / "learner/g000_b000_c0003.msgpack")  # noqa: E731
    err = _resume_after(tmp_path, capsys, "lrn", damage)
    assert "learner/g000_b000_c0003.msgpack (of ckpt/g000_b000.msgpack): truncated" in err
    assert "resumes from ckpt/g000_b000.prev.msgpack (chunk 2)" in err


def test_both_units_damaged_restarts_the_batch(tmp_path, capsys):
    def damage(r):
        _truncate(r / "ckpt/g000_b000.msgpack")
        (r / "ckpt/g000_b000.prev.msgpack").write_bytes(b"\x00garbage")

    err = _resume_after(tmp_path, capsys, "both", damage)
    assert "ckpt/g000_b000.msgpack: truncated or corrupt" in err
    assert "restarts from scratch" in err and "g000_b000.prev.msgpack" in err


def test_nothing_left_to_run_writes_timing_and_removes_dead_tmp(tmp_path):
    run = tmp_path / "run"
    sweep.run_sweep(TOY, run, quiet=True)
    (run / "timing.json").unlink()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()  # fmt: skip
    stale = run / "ckpt" / f".g000_b000.msgpack.tmp{dead}"
    stale.write_bytes(b"torn")
    live = run / "ckpt" / f".g000_b000.msgpack.tmp{os.getppid()}"  # a live writer's: kept
    live.write_bytes(b"x")
    sweep.run_sweep(TOY, run, quiet=True, resume=True)
    assert (run / "timing.json").is_file() and not stale.exists() and live.exists()


def test_damaged_checkpoint_error_names_the_file(tmp_path):
    path = tmp_path / "x.msgpack"
    checkpoint.save_tree(path, {"a": np.zeros(3)}, {"chunk": 1})
    _truncate(path)
    for load in (lambda: checkpoint.load_extra(path),
                 lambda: checkpoint.load_tree(path, {"a": np.zeros(3)})):  # fmt: skip
        with pytest.raises(checkpoint.CheckpointError, match="truncated or corrupt") as e:
            load()
        assert str(path) in str(e.value) and e.value.path == path


def _flip(path: Path, at: float = 0.5, bit: int = 4) -> None:
    data = bytearray(path.read_bytes())
    data[int(len(data) * at)] ^= 1 << bit
    path.write_bytes(bytes(data))


def test_flipped_bit_in_a_finished_runs_record_is_named_and_not_used(tmp_path, capsys):
    # The run is finished: the resume re-reads every record and rewrites the results. The
    # damaged record is refused and its chunk rerun from .prev, so the results stay right.
    err = _resume_after(tmp_path, capsys, "bit", lambda r: _flip(r / "ckpt/g000_b000.msgpack"))
    assert err.count("\n") == 1, err
    assert "ckpt/g000_b000.msgpack: corrupt (its payload's checksum differs" in err
    assert "resumes from ckpt/g000_b000.prev.msgpack (chunk 2)" in err


def test_every_single_bit_flip_of_a_checkpoint_is_detected_or_harmless():
    extra = {"chunk": 3, "metrics": {"eval/success": [0.167]}}
    data = checkpoint.tree_to_bytes({"w": np.float32([0.5, -0.003])}, extra)
    template = {"w": np.zeros(2, np.float32)}
    detected = harmless = 0
    for i in range(len(data)):
        for bit in range(8):
            bad = bytearray(data)
            bad[i] ^= 1 << bit
            try:
                tree, got = checkpoint.load_tree("x.msgpack", template, bytes(bad))
            except checkpoint.CheckpointError:
                detected += 1
                continue
            # only the wrapper's own fields (a key name, the format number) may change
            # unnoticed, and then what is read is exactly what was written
            np.testing.assert_array_equal(tree["w"], np.float32([0.5, -0.003]))
            assert got == extra
            harmless += 1
    assert detected + harmless == 8 * len(data) and harmless < 64, (detected, harmless)


def test_learner_files_are_verified_on_every_read(tmp_path, capsys):
    from homing_jax.cli import main
    from homing_jax.launch import runs

    run = tmp_path / "run"
    sweep.run_sweep(TOY, run, quiet=True)
    learner = run / "learner" / "g000_b000_c0003.msgpack"
    good = learner.read_bytes()
    assert runs.read_learner(learner) == good
    _flip(learner)  # inside the payload: the file's own checksum
    with pytest.raises(checkpoint.CheckpointError, match="checksum differs") as e:
        runs.learner_of_run(run)
    assert e.value.path == learner
    # a whole, self-consistent file that is not the committed one: the record's size and CRC
    state, extra = checkpoint.tree_from_bytes({"q": np.zeros((4, 3), np.float32)}, good)
    state = {"q": np.array(state["q"])}
    state["q"][0, 0] = -1e36
    learner.write_bytes(checkpoint.tree_to_bytes(state, extra))
    with pytest.raises(checkpoint.CheckpointError, match="recorded") as e:
        runs.learner_of_run(run)
    assert "ckpt/g000_b000.msgpack" in str(e.value)
    capsys.readouterr()
    assert main(["eval", str(run), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("homing-jax: error: ") and str(learner) in err
    assert not (run / "eval.json").exists()


def test_atomic_write_removes_its_temp_file_when_it_fails(tmp_path):
    target = tmp_path / "eval.json"
    target.mkdir()  # os.replace of a file over a directory fails
    with pytest.raises(OSError):
        checkpoint.atomic_write_bytes(target, b"{}")
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["eval.json"]


def test_fresh_run_clears_dead_temp_files_and_damaged_run_files_are_named(tmp_path, capsys):
    from homing_jax.io import results

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()  # fmt: skip
    run = tmp_path / "run"
    run.mkdir()
    (run / f".spec.toml.tmp{dead}").write_bytes(b"torn")  # a first launch killed in its write
    sweep.run_sweep(TOY, run, quiet=True, max_chunks=1)
    assert not list(run.glob(".*.tmp*"))
    with pytest.raises(results.UserError, match=r"index\.json: missing \(the sweep in .* has not"):
        _ = results.SweepResults(run, complete=False).metrics  # cut after one chunk: none yet
    (run / "configs.json").write_text('{"configs": [')  # torn: rewritten before any chunk
    capsys.readouterr()
    full = sweep.run_sweep(TOY, run, quiet=True, resume=True)
    err = capsys.readouterr().err
    assert f"{run / 'configs.json'}: unreadable or damaged JSON" in err and "rewritten" in err
    assert len(full.summary) == 2
    (run / "spec.toml").write_text("name = [")
    with pytest.raises(results.UserError, match=r"spec\.toml: unreadable or damaged TOML"):
        sweep.run_sweep(TOY, run, quiet=True, resume=True)
    with pytest.raises(results.UserError, match="no such run directory"):
        results.SweepResults(tmp_path / "nowhere")
