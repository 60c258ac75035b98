"""Both directions between our env protocol and gymnax's (the JAX RL ecosystem's) env API.

* :class:`GymnaxEnv` -- one of our tasks seen as a gymnax environment, so external algorithms
  (rejax, purejaxrl, ...) train on it::

      env = GymnaxEnv(make_homing("room8", obs="state"))
      params = env.default_params                      # GymnaxParams(hyper, model)
      obs, state = env.reset(key, params)
      obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)

  Like gymnax (1.x), ``reset``/``step`` are written for one environment (``jax.vmap`` them for
  a batch: :func:`batched` does it), ``step`` resets a finished episode in the same call (``obs``
  is then the new episode's first observation, ``info["final_observation"]`` the last one
  reached), and ``action_space``/``observation_space`` return ``gymnax.environments.spaces``
  objects. gymnax itself is imported only by the two space methods.

* :func:`legacy_step_api` -- the same env with gymnax 0.0.x's five-tuple
  ``(obs, state, reward, done, info)``: what rejax 0.1.3 unpacks (it predates gymnax 1.0).

* :class:`GymnaxTask` -- a gymnax environment seen as one of our tasks (``reset(key, hyper,
  model)``/``step(key, state, action, hyper, model)`` returning :class:`Timestep`, ``next_step``
  autoreset), so the generic trainer and our learners run on e.g. gymnax's CartPole-v1; its
  ``evaluate`` runs greedy episodes of a :class:`~homing_jax.types.EvalPolicy`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from homing_jax.tasks.core import Timestep, tree_where
from homing_jax.types import EvalPolicy, ObsSpec

Array = jax.Array


# -- our task as a gymnax environment ---------------------------------------------------------


@struct.dataclass
class GymnaxParams:
    """gymnax-style ``EnvParams`` of a wrapped task: its traced hyper and its ``mjx.Model``.

    ``max_steps_in_episode`` is the task's static episode length (gymnax's field name).
    """

    hyper: Any
    model: Any
    max_steps_in_episode: int = struct.field(pytree_node=False, default=0)


class GymnaxEnv:
    """A task of ours behind gymnax's ``Environment`` API (see the module docstring).

    Args:
        task: follows the env protocol (``tasks/core.py``).
        model: the ``mjx.Model`` to step (default: the task's scene model, None without one).
    """

    def __init__(self, task: Any, model: Any = None):
        self.task = task
        if model is None and getattr(task, "scene", None) is not None:
            model = task.scene.mjx_model
        self._model = model
        static = getattr(task, "static", None)
        self._max_steps = int(getattr(static, "max_steps", 0) or 0)
        self._same_step = getattr(static, "autoreset", "next_step") == "same_step"

    @property
    def name(self) -> str:
        """Environment name (gymnax API)."""
        return f"homing_jax.{type(self.task).__name__}"

    @property
    def num_actions(self) -> int:
        """Number of discrete actions (gymnax API)."""
        return int(self.task.num_actions)

    @property
    def default_params(self) -> GymnaxParams:
        """The task's default hyper and model."""
        return GymnaxParams(self.task.default_hyper(), self._model, self._max_steps)

    def action_space(self, params: GymnaxParams | None = None):
        """``gymnax.environments.spaces.Discrete(num_actions)``."""
        from gymnax.environments import spaces

        del params
        return spaces.Discrete(self.num_actions)

    def observation_space(self, params: GymnaxParams | None = None):
        """``gymnax.environments.spaces.Box`` of the task's :class:`ObsSpec` (0..255 for uint8
        images, unbounded for floats)."""
        from gymnax.environments import spaces

        del params
        spec: ObsSpec = self.task.obs_spec
        dtype = jnp.dtype(spec.dtype)
        if jnp.issubdtype(dtype, jnp.integer):
            info = jnp.iinfo(dtype)
            return spaces.Box(int(info.min), int(info.max), tuple(spec.shape), dtype)
        return spaces.Box(-jnp.inf, jnp.inf, tuple(spec.shape), dtype)

    def reset(self, key: Array, params: GymnaxParams | None = None) -> tuple[Any, Any]:
        """``(obs, state)`` of a fresh episode."""
        params = self.default_params if params is None else params
        state, ts = self.task.reset(key, params.hyper, params.model)
        return ts.obs, state

    def step(self, key: Array, state: Any, action: Array, params: GymnaxParams | None = None):
        """One move, with gymnax's same-call autoreset.

        Returns:
            ``(obs, state, reward, terminated, truncated, info)``; ``info`` holds the task's
            metrics and ``terminated``, ``truncated``, ``final_observation``, ``discount``.
        """
        params = self.default_params if params is None else params
        k_step, k_reset = jax.random.split(key)
        action = jnp.asarray(action, jnp.int32)
        new, ts = self.task.step(k_step, state, action, params.hyper, params.model)
        done = ts.terminated | ts.truncated
        obs = ts.obs
        if not self._same_step:  # a next_step task would reset on its next call: do it now
            state0, ts0 = self.task.reset(k_reset, params.hyper, params.model)
            new = tree_where(done, state0, new)
            obs = tree_where(done, ts0.obs, ts.obs)
        info = {
            **ts.metrics,
            "terminated": ts.terminated,
            "truncated": ts.truncated,
            "final_observation": ts.final_obs,
            "discount": 1.0 - ts.terminated.astype(jnp.float32),
        }
        return obs, new, ts.reward, ts.terminated, ts.truncated, info


class _LegacyStep:
    """``env`` with gymnax 0.0.x's ``step -> (obs, state, reward, done, info)``."""

    def __init__(self, env: Any):
        self.env = env

    def __getattr__(self, name: str) -> Any:
        if name == "env":  # not set yet (copy/pickle build the object without __init__)
            raise AttributeError(name)
        return getattr(self.env, name)

    def step(self, key, state, action, params=None):
        obs, state, reward, terminated, truncated, info = self.env.step(key, state, action, params)
        return obs, state, reward, terminated | truncated, info

    def reset(self, key, params=None):
        return self.env.reset(key, params)


def legacy_step_api(env: Any) -> Any:
    """``env`` (ours or gymnax's own) with the five-tuple step of gymnax 0.0.x.

    rejax 0.1.3 unpacks ``(obs, state, reward, done, info)``; gymnax >= 1.0 returns
    ``terminated`` and ``truncated`` apart. ``done`` is their ``or`` (the old API's meaning).
    """
    return _LegacyStep(env)


def batched(env: Any, n: int):
    """``(reset, step)`` over ``n`` environments: ``reset(key, params)`` splits ``key`` ``n``
    ways; ``step(key, states, actions, params)`` likewise (params shared)."""

    def reset(key, params=None):
        return jax.vmap(env.reset, (0, None))(jax.random.split(key, n), params)

    def step(key, states, actions, params=None):
        keys = jax.random.split(key, n)
        return jax.vmap(env.step, (0, 0, 0, None))(keys, states, actions, params)

    return reset, step


# -- a gymnax environment as our task ---------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class GymnaxTaskStatic:
    """Static config of :class:`GymnaxTask` (what the trainer reads off ``task.static``).

    Attributes:
        max_steps: episode step limit (the env params' ``max_steps_in_episode``).
        autoreset: always ``"next_step"``.
    """

    max_steps: int
    autoreset: str = "next_step"


@struct.dataclass
class GymnaxTaskState:
    """State of one wrapped gymnax env (the fields of ``tasks.core.EnvState`` that apply)."""

    env_state: Any
    step: Array
    episode_return: Array
    done: Array


class GymnaxTask:
    """A gymnax environment behind our env protocol, ``next_step`` autoreset.

    The traced ``hyper`` is the gymnax ``EnvParams``; ``model`` is ignored (None from the
    trainer). Metrics: ``episode_done``, ``episode_return``, ``episode_length`` (as our tasks).

    Args:
        env: a gymnax ``Environment`` (e.g. ``gymnax.make("CartPole-v1")[0]``).
        params: its ``EnvParams`` (default ``env.default_params``).
        solved_return: the return counted as a success in ``success`` (e.g. 475 on CartPole-v1);
            None: no ``success`` metric.
    """

    capabilities = frozenset({"evaluate"})  # the task contract (homing_jax/contract.py)

    def __init__(self, env: Any, params: Any = None, solved_return: float | None = None):
        self.env = env
        self.params = env.default_params if params is None else params
        space = env.action_space(self.params)
        self.num_actions = int(space.n)
        obs_space = env.observation_space(self.params)
        self.obs_spec = ObsSpec(shape=tuple(obs_space.shape), dtype=jnp.float32)
        self.static = GymnaxTaskStatic(max_steps=int(self.params.max_steps_in_episode))
        self.solved_return = solved_return
        self.success_metric = None if solved_return is None else "success"

    def default_hyper(self) -> Any:
        """The env's ``EnvParams``."""
        return self.params

    def _metrics(self, done, ret, n):
        m = {
            "episode_done": done.astype(jnp.float32),
            "episode_return": jnp.where(done, ret, 0.0).astype(jnp.float32),
            "episode_length": jnp.where(done, n, 0).astype(jnp.float32),
        }
        if self.solved_return is not None:
            m["success"] = (done & (ret >= self.solved_return)).astype(jnp.float32)
        return m

    def reset(self, key: Array, hyper: Any, model: Any = None) -> tuple[GymnaxTaskState, Timestep]:
        """A fresh episode and its ``first`` Timestep."""
        del model
        obs, env_state = self.env.reset_env(key, hyper)
        obs = jnp.asarray(obs, jnp.float32)
        false, zero = jnp.bool_(False), jnp.float32(0.0)
        state = GymnaxTaskState(env_state, jnp.int32(0), zero, false)
        metrics = self._metrics(false, zero, jnp.int32(0))
        return state, Timestep(obs, zero, false, false, jnp.bool_(True), obs, metrics)

    def step(self, key, state: GymnaxTaskState, action, hyper, model=None):
        """One env step, or (after an episode end) the reset with ``first=True``."""
        del model
        k_step, k_reset = jax.random.split(key)
        obs1, env1, reward, terminated, _ = self.env.step_env(
            k_step, state.env_state, jnp.asarray(action, jnp.int32), hyper
        )
        obs0, env0 = self.env.reset_env(k_reset, hyper)
        reset, live = state.done, ~state.done
        n = jnp.where(reset, 0, state.step + 1).astype(jnp.int32)
        terminated = jnp.asarray(terminated, bool) & live
        truncated = live & (n >= hyper.max_steps_in_episode) & ~terminated
        reward = jnp.where(live, jnp.asarray(reward, jnp.float32), 0.0)
        ret = jnp.where(reset, 0.0, state.episode_return + reward).astype(jnp.float32)
        done = terminated | truncated
        obs = jnp.asarray(tree_where(reset, obs0, obs1), jnp.float32)
        new = GymnaxTaskState(tree_where(reset, env0, env1), n, ret, done)
        ts = Timestep(obs, reward, terminated, truncated, reset, obs, self._metrics(done, ret, n))
        return new, ts

    def evaluate(
        self, key: Array, policy: EvalPolicy, hyper: Any, model: Any = None, n_episodes: int = 100
    ) -> dict[str, Array]:
        """Greedy returns of ``n_episodes`` episodes run side by side (each to its end).

        Returns:
            ``return_mean``, ``return_min``, ``return_max``,
            ``returns`` ``[n_episodes]`` and, with ``solved_return``, ``solved_rate``.
        """
        del model
        keys = jax.random.split(key, n_episodes + 1)
        state, ts = jax.vmap(self.reset, (0, None))(keys[1:], hyper)
        pstate = policy.init(ts.obs)

        def body(c, k):
            st, ob, ps, first, ret, alive = c
            action, ps = policy.act(ps, ob, first)
            st, t = jax.vmap(self.step, (0, 0, 0, None))(
                jax.random.split(k, n_episodes), st, action, hyper
            )
            ret = ret + jnp.where(alive, t.reward, 0.0)
            alive = alive & ~(t.terminated | t.truncated)
            return (st, t.obs, ps, jnp.zeros_like(first), ret, alive), None

        zeros = jnp.zeros((n_episodes,), jnp.float32)
        carry = (state, ts.obs, pstate, ts.first, zeros, jnp.ones((n_episodes,), bool))
        steps = jax.random.split(keys[0], self.static.max_steps)
        (_, _, _, _, ret, _), _ = jax.lax.scan(body, carry, steps)
        out = {
            "return_mean": jnp.mean(ret),
            "return_min": jnp.min(ret),
            "return_max": jnp.max(ret),
            "returns": ret,
        }
        if self.solved_return is not None:
            out["solved_rate"] = jnp.mean(ret >= self.solved_return)
        return out


def cartpole_task(solved_return: float = 475.0) -> GymnaxTask:
    """gymnax's CartPole-v1 (500 steps, reward 1 per step) as a :class:`GymnaxTask`."""
    import gymnax

    env, params = gymnax.make("CartPole-v1")
    return GymnaxTask(env, params, solved_return=solved_return)
