"""Pytree types shared by tasks, learners and the trainer (so neither side imports the other).

* :class:`ObsSpec` -- shape and dtype of one observation (what a task promises, what a learner
  is built for);
* :class:`Transition` / :class:`NStepTransition` -- what a learner learns from;
* :class:`EvalPolicy` -- the greedy policy a trainer hands to a task's ``evaluate``;
* :class:`RobotView` -- what a robot sees, as host arrays (``sensors/views.py`` fills it,
  ``io/images.py`` draws it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple

import jax
import numpy as np
from flax import struct

if TYPE_CHECKING:
    import mujoco

    from homing_jax.sim.scene import Scene

Array = jax.Array
PRNGKey = jax.Array


@struct.dataclass
class ObsSpec:
    """Shape and dtype of one (unbatched) observation."""

    shape: tuple[int, ...] = struct.field(pytree_node=False)
    dtype: Any = struct.field(pytree_node=False)


@struct.dataclass
class Transition:
    """One environment transition, unbatched (or with leading batch axes when stacked).

    ``terminated`` stops bootstrapping; ``truncated`` only ends the episode (the target still
    bootstraps from ``next_obs``).
    """

    obs: Array
    action: Array
    reward: Array
    next_obs: Array
    terminated: Array
    truncated: Array


@struct.dataclass
class NStepTransition(Transition):
    """An n-step transition (``replay_sample`` with ``n_step > 1``).

    ``reward`` is the discounted sum of the window's rewards and ``discount`` (``gamma**m`` for
    a window of ``m`` steps) replaces ``gamma`` in the bootstrap; ``terminated``/``truncated``
    are those of the window's last step.
    """

    discount: Array


class EvalPolicy(NamedTuple):
    """A greedy policy over a batch of test episodes, as a pair of pure functions.

    ``init(obs[n, ...]) -> pstate`` starts every episode (e.g. fills a frame stack);
    ``act(pstate, obs[n, ...], first[n]) -> (action[n] int32, pstate)`` pushes the newest
    observation (restarting where ``first``) and picks the greedy actions. A task's
    ``evaluate(key, policy, hyper, model)`` drives it; tasks never see the learner itself.
    """

    init: Callable[[Any], Any]
    act: Callable[[Any, Any, Array], tuple[Array, Any]]


@dataclasses.dataclass(frozen=True)
class RobotView:
    """One robot's camera frame and lidar scan, numpy only (plus the scene they came from).

    Attributes:
        scene: the scene.
        data: C ``MjData`` with the robot placed (poses for a top-down map).
        rgb: colour image ``[H, W, 3]`` in [0, 1].
        depth: z-depth ``[H, W]`` in metres.
        seg: geom id per pixel ``[H, W]``, -1 for sky.
        target: target mask ``[H, W]``.
        lidar_origin: the lidar site ``[3]``.
        ranges: beam ranges ``[n_beams]`` in metres, ``max_range_m`` where nothing is in range.
        in_range: beams with a return within ``max_range_m`` ``[n_beams]``.
        beam_angles: beam angles (rad, counter-clockwise from the heading) ``[n_beams]``.
        hfov_deg: the camera's horizontal field of view.
    """

    scene: Scene
    data: mujoco.MjData
    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray
    target: np.ndarray
    lidar_origin: np.ndarray
    ranges: np.ndarray
    in_range: np.ndarray
    beam_angles: np.ndarray
    hfov_deg: float
