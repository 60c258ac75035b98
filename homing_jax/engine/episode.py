"""Greedy episodes of a trained policy, recorded frame by frame (for videos), and their GIF.

    frames = record_episodes(trainer, learner_state, n_episodes=2)   # host arrays, per episode

(a run directory's GIF, ``write_episode_gif``, is the launcher's: ``launch/episode_gif.py``)

One *frame* per observation: the first of an episode and one after each move, so an episode of
``m`` moves has ``m + 1`` frames. Each holds the robot's pose, the observation, what the camera
sees (when the task has one), the learner's Q-values of that observation and the action taken
from it (-1 on the last frame). Episodes run side by side, each to its end (``terminated`` or
``truncated``): the task is stepped with a ``next_step`` autoreset, so the state an episode ends
in is still there to draw. This module sits in the engine because it needs both the task and
the learner (Q-values); the drawing is ``io/video.py``'s.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from homing_jax.engine.loop import as_arrays
from homing_jax.sim.robot import pose as robot_pose


@dataclasses.dataclass
class Episode:
    """One recorded greedy episode (host arrays, ``F = moves + 1`` frames).

    Attributes:
        pose: ``[F, 3]`` x_m, y_m, yaw_rad after each move (frame 0: the spawn).
        obs: ``[F, *obs_shape]`` observations.
        view: ``[F, H, W, 3]`` camera frames in [0, 1], or None (no camera on the task).
        q: ``[F, num_actions]`` Q-values of each observation.
        action: ``[F]`` action taken from the frame (-1 on the last).
        reward: ``[F]`` reward of the move that led to the frame (0 on the first).
        terminated: whether the episode ended in a terminal state (else truncated).
        ret: the episode's return.
        allowed: ``[num_actions]`` bool, the actions the learner may take (its
            ``action_mask``: DSOM-Q's developmental mask before its motor growth), or None
            (every action; the learner declares no mask). The learner does not learn during
            the episodes, so the mask holds for every frame.
        target: ``[2]`` x, y of the episode's target (where its spawn put the scene's target
            body; homing samples it per episode), or None (not recorded).
    """

    pose: np.ndarray
    obs: np.ndarray
    view: np.ndarray | None
    q: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    terminated: bool
    ret: float
    allowed: np.ndarray | None = None
    target: np.ndarray | None = None


def _next_step_task(task: Any) -> Any:
    # A shallow copy stepped with the next_step autoreset: the state an episode ends in is kept
    # (a same_step task would already have replaced it by the next spawn).
    static = getattr(task, "static", None)
    if static is None or getattr(static, "autoreset", "next_step") == "next_step":
        return task
    twin = copy.copy(task)
    twin.static = dataclasses.replace(static, autoreset="next_step")
    return twin


def _episode_task(trainer: Any) -> tuple[Any, Any]:
    """``(task, model)`` to run the episodes in: the trainer's task, or, for a task without a
    scene, the MJX task it tabulates (task capability ``scene_twin``: same observation,
    actions and hyper), so that there is a map and a camera to draw."""
    task = trainer.task
    if "scene" in trainer.task_contract.capabilities:
        return _next_step_task(task), trainer.model
    if "scene_twin" in trainer.task_contract.capabilities:  # a table task's MJX original
        twin = task.scene_twin()
        return _next_step_task(twin), twin.scene.mjx_model
    raise ValueError(f"{type(task).__name__} has no scene to draw an episode in")


def _q_fn(trainer: Any, learner_state: Any, lhyper: Any):
    # the learner's declared capability (homing_jax/contract.py), else no Q-values to draw
    if "q_values" not in trainer.learner_contract.capabilities:
        return None
    q = trainer.learner.q_values
    return jax.vmap(lambda o: q(learner_state, o, lhyper))


# (id(trainer), n_episodes, moves) -> (trainer, jitted program): one compile per trainer and
# shape, the learner state and hyper being arguments (the trainer is kept so its id stays unique)
_PROGRAMS: dict[tuple[int, int, int], tuple[Any, Any, Any]] = {}
_TASKS: dict[int, tuple[Any, tuple[Any, Any]]] = {}


def episode_task(trainer: Any) -> tuple[Any, Any]:
    """``(task, model)`` the episodes of ``trainer`` run in (built once per trainer)."""
    if id(trainer) not in _TASKS:
        _TASKS[id(trainer)] = (trainer, _episode_task(trainer))
    return _TASKS[id(trainer)][1]


def _cached_program(trainer: Any, n_episodes: int, T: int):
    key = (id(trainer), n_episodes, T)
    if key not in _PROGRAMS:
        _PROGRAMS[key] = (trainer, _program(trainer, n_episodes, T))
    return _PROGRAMS[key][1]


def _program(trainer: Any, n_episodes: int, T: int):
    """``run(key, learner_state, hyper)``: the episodes' frames as stacked device arrays."""
    task, model = episode_task(trainer)
    info = task.scene.info
    camera = getattr(task, "camera", None)

    def view(data):
        if camera is None:
            return jnp.zeros((0,))
        from homing_jax.sensors.camera import render

        return jax.vmap(lambda d: render(camera, model, d).rgb)(data)

    @jax.jit
    def run(key, learner_state, hyper):
        policy = trainer.policy(learner_state, hyper)
        q_fn = _q_fn(trainer, learner_state, hyper.learner)

        def q_of(pstate, obs):
            # the policy state is what the learner acted on (the frame stack, or obs itself)
            seen = pstate if jax.tree.structure(pstate) == jax.tree.structure(obs) else obs
            return jnp.zeros((obs.shape[0], task.num_actions)) if q_fn is None else q_fn(seen)

        keys = jax.random.split(key, n_episodes + 1)
        state, ts = jax.vmap(task.reset, (0, None, None))(keys[1:], hyper.task, model)
        pstate = policy.init(ts.obs)
        pose0 = jax.vmap(lambda d: robot_pose(d, info))(state.data)

        def body(c, k):
            st, ob, ps, first = c
            action, ps = policy.act(ps, ob, first)
            q = q_of(ps, ob)
            ks = jax.random.split(k, n_episodes)
            st, t = jax.vmap(task.step, (0, 0, 0, None, None))(ks, st, action, hyper.task, model)
            pose = jax.vmap(lambda d: robot_pose(d, info))(st.data)
            out = (pose, t.obs, view(st.data), q, action, t.reward, t.terminated, t.truncated)
            return (st, t.obs, ps, jnp.zeros_like(first)), out

        carry = (state, ts.obs, pstate, ts.first)
        target0 = state.data.mocap_pos[:, info.target_mocap, :2]  # the episodes' targets
        carry, out = jax.lax.scan(body, carry, jax.random.split(keys[0], T))
        _, ps_last = policy.act(carry[2], carry[1], carry[3])
        return pose0, ts.obs, view(state.data), out, q_of(ps_last, carry[1]), target0

    return run


def record_episodes(
    trainer: Any,
    learner_state: Any,
    n_episodes: int = 2,
    seed: int = 0,
    hyper: Any = None,
    max_moves: int | None = None,
) -> list[Episode]:
    """Run ``n_episodes`` greedy episodes side by side and record every frame.

    Args:
        trainer: a :class:`~homing_jax.engine.trainer.Trainer` (its task, learner, policy).
        learner_state: the trained learner state (e.g. from ``runs.learner_of_run``).
        n_episodes: episodes to record.
        seed: PRNG seed of the spawns.
        hyper: a ``TrainHyper`` (default ``trainer.default_hyper()``).
        max_moves: moves at most per episode (default the task's ``max_steps``).
    """
    # float32 / int32 leaves whatever the caller passed (the defaults' Python numbers, a run's
    # arrays): one program per trainer and episode shape, not one per hyper's dtypes
    hyper = as_arrays(trainer.default_hyper() if hyper is None else hyper, on_host=True)
    task, _ = episode_task(trainer)
    T = int(max_moves or task.static.max_steps)
    run = _cached_program(trainer, n_episodes, T)
    key = jax.random.PRNGKey(seed)
    pose0, obs0, view0, out, q_last, target0 = jax.device_get(run(key, learner_state, hyper))
    camera = getattr(task, "camera", None)
    allowed = None
    if "action_mask" in trainer.learner_contract.capabilities:
        allowed = np.asarray(jax.device_get(trainer.learner.action_mask(learner_state)), bool)
    pose, obs, views, q, action, reward, term, trunc = (np.asarray(x) for x in out)
    episodes = []
    for i in range(n_episodes):
        ends = np.nonzero(term[:, i] | trunc[:, i])[0]
        m = int(ends[0]) + 1 if ends.size else T
        q_i = np.concatenate([q[:m, i], (q[m, i] if m < T else q_last[i])[None]])
        episodes.append(
            Episode(
                pose=np.concatenate([pose0[i][None], pose[:m, i]]),
                obs=np.concatenate([obs0[i][None], obs[:m, i]]),
                view=None if camera is None else np.concatenate([view0[i][None], views[:m, i]]),
                q=q_i,
                action=np.concatenate([action[:m, i], [-1]]).astype(np.int32),
                reward=np.concatenate([[0.0], reward[:m, i]]).astype(np.float32),
                terminated=bool(term[m - 1, i]),
                ret=float(reward[:m, i].sum()),
                allowed=allowed,
                target=np.asarray(target0[i], np.float64),
            )
        )
    return episodes
