"""Batched rollouts: write for one robot, vmap once, scan over time.

``make_rollout`` builds a jitted function that resets ``n_envs`` robots and runs ``n_steps``
moves with a given policy; it returns the stacked Timesteps, poses and target positions, for
throughput checks, pictures and evaluation.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from homing_jax.sim import robot
from homing_jax.tasks.core import RobotTask

Array = jax.Array
Policy = Callable[[Array, Any], Array]  # (key, obs) -> action, for one robot


def random_policy(num_actions: int) -> Policy:
    """A uniform random policy over ``num_actions`` actions."""
    return lambda key, obs: jax.random.randint(key, (), 0, num_actions)


def make_rollout(env: RobotTask, n_envs: int, n_steps: int, policy: Policy | None = None):
    """Build ``rollout(key, hyper, model) -> (timesteps, poses, targets)``, jitted.

    Args:
        env: a robot task.
        n_envs: robots simulated in parallel (vmapped).
        n_steps: moves per robot (``lax.scan``).
        policy: per-robot ``(key, obs) -> action``; uniform random when None.

    Returns:
        A jitted function. ``timesteps`` leaves have shape ``[n_steps, n_envs, ...]``;
        ``poses`` is ``[n_steps + 1, n_envs, 3]`` (x, y, yaw), starting with the reset pose;
        ``targets`` is ``[n_steps + 1, n_envs, 2]``: the x, y of the scene's target (its mocap
        body, where the task's spawn put it) in the state of each pose, so every episode's
        sampled target can be drawn beside its path.
    """
    if n_envs < 1 or n_steps < 1:
        raise ValueError(f"n_envs and n_steps must be >= 1, got {n_envs}, {n_steps}")
    policy = policy or random_policy(env.num_actions)
    info = env.info

    def one_step(hyper, model, state, ts, key):
        k_act, k_env = jax.random.split(key)
        action = policy(k_act, ts.obs)
        state, ts = env.step(k_env, state, action, hyper, model)
        return state, ts

    def target_of(data):  # [n_envs, 2]: the target body's mocap position
        return data.mocap_pos[:, info.target_mocap, :2]

    batched_step = jax.vmap(one_step, (None, None, 0, 0, 0))
    batched_reset = jax.vmap(env.reset, (0, None, None))

    def rollout(key, hyper, model):
        k0, k_run = jax.random.split(key)
        state, ts = batched_reset(jax.random.split(k0, n_envs), hyper, model)
        pose0 = jax.vmap(robot.pose, (0, None))(state.data, info)
        target0 = target_of(state.data)

        def scan_step(carry, k):
            state, ts = carry
            state, ts = batched_step(hyper, model, state, ts, jax.random.split(k, n_envs))
            pose = jax.vmap(robot.pose, (0, None))(state.data, info)
            return (state, ts), (ts, pose, target_of(state.data))

        keys = jax.random.split(k_run, n_steps)
        _, (tss, poses, targets) = jax.lax.scan(scan_step, (state, ts), keys)
        poses = jnp.concatenate([pose0[None], poses], axis=0)
        return tss, poses, jnp.concatenate([target0[None], targets], axis=0)

    return jax.jit(rollout)
