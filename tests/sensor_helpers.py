"""Helpers shared by the tests: cheap compiles for small programs, posed robots."""

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

# Low XLA backend optimisation: about half the compile time of an MJX program on CPU, for a
# slower run. Meant for programs the tests run for a few steps only (never a training run).
QUICK = {"xla_backend_optimization_level": 0}


def quick_jit(fn, *args):
    """Compile for tiny test arrays (low XLA optimisation: half the compile time)."""
    return jax.jit(fn).lower(*args).compile(QUICK)


def jit_quick(fn=None, **kwargs):
    """``jax.jit`` with the low-optimisation compile of :func:`quick_jit` (a decorator too);
    it keeps jit's cache, so ``_cache_size`` checks still work."""
    if fn is None:
        return functools.partial(jit_quick, **kwargs)
    return jax.jit(fn, compiler_options=QUICK, **kwargs)


def posed_data(scene, poses):
    """Batched mjx.Data with the robot at each ``(x, y, yaw)`` (C kinematics, then stacked)."""
    m, out = scene.mj_model, []
    for x, y, yaw in poses:
        d = mujoco.MjData(m)
        a = scene.info.qpos_adr
        d.qpos[a : a + 7] = [x, y, 0.0, np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        mujoco.mj_forward(m, d)
        out.append(mjx.put_data(m, d))
    return jax.tree.map(lambda *xs: jnp.stack(xs), *out)
