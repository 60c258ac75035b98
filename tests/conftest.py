"""Test setup: CPU only, shared compiled functions."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=4")

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def room8():
    from homing_jax.sim.scene import load_scene

    return load_scene("room8")


@pytest.fixture(scope="session")
def homing_env():
    from homing_jax.tasks.homing import make_homing

    return make_homing("room8", obs="state", reward="simple")
