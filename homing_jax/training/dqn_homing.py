"""DQN on the homing task (the report's experiments), built on the generic trainer.

:class:`DQNHomingStatic` is the flat static config of the report's setting (task, network,
replay, schedule); :func:`build_dqn_homing` turns it into the homing task, the ``"dqn"``
learner and a :class:`~homing_jax.engine.trainer.TrainStatic`, and binds them with
:func:`~homing_jax.engine.trainer.make_trainer`. One *iteration* is one move of all
``n_envs`` robots; everything of it runs inside one jitted ``lax.scan`` chunk::

    eps-greedy act over the n_envs streams -> env.step (physics, sensors, autoreset)
    -> replay_add (uint8 or float frames, per-stream ring) -> frame stacks pushed
    -> exploration schedule step -> updates_per_step x (replay_sample -> DQN update)

*Autoreset.* The homing env resets ``next_step`` (``tasks/core.py``): one sensor render per
move, and the call after an episode's last move is a reset call whose action is ignored. It is
stored as an ``autoreset`` replay slot -- it holds the episode's true last frame, which a
truncated transition bootstraps from, and is never sampled -- and leaves the per-stream
exploration state unchanged; the acting stack restarts on ``ts.first``. A ``same_step`` env
(passed as ``env``) works too, with the side ring of final frames. ``env_steps`` counts env
calls, reset calls included; ``reward/<term>`` are means over the moves that were transitions.

Metrics: see :mod:`homing_jax.engine.metrics` (``success_rate``, ``loss``, ``epsilon``,
``reward/<term>``, ...).

*Counted episodes.* The report advances its episode counter on successful episodes only
(section 2.1.3). With ``exploration.count_only_successes`` (default) the epsilon schedule and
``counted_episodes`` count successes only; ``training_done`` turns 1 once ``counted_episodes``
reaches ``exploration.n_episodes`` and, with ``stop_at_budget``, learning then stops (the
frozen carry keeps the model of "episode n" while the chunk count stays static).

The epsilon schedule is global: ``linspace(eps_start, eps_end, n_episodes)`` indexed by the
episodes counted over all streams, with the report's per-action decay per stream.

*Procedural layouts.* ``layouts`` (default off) gives every robot its own room: ``init`` samples
``n_envs`` layouts of the training scene from its key (``tasks/layouts.py``: partitions moved,
stretched or removed, spawn points and wall colours redrawn), keeps them in the carry and
steps the envs over the batched model fields (``in_axes``), so one program serves every
layout; each robot keeps its room for the whole run, or, with ``resample_layouts``, gets a
fresh one for every episode (sampled on the move that ends its episode, spawned in on the next).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from homing_jax.engine.trainer import (
    PresetInfo,
    Trainer,
    TrainStatic,
    make_trainer,
    stacked_obs_spec,
)
from homing_jax.learners import exploration as ex
from homing_jax.learners.dqn import build_dqn
from homing_jax.tasks import layouts as lay
from homing_jax.tasks.homing import TARGET_GREEN, HomingTask, make_homing


@dataclasses.dataclass(frozen=True)
class DQNHomingStatic:
    """Static config of a DQN homing run (changing any field recompiles).

    Attributes:
        scene: scene name.
        obs: homing observation mode ('state', 'lidar', 'lidar_pose', 'camera_lidar').
        action_set: homing action set.
        reward: reward system name.
        max_steps: moves per episode (60 room8, 100 room10_partitions).
        vfov_deg: camera vertical field of view (report: the Pi camera's 48.8 deg; "square"
            for square pixels, 62.2 deg); ``HomingStatic.vfov_deg``.
        target_rgb: the fixed colour the camera marks as target (report: the target's green;
            "geom" reads the target geom's own colour); ``HomingStatic.target_rgb``.
        lidar_range_m: lidar range, 10 m beyond (report: 3 m); ``HomingStatic``.
        collision_reset: "initial" restarts from the collided episode's start and target
            (report 2.1.3), "new" draws a new one; ``HomingStatic.collision_reset``.
        network: 'mlp' or 'nature_cnn'; network_kwargs as in ``DQNStatic``.
        n_envs: parallel robots (replay streams).
        stack: frames per observation (4 for camera_lidar, 1 for vector obs).
        replay_size: transitions kept in total (split evenly over the streams).
        batch_size: transitions per gradient update.
        updates_per_step: gradient updates per move of all robots.
        learning_starts: transitions stored before updates begin.
        random_warmup: epsilon 1 until ``learning_starts`` (``TrainStatic.random_warmup``).
        steps_per_chunk: moves per ``run_chunk``; n_chunks: chunks in the run.
        exploration: epsilon strategy, schedule length and the counted-episodes option.
        adaptive_lr: learning rate from collisions/successes (else ``hyper.learner.lr``).
        stop_at_budget: stop learning once the counted-episode budget is reached.
        loss, double_dqn, target_update, max_grad_norm: as in ``DQNStatic``.
        n_step: steps per replayed transition (1: one-step DQN targets; n > 1: n-step returns
            ``sum_k gamma^k r_{t+k} + gamma^m max Q``, windows cut at episode ends, see
            ``learners/replay.py``).
        eval_episodes: greedy test episodes of the trainer's ``evaluate``.
        eval_in_chunk: end every chunk with that greedy test (``eval/success_rate``,
            ``eval/spl``, ...: learning curves of the greedy policy, at the cost of
            ``eval_episodes`` x ``max_steps`` extra moves per chunk).
        layouts: per-env procedural rooms (see module docstring): ``None``/``False`` (off),
            ``True`` (``LayoutStatic()`` ranges), a dict of ``LayoutStatic`` fields (TOML) or
            a ``LayoutStatic``.
        resample_layouts: a fresh layout for every episode of a robot instead of one per
            robot for the whole run (``TrainStatic.resample_layouts``; needs ``layouts``).
        resample_pool: layouts sampled per move when resampling (0: one per robot; see
            ``TrainStatic.resample_pool``).
    """

    scene: str = "room8"
    obs: str = "state"
    action_set: str = "steer5"
    reward: str = "max_distance"
    max_steps: int = 60
    vfov_deg: Any = 48.8
    target_rgb: Any = TARGET_GREEN
    lidar_range_m: float = 3.0
    collision_reset: str = "initial"
    network: str = "mlp"
    network_kwargs: Any = ()
    n_envs: int = 16
    stack: int = 1
    replay_size: int = 10_000
    batch_size: int = 32
    updates_per_step: int = 1
    learning_starts: int = 500
    random_warmup: bool = True
    steps_per_chunk: int = 100
    n_chunks: int = 10
    exploration: ex.ExplorationStatic = ex.ExplorationStatic()
    adaptive_lr: bool = True
    stop_at_budget: bool = False
    loss: str = "huber"
    double_dqn: bool = True
    target_update: str = "hard"
    max_grad_norm: float | None = 10.0
    n_step: int = 1
    eval_episodes: int = 100
    eval_in_chunk: bool = False
    layouts: Any = None
    resample_layouts: bool = False
    resample_pool: int = 0

    def __post_init__(self) -> None:
        lo = self.layouts
        if lo is True:
            lo = lay.LayoutStatic()
        elif isinstance(lo, dict):  # TOML tables give lists: LayoutStatic must stay hashable
            lo = lay.LayoutStatic(
                **{k: tuple(v) if isinstance(v, list) else v for k, v in lo.items()}
            )
        elif not lo:
            lo = None
        if lo is not None and not isinstance(lo, lay.LayoutStatic):
            raise TypeError(f"layouts must be None, bool, dict or LayoutStatic, got {lo!r}")
        object.__setattr__(self, "layouts", lo)
        kw = self.network_kwargs
        items = sorted(kw.items()) if isinstance(kw, dict) else list(kw)
        frozen = tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in items)
        object.__setattr__(self, "network_kwargs", frozen)
        if self.target_rgb == "geom":
            object.__setattr__(self, "target_rgb", None)
        elif self.target_rgb is not None:  # TOML gives a list: keep the config hashable
            if isinstance(self.target_rgb, str) or len(self.target_rgb) != 3:
                raise ValueError(
                    f"target_rgb must be 3 values in [0, 1] or 'geom', got {self.target_rgb!r}"
                )
            object.__setattr__(self, "target_rgb", tuple(float(c) for c in self.target_rgb))
        if self.vfov_deg == "square":
            object.__setattr__(self, "vfov_deg", None)
        elif isinstance(self.vfov_deg, str):
            raise ValueError(f"vfov_deg must be a number or 'square', got {self.vfov_deg!r}")
        if min(self.n_envs, self.stack, self.batch_size, self.steps_per_chunk) < 1:
            raise ValueError("n_envs, stack, batch_size and steps_per_chunk must be >= 1")
        if self.n_step < 1:
            raise ValueError(f"n_step must be >= 1, got {self.n_step}")
        if self.resample_layouts and self.collision_reset == "initial":
            raise ValueError(
                "resample_layouts gives every episode a new room, so the robot cannot be reset "
                "to its initial position after a collision: set collision_reset='new'"
            )
        if self.updates_per_step < 0 or self.n_chunks < 1:
            raise ValueError("need updates_per_step >= 0 and n_chunks >= 1")


_DQN_FIELDS = ("network", "network_kwargs", "loss", "double_dqn", "target_update", "max_grad_norm")


def build_dqn_homing(
    static: DQNHomingStatic,
    init_params: bytes | None = None,
    env: HomingTask | None = None,
    name: str = "dqn_homing",
    reference_levels: tuple = (),
) -> Trainer:
    """The DQN homing program of ``static``.

    Args:
        static: the run's static config.
        init_params: msgpack bytes of a params tree (``params_to_bytes``) to start from, e.g.
            the room8 model for the room10_partitions retrain (transfer learning).
        env: a prebuilt task (defaults to ``make_homing`` from ``static``).
        name: run name.
        reference_levels: the report's levels its curves are drawn against.
    """
    env = env or make_homing(
        static.scene,
        obs=static.obs,
        action_set=static.action_set,
        reward=static.reward,
        max_steps=static.max_steps,
        vfov_deg=static.vfov_deg,
        target_rgb=static.target_rgb,
        lidar_range_m=static.lidar_range_m,
        collision_reset=static.collision_reset,
    )
    kw = {f: getattr(static, f) for f in _DQN_FIELDS}
    learner = build_dqn(stacked_obs_spec(env, static.stack), env.num_actions, **kw)
    train = TrainStatic(
        n_envs=static.n_envs,
        steps_per_chunk=static.steps_per_chunk,
        n_chunks=static.n_chunks,
        stack=static.stack,
        data="env",
        replay_size=static.replay_size,
        batch_size=static.batch_size,
        n_step=static.n_step,
        updates_per_step=static.updates_per_step,
        learning_starts=static.learning_starts,
        random_warmup=static.random_warmup,
        exploration=static.exploration,
        adaptive_lr=static.adaptive_lr,
        stop_at_budget=static.stop_at_budget,
        layouts=static.layouts,
        resample_layouts=static.resample_layouts,
        resample_pool=static.resample_pool,
        eval_episodes=static.eval_episodes,
        eval_in_chunk=static.eval_in_chunk,
        name=name,
    )
    # the flat config: what presets and `show` expose
    info = PresetInfo(config=static, reference_levels=tuple(reference_levels))
    return make_trainer(env, learner, train, init_params=init_params, name=name, info=info)
