"""Test setup: CPU only, shared compiled functions."""

import os
from importlib.metadata import version


def _xla_flags() -> str:
    flags = ["--xla_force_host_platform_device_count=4"]
    # XLA:CPU's older (LLVM IR) fusion emitters compile the MJX programs of these tests about
    # a third faster than the default MLIR emitters (a chunk of the DQN homing trainer: 19 s
    # against 29 s on 2 cores) and run them about as fast. A jaxlib without the flag would
    # abort on it, so it is passed only to the pinned series.
    if version("jaxlib").startswith("0.10."):
        flags.append("--xla_cpu_use_fusion_emitters=false")
    # Every program of the suite compiles at XLA backend optimisation 0 (what ``jit_quick``
    # asks for one program): the suite runs tiny programs for a few chunks, so compiling them
    # is most of its time. Measured on 2 cores with the cache empty, six of the heaviest files
    # (37 tests): 3:39 at the default level, 3:05 at 0.
    flags.append("--xla_backend_optimization_level=0")
    return " ".join(flags)


os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("XLA_FLAGS", _xla_flags())


def _compile_cache() -> None:
    # The CLI's persistent compilation cache for the suite too (homing_jax.io.console: the
    # user cache folder, or HOMING_JAX_CACHE_DIR): a rerun loads the MJX programs an earlier
    # run compiled instead of compiling them again. HOMING_JAX_NO_CACHE=1 turns it off.
    from homing_jax.io.console import enable_compilation_cache

    enable_compilation_cache()


_compile_cache()

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def room8():
    from homing_jax.sim.scene import load_scene

    return load_scene("room8")


@pytest.fixture(scope="session")
def homing_env():
    from homing_jax.tasks.homing import make_homing

    return make_homing("room8", obs="state", reward="simple")
