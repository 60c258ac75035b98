"""Nothing lost, round 3: the holes a user still found in the run directory's safety.

Each test here failed before its fix: ``eval --out`` over a run's own file, a resume into an
unwritable ``ckpt/``, ``eval`` of a half-finished run, a damaged facing sample cache, an empty
cases axis, rewards registered wrongly, a spec with a byte-order mark, an unnamed spec
difference; then the run directory's lock, SIGTERM, a full disk and the memory estimate.
Sweeps are the toy bandit of ``test_sweep`` (compiles in well under a second).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from homing_jax.cli import main
from homing_jax.errors import UserError
from homing_jax.launch import sweep

sys.path.insert(0, str(Path(__file__).parent))
import test_sweep  # noqa: E402, F401  (registers the toy preset)

TOY = """name = "toy3"
preset = "toy"
seeds = 2

[overrides]
eps = 0.1

[axes.grid]
lr = [0.1, 0.4]
"""


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith("homing-jax: error: "), err
    assert "Traceback" not in "\n".join(err)
    return err[-1].removeprefix("homing-jax: error: ")


@pytest.fixture
def toy_spec(tmp_path) -> str:
    path = tmp_path / "toy.toml"
    path.write_text(TOY)
    return str(path)


@pytest.fixture
def finished(tmp_path, toy_spec) -> Path:
    out = tmp_path / "run"
    assert main(["sweep", toy_spec, "--out", str(out), "--quiet"]) == 0
    return out


# --------------------------------------------------------------------------- 1. eval --out
@pytest.mark.parametrize(
    "name", ["spec.toml", "configs.json", "summary.json", "summary.csv", "timing.json",
             "ckpt/g000_b000.msgpack", "learner/g000_b000_c0003.msgpack"],
)  # fmt: skip
def test_eval_out_over_a_file_of_the_run_is_refused(finished, capsys, name):
    target = finished / name
    before = target.read_bytes()
    capsys.readouterr()
    assert main(["eval", str(finished), "--out", str(target), "--quiet"]) == 2
    err = _error(capsys)
    assert str(target) in err and "file of the run" in err
    assert target.read_bytes() == before
    # the run is still whole: a plain eval works and writes eval.json
    assert main(["eval", str(finished), "--quiet"]) == 0
    assert json.loads((finished / "eval.json").read_text())[0]["config_id"] == 0


def test_eval_out_beside_the_run_is_allowed(finished, capsys):
    other = finished / "eval_room10.json"
    assert main(["eval", str(finished), "--out", str(other), "--quiet"]) == 0
    assert len(json.loads(other.read_text())) == 2


# --------------------------------------------------------------------------- 2. ckpt/ unwritable
def test_resume_into_an_unwritable_ckpt_folder_is_refused_before_compiling(
    tmp_path, toy_spec, capsys, monkeypatch
):
    out = tmp_path / "run"
    assert main(["sweep", toy_spec, "--out", str(out), "--quiet", "--max-chunks", "1"]) == 3
    ckpt = out / "ckpt"
    files = sorted(p.name for p in ckpt.iterdir())
    real = os.access
    # as a user without write permission sees it (chmod has no effect on root)
    monkeypatch.setattr(os, "access", lambda p, m, **kw: Path(p) != ckpt and real(p, m, **kw))
    capsys.readouterr()
    assert main(["sweep", toy_spec, "--out", str(out), "--resume", "--quiet"]) == 2
    err = _error(capsys)
    assert f"{ckpt} is not writable" in err and "--resume" in err
    assert sorted(p.name for p in ckpt.iterdir()) == files
    monkeypatch.undo()
    ckpt.rename(out / "x")
    ckpt.write_text("")  # a file where the folder belongs
    assert main(["sweep", toy_spec, "--out", str(out), "--resume", "--quiet"]) == 2
    assert f"{ckpt} is a file" in _error(capsys)


# --------------------------------------------------------------------------- 3. eval of a part
def test_eval_of_a_half_finished_run_is_refused_unless_partial(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(TOY.replace("seeds = 2", "seeds = 4\nmax_batch = 4"))  # a batch per config
    out = tmp_path / "run"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--max-chunks", "2"]) == 3
    capsys.readouterr()
    assert main(["eval", str(out), "--quiet"]) == 2
    err = _error(capsys)
    assert "has not finished (4 of 8 runs have a learner, at chunk 2 of 3; configs 1 never " \
           "started)" in err and "--partial" in err and "--resume" in err  # fmt: skip
    assert not (out / "eval.json").exists()
    assert main(["eval", str(out), "--quiet", "--partial"]) == 0
    assert "testing its learners as they are" in capsys.readouterr().err
    assert [r["config_id"] for r in json.loads((out / "eval.json").read_text())] == [0]
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--resume"]) == 0
    assert main(["eval", str(out), "--quiet"]) == 0  # finished: no refusal
    assert len(json.loads((out / "eval.json").read_text())) == 2


# --------------------------------------------------------------------------- 4. sample cache
def test_damaged_sample_cache_is_recorded_again(tmp_path, monkeypatch, capsys):
    from homing_jax.experiments.facing import data as facing_data

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    good = facing_data.cached_samples("table", n=64, seed=123)
    [path] = (tmp_path / "homing_jax" / "facing_cache").glob("samples_*table_64_seed123.npz")
    whole = path.read_bytes()
    for damage in (whole[: len(whole) // 2], b"", b"not a zip at all"):
        path.write_bytes(damage)
        capsys.readouterr()
        again = facing_data.cached_samples("table", n=64, seed=123)
        err = capsys.readouterr().err
        assert f"{path}: damaged sample cache" in err and "recording the set again" in err
        np.testing.assert_array_equal(np.asarray(again.obs), np.asarray(good.obs))
        np.testing.assert_array_equal(np.asarray(again.action), np.asarray(good.action))
        assert path.read_bytes() == whole  # rewritten whole


# --------------------------------------------------------------------------- 5. cases = []
def test_an_empty_cases_axis_is_refused(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('preset = "toy"\n[axes]\ncases = []\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "r")]) == 2
    assert "'axes.cases' is an empty list" in _error(capsys)
    assert not (tmp_path / "r").exists()


# --------------------------------------------------------------------------- 6. register_reward
def test_register_reward_refuses_what_it_cannot_use():
    from homing_jax.rewards.registry import list_rewards, register_reward

    with pytest.raises(UserError, match="reward 'nl3_int'.*got a Python int"):
        register_reward("nl3_int")(42)
    with pytest.raises(UserError, match="reads names 'no_such_weight'.*known: found"):
        register_reward("nl3_reads", reads=("found", "no_such_weight"))
    with pytest.raises(UserError, match="lidar_reads names|reads names 'nope'"):
        register_reward("nl3_lidar", reads=("found",), lidar_reads=("nope",))

    def my_reward(inputs, hyper):
        return 0.0, {}

    with pytest.raises(UserError, match=r'@register_reward\("my_reward"\).*function my_reward'):
        register_reward(my_reward)
    assert not {"nl3_int", "nl3_reads", "nl3_lidar", "my_reward"} & set(list_rewards())


def test_bare_register_reward_in_user_code_is_one_clean_line(tmp_path, capsys):
    user = tmp_path / "r.py"
    user.write_text("import homing_jax as hj\n\n@hj.register_reward\ndef mine(x, h):\n"
                    "    return 0.0, {}\n")  # fmt: skip
    assert main(["--import", str(user), "list"]) == 2
    assert "register_reward needs a name" in _error(capsys)


# --------------------------------------------------------------------------- 7. messages
def test_spec_with_a_byte_order_mark_is_read(tmp_path):
    spec = tmp_path / "bom.toml"
    spec.write_bytes(b"\xef\xbb\xbf" + TOY.encode())
    parsed = sweep.parse_spec(spec)
    assert parsed.name == "toy3" and parsed.grid == {"lr": [0.1, 0.4]}


def test_resume_with_a_changed_override_names_the_key(tmp_path, toy_spec, capsys):
    out = tmp_path / "run"
    assert main(["sweep", toy_spec, "--out", str(out), "--quiet", "--max-chunks", "1"]) == 3
    capsys.readouterr()
    assert main(["sweep", toy_spec, "eps=0.3", "--out", str(out), "--resume", "--quiet"]) == 2
    err = _error(capsys)
    assert "spec differs" in err and "overrides.eps = 0.3 here, 0.1 in the run" in err


# --------------------------------------------------------------------------- 8. the lock
HOLD = """
import sys, time
from homing_jax.io.run_lock import RunLock
RunLock(sys.argv[1]).acquire()
print("held", flush=True)
time.sleep(600)
"""


def _holder(root: Path):
    import subprocess

    p = subprocess.Popen([sys.executable, "-c", HOLD, str(root)], stdout=subprocess.PIPE,
                         text=True)  # fmt: skip
    assert p.stdout.readline().strip() == "held"
    return p


def test_a_run_directory_has_one_writer_and_a_dead_ones_lock_is_taken_over(
    tmp_path, toy_spec, capsys
):
    import signal

    out = tmp_path / "run"
    holder = _holder(out)  # another launch, between its check and its first write
    try:
        capsys.readouterr()
        assert main(["sweep", toy_spec, "--out", str(out), "--quiet"]) == 2
        err = _error(capsys)
        assert f"{out} is in use by process {holder.pid}" in err and f"{out / '.lock'}" in err
        assert not (out / "spec.toml").exists()  # refused before writing anything
    finally:
        os.kill(holder.pid, signal.SIGKILL)  # a killed writer: its lock file stays
        holder.wait()
    assert (out / ".lock").read_text().startswith(f"{holder.pid}\n")
    assert main(["sweep", toy_spec, "--out", str(out), "--quiet", "--max-chunks", "1"]) == 3
    err = capsys.readouterr().err
    assert f"a lock of process {holder.pid} (no longer running) taken over" in err
    assert not (out / ".lock").exists()  # released on exit
    holder = _holder(out)
    try:
        assert main(["sweep", toy_spec, "--out", str(out), "--resume", "--quiet"]) == 2
        assert f"in use by process {holder.pid}" in _error(capsys)
        assert main(["eval", str(out), "--quiet", "--partial"]) == 2  # would write eval.json
        assert f"in use by process {holder.pid}" in _error(capsys)
        elsewhere = tmp_path / "e.json"  # reading only: allowed
        assert main(["eval", str(out), "--quiet", "--partial", "--out", str(elsewhere)]) == 0
        assert elsewhere.is_file()
    finally:
        holder.kill()
        holder.wait()
    assert main(["sweep", toy_spec, "--out", str(out), "--resume", "--quiet"]) == 0


# --------------------------------------------------------------------------- 8. SIGTERM
TERM_CHILD = """
import sys
sys.path.insert(0, {tests!r})
import test_sweep  # registers the toy preset
from homing_jax.cli import main
sys.exit(main(["sweep", {spec!r}, "--out", {out!r}, "--quiet"]))
"""


def test_sigterm_stops_like_ctrl_c_and_the_resume_is_bit_identical(tmp_path):
    import signal
    import subprocess
    import time

    from homing_jax.io.checkpoint import load_extra

    spec = tmp_path / "term.toml"
    spec.write_text(TOY.replace("eps = 0.1", "eps = 0.1\nn_chunks = 6\nsleep_s = 0.1"))
    out = tmp_path / "term"
    code = TERM_CHILD.format(tests=str(Path(__file__).parent), spec=str(spec), out=str(out))
    child = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)
    ckpt = out / "ckpt" / "g000_b000.msgpack"
    deadline = time.monotonic() + 120
    while not ckpt.exists() and child.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    child.send_signal(signal.SIGTERM)
    _, err = child.communicate(timeout=60)
    assert child.returncode == 143, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("homing-jax: stopped by SIGTERM; every finished chunk is saved in")
    assert last.endswith("rerun with --resume") and "Traceback" not in err
    assert 1 <= load_extra(ckpt)["chunk"] < 6, "the child should stop mid-sweep"
    assert not (out / ".lock").exists() and not list(out.rglob(".*.tmp*"))
    timing = json.loads((out / "timing.json").read_text())
    assert len(timing["chunks"]) >= load_extra(ckpt)["chunk"]
    resumed = sweep.run_sweep(sweep.parse_spec(spec), out, quiet=True, resume=True)
    full = sweep.run_sweep(sweep.parse_spec(spec), tmp_path / "full", quiet=True)
    test_sweep._assert_same(test_sweep._npz(full), test_sweep._npz(resumed))
    assert resumed.summary == full.summary


# --------------------------------------------------------------------------- 8. a full disk
class _FullDisk:
    """``open`` for the run directory's atomic writes that fills the disk at write ``at``
    (half the bytes written, then ENOSPC, as a real full disk does); counts the writes."""

    def __init__(self, at: int | None = None):
        self.at, self.n, self.where = at, 0, None

    def __call__(self, path, mode="r", *args, **kw):
        f = open(path, mode, *args, **kw)
        if "w" not in mode:
            return f
        self.n += 1
        if self.n - 1 != self.at:
            return f
        self.where = path
        real_write = f.write

        def write(data):
            real_write(data[: len(data) // 2])
            raise OSError(28, "No space left on device")

        f.write = write
        return f


def test_a_full_disk_at_every_write_point_leaves_the_run_resumable(tmp_path, monkeypatch):
    from homing_jax.io import checkpoint

    spec = sweep.parse_spec(
        {"name": "full", "preset": "toy", "seeds": 2, "overrides": {"n_chunks": 2},
         "axes": {"grid": {"lr": [0.1, 0.4]}}}
    )  # fmt: skip
    counter = _FullDisk()
    monkeypatch.setattr(checkpoint, "open", counter, raising=False)
    full = sweep.run_sweep(spec, tmp_path / "full", quiet=True)
    n = counter.n
    assert n >= 10  # begin 2, a unit per chunk 2 x 2, then metrics, summaries, curves, timing
    for at in range(n):
        out = tmp_path / f"at{at}"
        fault = _FullDisk(at)
        monkeypatch.setattr(checkpoint, "open", fault, raising=False)
        with pytest.raises(UserError) as e:
            sweep.run_sweep(spec, out, quiet=True)
        monkeypatch.setattr(checkpoint, "open", open, raising=False)
        msg = str(e.value)
        target = Path(fault.where).name.removeprefix(".").rsplit(".tmp", 1)[0]
        assert target in msg and "No space left on device" in msg, msg
        assert not list(out.rglob(".*.tmp*")) and not (out / ".lock").exists()
        resumable = (out / "spec.toml").is_file()
        assert ("rerun with --resume" if resumable else "rerun the command") in msg, msg
        done = sweep.run_sweep(spec, out, quiet=True, resume=resumable)
        test_sweep._assert_same(test_sweep._npz(full), test_sweep._npz(done))
        assert done.summary == full.summary, at


def test_a_full_disk_is_one_clean_line_on_the_command_line(tmp_path, toy_spec, capsys,
                                                           monkeypatch):  # fmt: skip
    from homing_jax.io import checkpoint

    out = tmp_path / "run"
    monkeypatch.setattr(checkpoint, "open", _FullDisk(2), raising=False)  # the first learner
    assert main(["sweep", toy_spec, "--out", str(out), "--quiet"]) == 2
    err = _error(capsys)
    assert "learner/g000_b000_c0001.msgpack: No space left on device" in err
    assert f"every finished chunk is saved in {out}: free space, then rerun with --resume" in err
    monkeypatch.setattr(checkpoint, "open", open, raising=False)
    assert main(["sweep", toy_spec, "--out", str(out), "--quiet", "--resume"]) == 0


# --------------------------------------------------------------------------- 8. memory
def test_a_plan_that_cannot_fit_is_refused_before_compiling_with_its_estimate(
    tmp_path, monkeypatch, capsys
):
    import test_crash_safety  # noqa: F401  (registers the toy with a replay ring)

    from homing_jax.launch import memory

    spec = {"preset": "toy_replay", "seeds": 2, "overrides": {"buffer_size": 1_000_000}}
    monkeypatch.setattr(memory, "device_limit", lambda device=None: (4_000_000, "test memory"))
    out = tmp_path / "big"
    with pytest.raises(UserError) as e:
        sweep.run_sweep(spec, out, quiet=True)
    # 2 runs padded to 4 lanes over 4 devices: one run per device, an int32 and a float32
    # per replay slot (8 MB), the learner's 3 float32 q-values (12 B)
    assert str(e.value) == (
        "the plan does not fit: group 0: about 7.6 MiB per device (1 run: replay 7.6 MiB, "
        "params 12 B, robots 12 B), more than the 3.8 MiB of test memory; lower buffer_size "
        "(now 1000000) (its replay is the largest part), or pass --yes to try anyway"
    )
    assert not out.exists()  # refused before anything was written (or compiled)
    small = {**spec, "overrides": {"buffer_size": 1000}}
    assert sweep.run_sweep(small, tmp_path / "small", quiet=True).complete
    assert sweep.run_sweep(spec, out, quiet=False, yes=True).complete  # --yes: tried anyway
    printed = capsys.readouterr().out
    assert "memory: group 0: about 7.6 MiB per device (1 run: replay 7.6 MiB" in printed
    assert "of 3.8 MiB (test memory)" in printed


def test_show_prints_the_memory_of_one_run(capsys):
    assert main(["show", "toy"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last == ("memory of one run at these values: about 24 B per device "
                    "(1 run: params 12 B, robots 12 B)")  # fmt: skip
