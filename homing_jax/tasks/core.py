"""The functional environment protocol every task follows, and the MJX robot-task base.

An environment is bound to its *static* config when it is built (shapes, scene, sensors,
reward name); everything traced is an argument:

    state, ts = env.reset(key, hyper, model)
    state, ts = env.step(key, state, action, hyper, model)

``model`` is the ``mjx.Model`` (so per-env layouts or randomised physics are ``in_axes``),
``hyper`` the task's traced parameters. Both functions are written for one robot: batch with
``jax.vmap`` and jit at the entry point. ``step`` resets finished episodes itself (cheap
autoreset: a new spawn is drawn every step and selected with ``jnp.where``); the returned
``Timestep.obs`` is then the first observation of the new episode and ``Timestep.final_obs`` the
last one of the old, which a learner needs to bootstrap a truncated episode.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import jax
import jax.numpy as jnp
from flax import struct
from mujoco import mjx

from homing_jax.learners.base import ObsSpec
from homing_jax.sim.robot import DriveStatic, drive
from homing_jax.sim.scene import Scene

Array = jax.Array


@struct.dataclass
class Timestep:
    """What an env returns each step.

    Attributes:
        obs: observation after the step (first obs of a new episode when one ended).
        reward: float32 reward of the transition.
        terminated: the episode reached a terminal state (no bootstrap).
        truncated: the episode hit its step limit (bootstrap from ``final_obs``).
        final_obs: observation reached by the step, before any reset.
        metrics: named float32 scalars (``reward/<term>``, ``collision``, ``success``, ...).
    """

    obs: Any
    reward: Array
    terminated: Array
    truncated: Array
    final_obs: Any
    metrics: dict[str, Array]

    @property
    def done(self) -> Array:
        """Episode ended (terminated or truncated)."""
        return self.terminated | self.truncated


@struct.dataclass
class EnvState:
    """State of one robot env.

    Attributes:
        data: the MJX data.
        task: the task's own state pytree (target, previous distance, ...).
        step: moves taken in the current episode.
        episode_return: sum of rewards so far in the episode.
    """

    data: mjx.Data
    task: Any
    step: Array
    episode_return: Array


class Env(Protocol):
    """The functional env protocol (see the module docstring)."""

    num_actions: int
    obs_spec: ObsSpec

    def default_hyper(self) -> Any: ...

    def reset(self, key: Array, hyper: Any, model: mjx.Model) -> tuple[EnvState, Timestep]: ...

    def step(
        self, key: Array, state: EnvState, action: Array, hyper: Any, model: mjx.Model
    ) -> tuple[EnvState, Timestep]: ...


@dataclasses.dataclass(frozen=True)
class RobotTaskStatic:
    """Static config shared by robot tasks.

    Attributes:
        max_steps: moves per episode before truncation.
        drive: physics substeps per move.
    """

    max_steps: int = 60
    drive: DriveStatic = DriveStatic()

    def __post_init__(self):
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")


def tree_where(cond: Array, a: Any, b: Any) -> Any:
    """Leafwise ``jnp.where(cond, a, b)`` over two pytrees of the same structure."""
    return jax.tree.map(lambda x, y: jnp.where(cond, x, y), a, b)


class RobotTask:
    """Base of the MJX differential-drive tasks.

    Subclasses set ``num_actions`` and ``obs_spec`` and implement pure hooks:

    * ``default_hyper() -> hyper`` with a ``drive`` (:class:`DriveHyper`) field;
    * ``command(action, hyper) -> (v_m_s, w_rad_s)``;
    * ``spawn(key, hyper, model, data) -> (data, task_state)`` -- a fresh episode; only qpos
      and mocap need setting, kinematics is run afterwards;
    * ``observe(key, model, data, task_state, hyper) -> obs``;
    * ``judge(state, data, task_state, action, collided, hyper, model) ->
      (task_state, reward, terminated, metrics)`` (``model`` is the traced model, so per-env
      layouts are judged in their own geometry).
    """

    num_actions: int
    obs_spec: ObsSpec

    def __init__(self, scene: Scene, static: RobotTaskStatic):
        self.scene = scene
        self.info = scene.info
        self.static = static
        # A template Data built once on the host: reset fills it rather than building one
        # inside the trace (make_data on a batched model would not vmap).
        self._data0 = mjx.make_data(scene.mjx_model)

    def default_hyper(self) -> Any:
        raise NotImplementedError

    def command(self, action: Array, hyper: Any) -> tuple[Array, Array]:
        raise NotImplementedError

    def spawn(self, key, hyper, model, data) -> tuple[mjx.Data, Any]:
        raise NotImplementedError

    def observe(self, key, model, data, task_state, hyper) -> Any:
        raise NotImplementedError

    def judge(self, state, data, task_state, action, collided, hyper, model):
        raise NotImplementedError

    def _fresh(self, key: Array, hyper: Any, model: mjx.Model) -> tuple[mjx.Data, Any]:
        data, task = self.spawn(key, hyper, model, self._data0)
        return mjx.kinematics(model, data), task

    def reset(self, key: Array, hyper: Any, model: mjx.Model) -> tuple[EnvState, Timestep]:
        """Start an episode. Returns the state and a Timestep with zero reward and metrics."""
        k_spawn, k_obs = jax.random.split(key)
        data, task = self._fresh(k_spawn, hyper, model)
        obs = self.observe(k_obs, model, data, task, hyper)
        state = EnvState(data=data, task=task, step=jnp.int32(0), episode_return=jnp.float32(0))
        # the metrics of step(), zeroed, so reset and step Timesteps share one pytree structure
        shapes = jax.eval_shape(lambda: self.step(key, state, jnp.int32(0), hyper, model)[1])
        metrics = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes.metrics)
        zero = jnp.float32(0.0)
        return state, Timestep(obs, zero, jnp.bool_(False), jnp.bool_(False), obs, metrics)

    def _advance(self, key, state, action, hyper, model):
        """Physics and judgement of one move, without reset."""
        k_drive, _ = jax.random.split(key)
        v, w = self.command(action, hyper)
        data, collided = drive(
            k_drive, model, state.data, v, w, self.info, self.static.drive, hyper.drive
        )
        task, reward, terminated, metrics = self.judge(
            state, data, state.task, action, collided, hyper, model
        )
        metrics = {"collision": collided.astype(jnp.float32), **metrics}
        return data, task, reward.astype(jnp.float32), metrics, terminated

    def step(
        self, key: Array, state: EnvState, action: Array, hyper: Any, model: mjx.Model
    ) -> tuple[EnvState, Timestep]:
        """One move, then an automatic reset if the episode ended (see module docstring)."""
        k_adv, k_reset, k_obs, k_obs0 = jax.random.split(key, 4)
        data, task, reward, metrics, terminated = self._advance(k_adv, state, action, hyper, model)
        n = state.step + 1
        truncated = (n >= self.static.max_steps) & ~terminated
        done = terminated | truncated
        final_obs = self.observe(k_obs, model, data, task, hyper)
        ep_return = state.episode_return + reward
        metrics = {
            **metrics,
            "episode_done": done.astype(jnp.float32),
            "episode_return": jnp.where(done, ep_return, 0.0),
            "episode_length": jnp.where(done, n, 0).astype(jnp.float32),
        }
        data0, task0 = self._fresh(k_reset, hyper, model)
        obs0 = self.observe(k_obs0, model, data0, task0, hyper)
        new = EnvState(
            data=tree_where(done, data0, data),
            task=tree_where(done, task0, task),
            step=jnp.where(done, 0, n).astype(jnp.int32),
            episode_return=jnp.where(done, 0.0, ep_return).astype(jnp.float32),
        )
        obs = tree_where(done, obs0, final_obs)
        return new, Timestep(obs, reward, terminated, truncated, final_obs, metrics)
