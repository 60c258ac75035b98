"""Presets of DQN homing: the report's experiments and the GPU-scale settings.

Built-in entries of the preset registry (``launch/presets.py`` names them; this module
imports nothing of it); the TOML specs in ``train/`` build on them:

* ``dqn_room8_table1`` -- Table 1 (room8);
* ``dqn_partitions_table2`` -- the Table 2 retrain in room10_partitions;
* ``dqn_batch_size`` -- section 2.2.2.1 (room10_partitions = B.2.2), batch size a static axis;
* ``dqn_fast`` -- GPU scale: many robots, double DQN, clipped gradients, k updates per move;
* ``dqn_homing`` -- the generic DQN homing preset, any flat key of
  :data:`~homing_jax.experiments.homing.build.ALIASES`.
"""

from __future__ import annotations

from typing import Any

from homing_jax.contract import ReferenceLevel
from homing_jax.engine.trainer import Trainer
from homing_jax.experiments.homing.build import build_dqn_homing

_REPORT_CNN = {"obs": "camera_lidar", "network": "nature_cnn", "stack": 4}
# What the report states of its network and training loop (section 3.1), for its own
# experiments: weights (biases too) uniform in [-0.01, 0.01], the input on the report's scale
# (grey 0-1, target pixels 255, lidar metres), and no warm-up: epsilon follows the schedule
# from the first move and learning starts once a batch is stored. The task keeps its
# report defaults (HomingStatic: Pi camera fov, fixed target green, 3 m lidar, a collision
# restarts from the episode's start).
_REPORT_NET = {"weight_init": "uniform", "input_scale": "report"}


def _report(batch_size: int, kw: dict[str, Any]) -> dict[str, Any]:
    """The report's network and loop settings for a run of ``batch_size`` (plain DQN, no
    clipping, stopped at its episode budget); a preset moved to another network
    (``network=mlp`` on a vector obs) keeps the report's init, and the input scale, which
    decodes the camera frame, only stays with the CNN."""
    net = dict(_REPORT_NET)
    if kw.get("network", _REPORT_CNN["network"]) != "nature_cnn":
        net.pop("input_scale")
    return {
        **_REPORT_CNN,
        "network_kwargs": net,
        "batch_size": batch_size,
        "learning_starts": batch_size,
        "random_warmup": False,
        "stop_at_budget": True,  # the budget of counted episodes ends the run
        "double_dqn": False,  # the report's plain DQN target, no gradient clipping
        "max_grad_norm": None,
    }


# The report's greedy-test successes of its Table 1 / Table 2 models, on the scale of a success
# rate (the training episodes' ``success_rate`` and a greedy ``eval/success``): curves.png
# draws them (contract: ``reference_levels``).
_RATES = ("success_rate", "eval/success")
TABLE1_REFERENCE = ReferenceLevel(1.0, "report Table 1: 100/100 greedy test successes", _RATES)
TABLE2_REFERENCE = ReferenceLevel(0.63, "report Table 2: 63/100 greedy test successes", _RATES)


def _build(
    hyper: dict[str, Any],
    n_episodes: int,
    init_params_path: str | None = None,
    reference_levels: tuple = (),
    **flat: Any,
) -> tuple[Trainer, dict[str, Any]]:
    """A trainer from flat keys (``experiments/homing/build.py::ALIASES``) and hyper overrides;
    ``reference_levels``: the report's levels its curves are drawn against."""
    init = None
    if init_params_path:
        with open(init_params_path, "rb") as f:
            init = f.read()
    trainer = build_dqn_homing(
        init, reference_levels=reference_levels, n_episodes=n_episodes, **flat
    )
    return trainer, hyper


def table1(n_envs: int = 1, n_episodes: int = 50, **kw):
    """Table 1 (room8): gamma .975, eps .5->.05, replay 1e4, batch 32, 50 successes."""
    kw = {
        **_report(32, kw),
        "scene": "room8",
        "max_steps": 60,
        "replay_size": 10_000,
        "steps_per_chunk": 500,
        "n_chunks": 40,
        **kw,
    }
    hyper = {"learner.gamma": 0.975, "exploration.eps_start": 0.5, "exploration.eps_end": 0.05}
    # the report's level, while the preset stays in the report's room
    refs = (TABLE1_REFERENCE,) if kw["scene"] == "room8" else ()
    return _build(hyper, n_episodes, n_envs=n_envs, reference_levels=refs, **kw)


def table2(n_envs: int = 1, n_episodes: int = 200, **kw):
    """Table 2 retrain (room10_partitions): gamma .99, eps .1->.01, replay 1e5, batch 64."""
    kw = {
        **_report(64, kw),
        "scene": "room10_partitions",
        "max_steps": 100,
        "replay_size": 100_000,
        "steps_per_chunk": 1000,
        "n_chunks": 60,
        **kw,
    }
    hyper = {"learner.gamma": 0.99, "exploration.eps_start": 0.1, "exploration.eps_end": 0.01}
    refs = (TABLE2_REFERENCE,) if kw["scene"] == "room10_partitions" else ()
    return _build(hyper, n_episodes, n_envs=n_envs, reference_levels=refs, **kw)


def batch_table(batch_size: int = 32, n_envs: int = 1, n_episodes: int = 100, **kw):
    """Section 2.2.2.1, in the report's environment B.2.2 (room10_partitions, 100 moves):
    gamma .99, eps 1->.05, 100 episodes, batch size varied."""
    kw = {
        **_report(batch_size, kw),
        "scene": "room10_partitions",
        "max_steps": 100,
        "replay_size": 10_000,
        "steps_per_chunk": 500,
        "n_chunks": 40,
        "count_only_successes": False,
        **kw,
    }
    hyper = {"learner.gamma": 0.99, "exploration.eps_start": 1.0, "exploration.eps_end": 0.05}
    return _build(hyper, n_episodes, n_envs=n_envs, **kw)


def fast(scene: str = "room8", n_envs: int = 1024, n_episodes: int = 20_000, **kw):
    """GPU-scale: many robots, double DQN, clipped grads, k updates per step."""
    kw = {
        **_REPORT_CNN,
        "max_steps": 60 if scene == "room8" else 100,
        "replay_size": 1_000_000,
        "batch_size": 256,
        "updates_per_step": 2,
        "learning_starts": 20_000,
        "steps_per_chunk": 50,
        "n_chunks": 100,
        **kw,
    }
    hyper = {
        "learner.gamma": 0.975,
        "learner.target_period": 500,
        "exploration.eps_start": 1.0,
        "exploration.eps_end": 0.02,
    }
    return _build(hyper, n_episodes, scene=scene, n_envs=n_envs, **kw)


def generic(n_episodes: int = 100, **kw):
    """DQN homing from flat keys (experiments/homing/build.py ALIASES), the report's hyper."""
    return _build({}, n_episodes, **kw)
