"""homing_jax: vectorised JAX/MJX training of differential-drive robots for visual homing.

The public API (everything else is reachable through the sub-packages)::

    import homing_jax as hj

    env = hj.make("homing", scene="room8", obs="state")        # a task bound to its static config
    res = hj.train("dqn_homing", seeds=4, reward="simple")      # one config, several seeds
    res = hj.sweep("train/sweeps/dqn_lr.toml")                   # a TOML (or dict) sweep spec
    res.summary, res.metrics, res.to_dataframe()                 # results (pandas optional)

    @hj.register_reward("my_reward")                            # then: reward="my_reward"
    def my_reward(x: hj.RewardInputs, hyper): ...

Importing this package is cheap: JAX, MuJoCo and the registries load on first use.
"""

from __future__ import annotations

import importlib
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from homing_jax.io.results import SweepResults

__version__ = "0.1.0"


def import_mjx_quietly() -> None:
    """Import ``mujoco.mjx`` without its "Failed to import warp" notices (nothing else hidden)."""
    from homing_jax.io.console import import_mjx_quietly as quiet_import

    quiet_import()


def _prepare() -> None:
    # What every API entry point needs first: MJX without its notices, the compile cache.
    from homing_jax.io import console

    console.import_mjx_quietly()
    console.enable_compilation_cache()


# name -> (module, attribute): resolved lazily by __getattr__ so `import homing_jax` stays light.
_LAZY = {
    "register_reward": ("homing_jax.rewards", "register_reward"),
    "get_reward": ("homing_jax.rewards", "get_reward"),
    "list_rewards": ("homing_jax.rewards", "list_rewards"),
    "RewardInputs": ("homing_jax.rewards", "RewardInputs"),
    "register_preset": ("homing_jax.launch.presets", "register_preset"),
    "list_presets": ("homing_jax.launch.presets", "list_presets"),
    "register_task": ("homing_jax.registry", "register_task"),
    "register_learner": ("homing_jax.registry", "register_learner"),
    "register_dataset": ("homing_jax.registry", "register_dataset"),
    "register_evaluator": ("homing_jax.registry", "register_evaluator"),
    "FixedData": ("homing_jax.engine.trainer_types", "FixedData"),
    "register_observation": ("homing_jax.tasks.homing", "register_observation"),
    "register_network": ("homing_jax.learners.networks", "register_network"),
    "make_learner": ("homing_jax.registry", "make_learner"),
    "make_trainer": ("homing_jax.engine.trainer", "make_trainer"),
    "TrainStatic": ("homing_jax.engine.trainer", "TrainStatic"),
    "SweepResults": ("homing_jax.io.results", "SweepResults"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        mod, attr = _LAZY[name]
        return getattr(importlib.import_module(mod), attr)
    raise AttributeError(f"module 'homing_jax' has no attribute '{name}'")


def make(task: str, scene: str | None = None, **overrides: Any) -> Any:
    """Build a task environment from the task registry.

    Args:
        task: a registered task: ``"homing"`` (DQN report task), ``"facing"`` (DSOM facing
            task in MJX), ``"facing_table"`` (the same on its perception table), or your own
            (:func:`register_task`).
        scene: scene name (see ``homing-jax list``); the task's default when None.
        **overrides: fields of the task's static config (``obs=``, ``reward=``, ...).

    Raises:
        KeyError: unknown task; the message lists the known ones.
    """
    from homing_jax.registry import make_task

    _prepare()
    return make_task(task, scene, **overrides)


def train(
    preset_or_trainer: Any,
    seeds: int = 1,
    *,
    out: str | Path | None = None,
    seed: int = 0,
    resume: bool = False,
    quiet: bool = False,
    **overrides: Any,
) -> SweepResults:
    """Train one config (a preset with overrides, or a trainer object) over ``seeds`` seeds.

    Args:
        preset_or_trainer: a registered preset name or an object following the
            :class:`~homing_jax.engine.loop.Trainer` protocol, e.g. one from
            :func:`make_trainer` (then only hyper overrides).
        seeds: independent runs (>= 1), vmapped in one program.
        out: run directory (a fresh temporary directory when None).
        seed: base PRNG seed.
        resume: continue the run already in ``out``.
        quiet: no progress bar or summary table.
        **overrides: static or hyper keys; dotted hyper keys go through a dict:
            ``train("p", **{"learner.lr": 1e-3})``.

    Returns:
        The results (see :class:`~homing_jax.io.results.SweepResults`).
    """
    from homing_jax.launch.sweep import run_sweep

    _prepare()
    name = preset_or_trainer if isinstance(preset_or_trainer, str) else preset_or_trainer.name
    if out is None:
        out = tempfile.mkdtemp(prefix=f"homing_jax_{name}_")
    spec = {
        "name": name,
        "preset": preset_or_trainer,
        "seeds": seeds,
        "seed": seed,
        "overrides": overrides,
    }
    return run_sweep(spec, out, resume=resume, quiet=quiet)


def sweep(
    spec_or_path: Any,
    out: str | Path | None = None,
    *,
    resume: bool = False,
    quiet: bool = False,
    max_chunks: int | None = None,
    yes: bool = False,
) -> SweepResults:
    """Run a sweep from a TOML path or a dict of the same structure.

    See :mod:`homing_jax.launch.sweep_spec` for the spec format; ``out`` defaults to
    ``runs/<spec name>``; ``yes`` allows more static groups than the spec's ``max_groups``.
    """
    from homing_jax.launch.sweep import run_sweep

    _prepare()
    return run_sweep(spec_or_path, out, resume=resume, quiet=quiet, max_chunks=max_chunks, yes=yes)


def evaluate(run_dir: str | Path, seed: int = 1, overrides: dict | None = None) -> Any:
    """Greedy tests of a run directory's final learners (``homing-jax eval``).

    ``overrides`` test them in another setting, e.g. ``{"scene": "room10_partitions",
    "max_steps": 100}``. Returns one row per config (mean, min and max over seeds).
    """
    from homing_jax.launch.runs import evaluate_sweep

    _prepare()
    return evaluate_sweep(run_dir, seed=seed, overrides=overrides)


__all__ = [
    "FixedData",
    "RewardInputs",
    "SweepResults",
    "TrainStatic",
    "__version__",
    "evaluate",
    "get_reward",
    "list_presets",
    "list_rewards",
    "make",
    "make_learner",
    "make_trainer",
    "register_dataset",
    "register_evaluator",
    "register_learner",
    "register_network",
    "register_observation",
    "register_preset",
    "register_reward",
    "register_task",
    "sweep",
    "train",
]
