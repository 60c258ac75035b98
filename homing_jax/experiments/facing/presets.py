"""Presets of the facing study: the DSOM paper's settings, and DQN on the facing task.

Built-in entries of the preset registry (``launch/presets.py`` names them; this module
imports nothing of it). Every preset takes the flat keys of
:func:`~homing_jax.experiments.facing.build.build_facing` as static keys; each is a value of
the generic preset (``build.to_tables`` gives its tables) plus the hyper overrides of its
paper setting. The task's calibration sets the threshold and turn noise defaults.
"""

from __future__ import annotations

from typing import Any

from homing_jax.engine.trainer import Trainer
from homing_jax.experiments.facing.build import build_facing, scenario_hyper

# setting name -> scenario_hyper arguments; the paper's Figs. 4 and 5 settings
PAPER_SETTINGS: dict[str, dict] = {
    "3a_eps0.05": {"scenario": "3", "eps_l": 0.05},
    "3a_eps0.1": {"scenario": "3", "eps_l": 0.1},
    "5a_eps0.05": {"scenario": "5", "eps_l": 0.05},
    "5a_eps0.1": {"scenario": "5", "eps_l": 0.1},
    "dev_nb5000_eps0.1to0.01": {"scenario": "dev", "eps_l": 0.1, "eps_l_after": 0.01, "n_b": 5e3},
    "dev_nb5000_eps0.1": {"scenario": "dev", "eps_l": 0.1, "n_b": 5e3},
    "dev_nb10000_eps0.1": {"scenario": "dev", "eps_l": 0.1, "n_b": 1e4},
    "dev_nb15000_eps0.1": {"scenario": "dev", "eps_l": 0.1, "n_b": 1.5e4},
}


def scenario_overrides(setting: str) -> dict[str, float]:
    """The dotted hyper overrides of a paper setting (``learner.n_b``, ``learner.eps_l``, ...)."""
    h = scenario_hyper(**PAPER_SETTINGS[setting])
    return {"learner.n_b": h.n_b, "learner.eps_l": h.eps_l, "learner.eps_l_after": h.eps_l_after}


def facing(**kw: Any) -> tuple[Trainer, dict[str, Any]]:
    """DSOM-Q facing (paper values; developmental 0.1 -> 0.01 at N_B = 5000)."""
    return build_facing(**kw), {}


def dqn_facing(
    network: str = "mlp", n_envs: int = 8, n_episodes: int = 2000, **kw: Any
) -> tuple[Trainer, dict[str, Any]]:
    """DQN (MLP on the retina) on the facing table, online, the report's episodic schedule."""
    kw = {
        "regime": "online",
        "sim": "table",
        "n_iterations": 5000,
        "eval_every": 500,
        "batch_size": 32,
        "learning_starts": 256,
        "replay_size": 20_000,
        **kw,
    }
    trainer = build_facing(
        learner="dqn", network=network, n_envs=n_envs, n_episodes=n_episodes, **kw
    )
    return trainer, {"exploration.eps_end": 0.05}


def facing_perceptual_growth(**kw: Any) -> tuple[Trainer, dict[str, Any]]:
    """DSOM-Q facing, perceptual growth: 3 -> 5 stripes at n_p 5000, 5 actions throughout."""
    trainer = build_facing(**{"perception": "grow", **kw})
    return trainer, {**scenario_overrides("5a_eps0.1"), "learner.n_p": 5000.0}


# Not the paper's parameters: the two ablation levers that raised the level by 15,000 iterations
# most under the earlier learner (sigma 0.15, a bias per action). Under the defaults (the paper's
# Q layer, sigma 0.02) it is worse than the paper's values, 0.180 against 0.282 (docs/facing.md,
# "Ablations on the default sets"); kept so the earlier tables can be rerun.
TUNED = {"learner.eps_l": 0.5, "learner.eps_l_after": 0.5, "learner.sigma": 0.05}


def facing_tuned(**kw: Any) -> tuple[Trainer, dict[str, Any]]:
    """DSOM-Q facing, 5 actions, eps_L 0.5, sigma 0.05 (tuned for the earlier learner)."""
    return build_facing(**kw), {**scenario_overrides("5a_eps0.1"), **TUNED}


def _setting_preset(setting: str):
    def preset(**kw: Any) -> tuple[Trainer, dict[str, Any]]:
        return build_facing(**kw), scenario_overrides(setting)

    preset.__doc__ = f"DSOM-Q facing, paper setting {setting}."
    return preset


for _name in PAPER_SETTINGS:
    globals()[f"facing_{_name}".replace(".", "_")] = _setting_preset(_name)
