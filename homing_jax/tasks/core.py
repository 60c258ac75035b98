"""The functional environment protocol every task follows, and the MJX robot-task base.

An environment is bound to its *static* config when it is built (shapes, scene, sensors,
reward name); everything traced is an argument:

    state, ts = env.reset(key, hyper, model)
    state, ts = env.step(key, state, action, hyper, model)

``model`` is the ``mjx.Model`` (so per-env layouts or randomised physics are ``in_axes``),
``hyper`` the task's traced parameters. Both functions are written for one robot: batch with
``jax.vmap`` and jit at the entry point.

Autoreset. ``step`` resets finished episodes itself, in one of two modes (the static
``autoreset``, named as in Gymnasium's vector envs); a new spawn is drawn every step and selected
with ``jnp.where`` (cheap pure functions, no branch):

* ``"next_step"`` (default): the step that ends an episode returns the observation it reached
  (``obs`` and ``final_obs`` are the same frame) and leaves the state marked ``done``; the *next*
  call ignores its action, starts the new episode and returns its first observation with
  ``first=True``, zero reward, no flags and zeroed metrics. Every call renders its sensors
  exactly once, on the state it returns: under ``vmap`` both sides of a ``jnp.where`` run, so
  rendering before selecting would render twice. The price is one call per episode that is no
  transition (a consumer skips a Timestep with ``first & ~done``; see ``learners/replay.py``).
* ``"same_step"``: the step that ends an episode already returns the first observation of the
  next one in ``obs`` and the one it reached in ``final_obs`` (for bootstrapping a truncated
  episode). Every call is a transition, but needs two observations per call -- two sensor
  renders under ``vmap``. Kept for consumers that pair consecutive Timesteps blindly (the
  facing task's trainers).

In both modes the judge and the observation share one render: :meth:`RobotTask.sense` returns
the observation and the raw readings (``Sensed``) and :meth:`RobotTask.judge` receives them.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import jax
import jax.numpy as jnp
from flax import struct
from mujoco import mjx

from homing_jax.sim.robot import DriveStatic, drive, kinematics
from homing_jax.sim.scene import Scene
from homing_jax.types import ObsSpec

Array = jax.Array

AUTORESET_MODES = ("next_step", "same_step")


@struct.dataclass
class Timestep:
    """What an env returns each call (see the module docstring for the two autoreset modes).

    Attributes:
        obs: observation the learner acts on next. ``next_step``: the one the call reached
            (the last of its episode when ``done``, the first of a new one when ``first``);
            ``same_step``: the first of the new episode when the call ended one.
        reward: float32 reward of the transition (0 when ``first``).
        terminated: the episode reached a terminal state (no bootstrap).
        truncated: the episode hit its step limit (bootstrap from ``final_obs``).
        first: ``obs`` is the first observation of an episode. True from ``reset``; from
            ``step`` on a ``next_step`` autoreset call (no transition: the action was ignored,
            reward, flags and metrics are zero) or, in ``same_step``, on the call that ended
            the previous episode. A call is a transition of the MDP unless ``first & ~done``.
        final_obs: observation the call reached, before any reset: the frame a truncated
            transition bootstraps from (``next_step``: always ``obs``, no extra render).
        metrics: named float32 scalars (``reward/<term>``, ``collision``, ``success``, ...).
    """

    obs: Any
    reward: Array
    terminated: Array
    truncated: Array
    first: Array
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
        done: the last call ended the episode, so the next one resets (``next_step``
            autoreset; always False with ``same_step``).
    """

    data: mjx.Data
    task: Any
    step: Array
    episode_return: Array
    done: Array


@struct.dataclass
class Sensed:
    """Everything the sensors produced for one state, computed once per call.

    Attributes:
        obs: the observation.
        readings: task-specific raw readings the judge uses (e.g. target in sight, lidar
            ranges); ``None`` when the judge needs only ``obs``.
    """

    obs: Any
    readings: Any = None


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
        autoreset: ``"next_step"`` (one sensor render per call) or ``"same_step"`` (two); see
            the module docstring.
    """

    max_steps: int = 60
    drive: DriveStatic = DriveStatic()
    autoreset: str = "next_step"

    def __post_init__(self):
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        if self.autoreset not in AUTORESET_MODES:
            raise ValueError(
                f"unknown autoreset '{self.autoreset}'; known: {', '.join(AUTORESET_MODES)}"
            )


def tree_where(cond: Array, a: Any, b: Any) -> Any:
    """Leafwise ``jnp.where(cond, a, b)`` over two pytrees of the same structure."""
    return jax.tree.map(lambda x, y: jnp.where(cond, x, y), a, b)


def _zeros_like(tree: Any) -> Any:
    return jax.tree.map(jnp.zeros_like, tree)


class RobotTask:
    """Base of the MJX differential-drive tasks.

    Subclasses set ``num_actions`` and ``obs_spec`` and implement pure hooks:

    * ``default_hyper() -> hyper`` with a ``drive`` (:class:`DriveHyper`) field;
    * ``command(action, hyper) -> (v_m_s, w_rad_s)``;
    * ``spawn(key, hyper, model, data) -> (data, task_state)`` -- a fresh episode; only qpos
      and mocap need setting, kinematics is run afterwards;
    * ``sense(key, model, data, task_state, hyper) -> Sensed`` -- render every sensor of the
      state once: the observation and the readings the judge needs;
    * ``judge(state, data, task_state, action, collided, sensed, hyper, model) ->
      (task_state, reward, terminated, metrics)`` -- ``sensed`` is what ``sense`` returned for
      ``data`` (never render again here); ``model`` is the traced model, so per-env layouts
      are judged in their own geometry.

    ``move(key, model, data, action, hyper) -> (data, collided)`` drives the command for one
    control period; override it for other motion (the facing task settles after turning).
    """

    num_actions: int
    obs_spec: ObsSpec
    # the task contract (homing_jax/contract.py): declared capabilities and metric names
    capabilities: frozenset[str] = frozenset({"scene"})
    success_metric: str | None = "success"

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

    def sense(self, key, model, data, task_state, hyper) -> Sensed:
        raise NotImplementedError

    def judge(self, state, data, task_state, action, collided, sensed, hyper, model):
        raise NotImplementedError

    def observe(self, key, model, data, task_state, hyper) -> Any:
        """The observation of ``data`` alone (``sense(...).obs``)."""
        return self.sense(key, model, data, task_state, hyper).obs

    def move(self, key, model, data, action, hyper) -> tuple[mjx.Data, Array]:
        """Hold the action's command for one control period: ``(data, collided)``."""
        v, w = self.command(action, hyper)
        return drive(key, model, data, v, w, self.info, self.static.drive, hyper.drive)

    def _fresh(self, key: Array, hyper: Any, model: mjx.Model) -> tuple[mjx.Data, Any]:
        data, task = self.spawn(key, hyper, model, self._data0)
        return kinematics(model, data), task

    def next_spawn(self, key: Array, hyper: Any, model: mjx.Model, ended: Any):
        """``(data, task_state)`` of the episode that follows one whose last task state was
        ``ended`` (after kinematics). The default draws a fresh spawn; a task may start again
        where the ended episode started (the homing task after a collision)."""
        return self._fresh(key, hyper, model)

    def _respond(self, key, state, data, task, action, collided, hyper, model):
        """Sense ``data`` once and judge it: ``(sensed, task, reward, terminated, metrics)``."""
        sensed = self.sense(key, model, data, task, hyper)
        task, reward, terminated, metrics = self.judge(
            state, data, task, action, collided, sensed, hyper, model
        )
        metrics = {"collision": collided.astype(jnp.float32), **metrics}
        return sensed, task, reward.astype(jnp.float32), terminated, metrics

    @staticmethod
    def _episode_metrics(metrics, done, episode_return, n):
        return {
            **metrics,
            "episode_done": done.astype(jnp.float32),
            "episode_return": jnp.where(done, episode_return, 0.0).astype(jnp.float32),
            "episode_length": jnp.where(done, n, 0).astype(jnp.float32),
        }

    def reset(self, key: Array, hyper: Any, model: mjx.Model) -> tuple[EnvState, Timestep]:
        """Start an episode. Returns the state and a ``first`` Timestep with zero reward and
        metrics (judged once on the fresh state, without a second render or a traced step,
        so reset and step Timesteps share one pytree structure)."""
        k_spawn, k_sense = jax.random.split(key)
        data, task = self._fresh(k_spawn, hyper, model)
        false, zero = jnp.bool_(False), jnp.float32(0.0)
        state = EnvState(data=data, task=task, step=jnp.int32(0), episode_return=zero, done=false)
        sensed, _, _, _, metrics = self._respond(
            k_sense, state, data, task, jnp.int32(0), false, hyper, model
        )
        metrics = _zeros_like(self._episode_metrics(metrics, false, zero, jnp.int32(0)))
        ts = Timestep(sensed.obs, zero, false, false, jnp.bool_(True), sensed.obs, metrics)
        return state, ts

    def step(
        self, key: Array, state: EnvState, action: Array, hyper: Any, model: mjx.Model
    ) -> tuple[EnvState, Timestep]:
        """One move (or, after a ``next_step`` episode end, the reset); see module docstring."""
        if self.static.autoreset == "same_step":
            return self._step_same(key, state, action, hyper, model)
        return self._step_next(key, state, action, hyper, model)

    def _step_next(self, key, state, action, hyper, model):
        """``next_step`` autoreset: choose the data first (moved, or fresh after an episode
        end), then sense the chosen data once, so obs, reward and final_obs share one render."""
        k_move, k_spawn, k_sense = jax.random.split(key, 3)
        reset = state.done
        live = ~reset
        moved, collided = self.move(k_move, model, state.data, action, hyper)
        fresh, task0 = self.next_spawn(k_spawn, hyper, model, state.task)
        data = tree_where(reset, fresh, moved)
        task_in = tree_where(reset, task0, state.task)
        sensed, task, reward, terminated, metrics = self._respond(
            k_sense, state, data, task_in, action, collided & live, hyper, model
        )
        # a reset call is no transition: its judgement of the fresh spawn is discarded
        reward = jnp.where(live, reward, 0.0)
        terminated = terminated & live
        metrics = tree_where(live, metrics, _zeros_like(metrics))
        n = jnp.where(reset, 0, state.step + 1).astype(jnp.int32)
        truncated = live & (n >= self.static.max_steps) & ~terminated
        done = terminated | truncated
        ep_return = jnp.where(reset, 0.0, state.episode_return + reward).astype(jnp.float32)
        new = EnvState(
            data=data,
            task=tree_where(reset, task0, task),
            step=n,
            episode_return=ep_return,
            done=done,
        )
        metrics = self._episode_metrics(metrics, done, ep_return, n)
        obs = sensed.obs
        return new, Timestep(obs, reward, terminated, truncated, reset, obs, metrics)

    def _step_same(self, key, state, action, hyper, model):
        """``same_step`` autoreset: sense the moved data (obs reached, shared with the judge),
        then sense a fresh spawn for the envs that ended -- the second render of this mode."""
        k_move, k_spawn, k_sense, k_sense0 = jax.random.split(key, 4)
        moved, collided = self.move(k_move, model, state.data, action, hyper)
        sensed, task, reward, terminated, metrics = self._respond(
            k_sense, state, moved, state.task, action, collided, hyper, model
        )
        n = state.step + 1
        truncated = (n >= self.static.max_steps) & ~terminated
        done = terminated | truncated
        ep_return = state.episode_return + reward
        metrics = self._episode_metrics(metrics, done, ep_return, n)
        fresh, task0 = self.next_spawn(k_spawn, hyper, model, task)
        obs0 = self.observe(k_sense0, model, fresh, task0, hyper)
        new = EnvState(
            data=tree_where(done, fresh, moved),
            task=tree_where(done, task0, task),
            step=jnp.where(done, 0, n).astype(jnp.int32),
            episode_return=jnp.where(done, 0.0, ep_return).astype(jnp.float32),
            done=jnp.bool_(False),
        )
        obs = tree_where(done, obs0, sensed.obs)
        return new, Timestep(obs, reward, terminated, truncated, done, sensed.obs, metrics)
