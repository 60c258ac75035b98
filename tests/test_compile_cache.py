"""The CLI's persistent compilation cache: where it lives, and the switches that turn it off.

Each case runs the CLI in a fresh process (JAX's cache setting is per process) with its own
``XDG_CACHE_HOME``.
"""

import json
import os
import subprocess
import sys

import pytest

_PROBE = """
import json, sys
import jax
from homing_jax.cli import main
main(sys.argv[1:])
# a program that compiles in milliseconds: kept too (JAX's own threshold is 1 s)
jax.jit(lambda x: x * 2 + 1)(jax.numpy.arange(3.0)).block_until_ready()
print(json.dumps({"dir": jax.config.jax_compilation_cache_dir}))
"""


def _probe(tmp_path, *args, **env):
    e = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(("HOMING_JAX_", "JAX_COMP", "JAX_PERSISTENT"))
    }
    e.update(XDG_CACHE_HOME=str(tmp_path), JAX_PLATFORMS="cpu", **env)
    out = subprocess.run([sys.executable, "-c", _PROBE, *args, "list"], env=e,
                         capture_output=True, text=True, timeout=120, check=True)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])["dir"]


def _entries(path) -> list[str]:
    return sorted(os.listdir(path)) if os.path.isdir(path) else []


def test_cache_on_by_default_under_xdg_cache_home(tmp_path):
    used = _probe(tmp_path)
    assert used == str(tmp_path / "homing_jax" / "jax")
    assert _entries(used), "the small compiled program was not written to the cache"


def test_a_threshold_set_by_the_user_is_kept(tmp_path):
    used = _probe(tmp_path, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="60")
    assert used == str(tmp_path / "homing_jax" / "jax")
    assert not _entries(used), "a program under the user's 60 s threshold was stored"


@pytest.mark.parametrize(
    "args, env", [(("--no-compile-cache",), {}), ((), {"HOMING_JAX_NO_CACHE": "1"})]
)
def test_switches_turn_the_cache_off(tmp_path, args, env):
    assert _probe(tmp_path, *args, **env) in (None, "")
    assert not _entries(tmp_path / "homing_jax" / "jax")
