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


# HOMING_JAX_SUITE_PROFILE=<folder>: each worker writes one JSON line per test with the seconds
# it spent tracing, lowering and compiling (XLA) and its persistent-cache hits and misses, so
# ``benchmarks/suite_profile.py`` can tell where the suite's time goes. Off by default.
_PROFILE_DIR = os.environ.get("HOMING_JAX_SUITE_PROFILE")
if _PROFILE_DIR:
    import json
    import time

    from jax._src import monitoring

    _acc: dict = {}
    _EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "trace_s",
               "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
               "/jax/core/compile/backend_compile_duration": "compile_s"}  # fmt: skip

    def _on_duration(event, duration, **_):
        if event in _EVENTS:
            _acc[_EVENTS[event]] = _acc.get(_EVENTS[event], 0.0) + duration
            if event.endswith("backend_compile_duration"):
                _acc["compiles"] = _acc.get("compiles", 0) + 1

    def _on_event(event, **_):
        for name in ("cache_hits", "cache_misses"):
            if event.endswith(name):
                _acc[name] = _acc.get(name, 0) + 1

    monitoring.register_event_duration_secs_listener(_on_duration)
    monitoring.register_event_listener(_on_event)

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(item, nextitem):
        _acc.clear()
        t0 = time.perf_counter()
        yield
        row = {"test": item.nodeid, "wall_s": time.perf_counter() - t0, **_acc}
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        os.makedirs(_PROFILE_DIR, exist_ok=True)
        with open(os.path.join(_PROFILE_DIR, f"{worker}.jsonl"), "a") as f:
            f.write(json.dumps(row) + "\n")
