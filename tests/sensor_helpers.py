"""Helpers shared by the sensor tests."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx


def quick_jit(fn, *args):
    """Compile for tiny test arrays (low XLA optimisation: half the compile time)."""
    return jax.jit(fn).lower(*args).compile({"xla_backend_optimization_level": 0})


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
