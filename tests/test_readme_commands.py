"""The README's CLI block runs as written.

Each command of the README's ``homing-jax ...`` block runs in a subprocess, word for word
(comments and line continuations removed, ``homing-jax`` as ``python -m homing_jax.cli``), from
a folder that holds the checkout's ``train/`` so the spec paths resolve. The quick ones (list,
show, render, rollout) run to the end and their outputs are checked. The long ones (a 4-minute
training run, sweeps of many configs, a benchmark) run until they have passed every check of
their arguments, spec and keys and started compiling (their ``compiling ...`` line, or the
benchmark's first JSON line) and are then stopped: what is tested is that they are accepted as
written. ``eval`` of a trained sweep is tested in ``test_eval_threads.py``.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    """The ``homing-jax`` commands of the README's CLI block, one string each."""
    text = (ROOT / "README.md").read_text()
    for body in re.findall(r"```bash\n(.*?)```", text, re.S):
        if body.startswith("homing-jax list"):
            joined = re.sub(r"\\\n\s*", " ", body)
            out = [re.sub(r"\s+#.*$", "", line).strip() for line in joined.splitlines()]
            return [c for c in out if c.startswith("homing-jax ")]
    raise AssertionError("README has no bash block starting with 'homing-jax list'")


COMMANDS = readme_commands()
QUICK = ("homing-jax list", "homing-jax show", "homing-jax render", "homing-jax rollout")


def _argv(cmd: str) -> list[str]:
    return [sys.executable, "-m", "homing_jax.cli", *shlex.split(cmd)[1:]]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("readme")
    (d / "train").symlink_to(ROOT / "train")
    (d / "benchmarks").symlink_to(ROOT / "benchmarks")
    return d


def _env(cmd: str = "") -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
    if cmd.startswith("homing-jax rollout"):
        # the rollout runs its program twice (64 robots x 60 moves): XLA backend level 1, not
        # the suite's 0, which compiles it faster but runs it about 3x slower (22 s against
        # 29 s on 2 cores)
        flags = env.get("XLA_FLAGS", "").replace("optimization_level=0", "optimization_level=1")
        env["XLA_FLAGS"] = flags
    return env


def test_the_block_has_the_commands_the_readme_describes():
    verbs = [shlex.split(c)[1] for c in COMMANDS]
    assert verbs[:5] == ["list", "show", "render", "rollout", "train"]
    assert {"sweep", "eval", "bench"} <= set(verbs)


@pytest.mark.parametrize("cmd", [c for c in COMMANDS if c.startswith(QUICK)])
def test_quick_command_runs_to_the_end(cmd, workdir):
    p = subprocess.run(_argv(cmd), cwd=workdir, env=_env(cmd), capture_output=True, text=True,
                       timeout=600)  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    assert "Traceback" not in p.stderr
    if " render " in f" {cmd} ":
        out = workdir / shlex.split(cmd)[shlex.split(cmd).index("--out") + 1]
        assert out.stat().st_size > 10_000  # a PNG of four panels
    if cmd.startswith("homing-jax show"):
        assert "learner.gamma" in p.stdout
    if cmd.startswith("homing-jax list"):
        assert "room10_partitions" in p.stdout and "dqn_room8_table1" in p.stdout


def _until_started(cmd: str, cwd: Path, limit_s: float = 300.0) -> str:
    """Run ``cmd`` until it starts compiling (or prints a JSON line); the output so far."""
    p = subprocess.Popen(_argv(cmd), cwd=cwd, env=_env(), stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)  # fmt: skip
    seen: list[str] = []
    t0 = time.monotonic()
    try:
        assert p.stdout is not None
        for line in p.stdout:
            seen.append(line)
            if line.startswith(("compiling", "{")) or time.monotonic() - t0 > limit_s:
                break
    finally:
        p.terminate()
        p.wait(timeout=60)
    return "".join(seen)


@pytest.mark.parametrize(
    "cmd", [c for c in COMMANDS if not c.startswith(QUICK + ("homing-jax eval",))]
)
def test_long_command_is_accepted_as_written(cmd, workdir):
    if "--resume" in cmd:  # resumes the run that the command before it started
        run = Path(shlex.split(cmd)[shlex.split(cmd).index("--out") + 1])
        if not (workdir / run / "spec.toml").exists():  # this test alone: start it first
            _until_started(cmd.replace(" --resume", ""), workdir)
    out = _until_started(cmd, workdir)
    assert "error" not in out.lower() and "Traceback" not in out, out[-2000:]
    assert re.search(r"^(compiling|\{)", out, re.M), out[-2000:]
