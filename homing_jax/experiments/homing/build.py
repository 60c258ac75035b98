"""DQN on the homing task (the report's experiments), built on the generic trainer.

The DQN homing presets are values of the generic preset (``launch/generic_preset.py``): the
homing task, the ``"dqn"`` learner and a :class:`~homing_jax.engine.trainer.TrainStatic`.
:data:`ALIASES` names each flat key a preset takes (``n_envs``, ``scene``, ``network``, ...) by
the generic key it stands for (``train.n_envs``, ``task.scene``, ``learner.network``, ...), and
:data:`DQN_HOMING` holds the values of the ``dqn_homing`` preset where they differ from those
components' own defaults, which stay the one place each default lives. :func:`build_dqn_homing`
builds a trainer from flat keys through
:func:`~homing_jax.launch.generic_preset.generic_parts`. One *iteration* is one move of all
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

from collections.abc import Mapping
from typing import Any

from homing_jax.engine.trainer import PresetInfo, Trainer
from homing_jax.tasks.homing import HomingTask

_TASK = (
    "scene",
    "obs",
    "action_set",
    "reward",
    "max_steps",
    "vfov_deg",
    "target_rgb",
    "lidar_range_m",
    "collision_reset",
)
_LEARNER = ("network", "network_kwargs", "loss", "double_dqn", "target_update", "max_grad_norm")
_TRAIN = (
    "n_envs",
    "stack",
    "replay_size",
    "batch_size",
    "updates_per_step",
    "learning_starts",
    "random_warmup",
    "steps_per_chunk",
    "n_chunks",
    "adaptive_lr",
    "stop_at_budget",
    "n_step",
    "eval_episodes",
    "eval_in_chunk",
    "layouts",
    "resample_layouts",
    "resample_pool",
)
_EXPLORATION = ("strategy", "n_episodes", "count_only_successes")

ALIASES: dict[str, str] = {
    **{k: f"task.{k}" for k in _TASK},
    **{k: f"learner.{k}" for k in _LEARNER},
    **{k: f"train.{k}" for k in _TRAIN},
    **{k: f"train.exploration.{k}" for k in _EXPLORATION},
}
"""Flat key of a DQN homing preset -> the generic key it stands for (``HomingStatic``,
``DQNStatic``, ``TrainStatic`` and ``ExplorationStatic`` fields)."""

DQN_HOMING: dict[str, Any] = {
    "network": "mlp",  # on any observation (the learner's own default picks by its shape)
    "double_dqn": True,
    "max_grad_norm": 10.0,
    "n_envs": 16,
    "stack": 1,
    "learning_starts": 500,
    "adaptive_lr": True,
    "strategy": "episodic_action",  # the report's epsilon schedule is on
}
"""The ``dqn_homing`` preset's values (flat keys) where they differ from the components'
defaults; every other key runs with its component's default."""


def to_tables(flat: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """The generic preset's ``task`` / ``learner`` / ``train`` tables of flat keys.

    Raises:
        TypeError: a key :data:`ALIASES` does not name.
    """
    tables: dict[str, dict[str, Any]] = {"task": {}, "learner": {}, "train": {}}
    for key, value in flat.items():
        if key not in ALIASES:
            # the phrase of a function's unknown keyword: the launcher names the known keys
            raise TypeError(f"build_dqn_homing() got an unexpected keyword argument {key!r}")
        head, *rest = ALIASES[key].split(".")
        node = tables[head]
        for part in rest[:-1]:
            node = node.setdefault(part, {})
        node[rest[-1]] = value
    return tables


def build_dqn_homing(
    init_params: bytes | None = None,
    env: HomingTask | None = None,
    name: str = "dqn_homing",
    reference_levels: tuple = (),
    **flat: Any,
) -> Trainer:
    """The DQN homing program of flat keys (:data:`ALIASES`) over :data:`DQN_HOMING`.

    Args:
        init_params: msgpack bytes of a params tree (``params_to_bytes``) to start from, e.g.
            the room8 model for the room10_partitions retrain (transfer learning).
        env: a prebuilt task (defaults to the registered ``"homing"`` task of the task keys).
        name: run name.
        reference_levels: the report's levels its curves are drawn against.
        **flat: the preset's keys (``scene``, ``obs``, ``n_envs``, ``network``, ...).
    """
    from homing_jax.engine.trainer import make_trainer
    from homing_jax.launch.generic_preset import generic_parts

    task, learner, static = generic_parts(**to_tables({**DQN_HOMING, **flat}), env=env, name=name)
    parts = {"task": task.static, "learner": learner.static, "train": static}
    info = PresetInfo(
        reference_levels=tuple(reference_levels),
        static_keys=frozenset(ALIASES),
        static_defaults={k: _value(parts, path) for k, path in ALIASES.items()},
        builder=build_dqn_homing,
    )
    return make_trainer(task, learner, static, init_params=init_params, name=name, info=info)


def _value(parts: dict[str, Any], path: str) -> Any:
    """The value a built trainer runs with for a generic key (None: no exploration schedule)."""
    head, *rest = path.split(".")
    node = parts[head]
    for part in rest:
        node = None if node is None else getattr(node, part)
    return node


__all__ = ["ALIASES", "DQN_HOMING", "build_dqn_homing", "to_tables"]
