"""Static config, traced hyper-parameters and carry of the generic trainer (``trainer.py``),
and the observation and replay shapes they imply."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from homing_jax.learners import exploration as ex
from homing_jax.learners import replay as rp
from homing_jax.types import ObsSpec

Array = jax.Array

DATA_SOURCES = ("env", "dataset")


@dataclasses.dataclass(frozen=True)
class TrainStatic:
    """Static config of a training program (changing a field recompiles).

    Attributes:
        n_envs: robots acting in parallel (``data="env"``), or transitions drawn per iteration
            (``data="dataset"``).
        steps_per_chunk: iterations per ``run_chunk``.
        n_chunks: chunks in the run.
        stack: 0 feeds the raw observation; k >= 1 the last k frames on a trailing axis.
        data: ``"env"`` (robots act in the task) or ``"dataset"`` (a fixed transition set).
        replay_size: transitions kept in total, split over the robots (replay learners).
        batch_size: transitions per replay update.
        n_step: steps per replay transition (1: one-step targets).
        updates_per_step: learner updates per iteration.
        learning_starts: transitions stored before replay updates begin.
        random_warmup: act uniformly at random (epsilon 1) until ``learning_starts``
            transitions are stored (a common DQN warm-up); False follows the exploration
            schedule from the first move, as the DQN report did (its successes during that
            time count toward the budget either way).
        exploration: the report's epsilon strategy and schedule, or None for the learner's
            own exploration rate.
        adaptive_lr: set the learner's ``lr`` from the schedule's collision/success counts.
        stop_at_budget: stop learning once ``exploration.n_episodes`` episodes are counted.
        layouts: per-robot procedural layouts (a ``tasks.layouts.LayoutStatic``), or None:
            ``init`` samples one per robot (the task's ``sample_layouts``) into
            ``carry.layout`` and the envs step over the batched model fields (``in_axes``).
        resample_layouts: False keeps each robot's layout for the whole run; True gives a
            robot a fresh layout for every episode: on the move whose ``terminated |
            truncated`` ends a robot's episode its ``carry.layout`` entry is replaced by a new
            sample (the task's ``renew_layouts``; a fifth key split from the carry's key), so
            the next, ``next_step`` reset call spawns it in the new room. Needs ``layouts``
            and a ``next_step`` autoreset.
        resample_pool: 0 samples a layout for every robot on every move and keeps those of
            the robots that finished (``jnp.where``; measured on 2 CPU cores, room10_partitions,
            16 robots, state obs, one update per move: 9.5 vs 7.8 ms per move with resampling
            off, +20 %, less with rendering obs); ``k > 0`` samples only ``k`` per move (pool 2:
            8.1 ms) and hands them to the first ``k`` robots that finished, in robot order;
            any others keep their room for one more episode.
        eval_episodes: test episodes of ``evaluate`` (tasks with a fixed protocol ignore it).
        eval_in_chunk: end every chunk with one evaluation (``eval/<name>`` metrics).
        scan_unroll: iterations per step of the chunk's ``lax.scan`` (same updates, same
            order; larger values fuse tiny kernels on a GPU at the price of compile time).
        name: run name.
    """

    n_envs: int = 1
    steps_per_chunk: int = 100
    n_chunks: int = 10
    stack: int = 0
    data: str = "env"
    replay_size: int = 10_000
    batch_size: int = 32
    n_step: int = 1
    updates_per_step: int = 1
    learning_starts: int = 1000
    random_warmup: bool = True
    exploration: ex.ExplorationStatic | None = None
    adaptive_lr: bool = False
    stop_at_budget: bool = False
    layouts: Any = None
    resample_layouts: bool = False
    resample_pool: int = 0
    eval_episodes: int = 100
    eval_in_chunk: bool = False
    scan_unroll: int = 1
    name: str = "run"

    def __post_init__(self) -> None:
        ints = ("n_envs", "steps_per_chunk", "n_chunks", "batch_size", "n_step", "scan_unroll")
        for f in ints:
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{f} must be an integer >= 1, got {v!r}")
        for f in ("stack", "updates_per_step", "learning_starts", "replay_size"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{f} must be an integer >= 0, got {v!r}")
        if self.data not in DATA_SOURCES:
            raise ValueError(f"data must be one of {DATA_SOURCES}, got {self.data!r}")
        if self.resample_layouts and self.layouts is None:
            raise ValueError("resample_layouts needs layouts")
        p = self.resample_pool
        if isinstance(p, bool) or not isinstance(p, int) or not 0 <= p <= self.n_envs:
            raise ValueError(f"resample_pool must be an integer in [0, n_envs], got {p!r}")
        if self.stop_at_budget and self.exploration is None:
            raise ValueError("stop_at_budget needs an exploration schedule (its n_episodes)")


@dataclasses.dataclass(frozen=True)
class PresetInfo:
    """What a preset's builder tells the launcher about the trainer it built, given at
    construction (``make_trainer(..., info=...)``) and read as ``trainer.info``; every field is
    optional (a user's own trainer has the defaults).

    Attributes:
        reference_levels: the levels its curves are compared to (``contract.reference_levels``).
        static_keys: the static keys a ``**kwargs`` preset takes (None: the fields of
            ``trainer.static``).
        static_defaults: the values the preset runs them with (``show``, the type checks).
        builder: the function whose ``Args:`` document those keys (``show``).
        validate: ``validate(hyper)``, run by the launcher for every config before compiling;
            raises ValueError for a config that cannot run (a sample set with no reward).
    """

    reference_levels: tuple = ()
    static_keys: frozenset[str] | None = None
    static_defaults: Any = None
    builder: Any = None
    validate: Any = None


@dataclasses.dataclass(frozen=True)
class FixedData:
    """What a data-set factory (``registry.register_dataset``) gives a trainer: the transition
    sets it holds (the traced ``data.index`` picks one per run) and an optional check.

    Attributes:
        sets: one or more sets of equal size (``Transition`` with a leading axis ``[N]``).
        validate: ``validate(hyper)``, raising ValueError for a run its set cannot teach (it
            becomes the trainer's ``info.validate``); None: none.
    """

    sets: tuple
    validate: Any = None


def preset_info(trainer: Any) -> PresetInfo:
    """``trainer.info`` of an engine trainer. Any other program the Python API is handed (a
    user's own trainer class) may declare the same fields as plain attributes
    (``validate``, ``reference_levels``, ...): they are read here, the one place the launcher
    looks for them."""
    info = getattr(trainer, "info", None)
    if isinstance(info, PresetInfo):
        return info
    names = [f.name for f in dataclasses.fields(PresetInfo)]
    return PresetInfo(**{n: getattr(trainer, n) for n in names if hasattr(trainer, n)})


@dataclasses.dataclass(frozen=True)
class ProgramParts:
    """What the launcher reads of a training program beyond the loop contract's required
    members (``engine/loop.py``), read in one place (:func:`program_parts`): an engine
    :class:`~homing_jax.engine.trainer.Trainer`'s own, or the optional members a user's own
    program declares (None where absent).

    Attributes:
        static: its static config (a :class:`TrainStatic` for an engine trainer).
        task, learner: the bound task and learner (``show``, memory estimates, model files).
        primary_metric: the metric summaries rank by when a spec names none.
        inert_hyper: ``inert_hyper(hyper) -> {dotted key: reason}`` (the inert-key rule).
        evaluate: ``evaluate(learner_state, hyper, key)``, the greedy test (``homing-jax eval``).
        replay_static: its replay ring's static config (None: no replay).
    """

    static: Any = None
    task: Any = None
    learner: Any = None
    primary_metric: str | None = None
    inert_hyper: Any = None
    evaluate: Any = None
    replay_static: Any = None


def program_parts(trainer: Any) -> ProgramParts:
    """The :class:`ProgramParts` of ``trainer``: the one place the launcher looks for a
    program's optional members."""
    names = [f.name for f in dataclasses.fields(ProgramParts)]
    return ProgramParts(**{n: getattr(trainer, n, None) for n in names})


@struct.dataclass
class TrainHyper:
    """Traced hyper-parameters: the learner's, the exploration schedule's, the task's, the
    evaluator's and the fixed data set's choice (None where a part is absent)."""

    learner: Any = None
    exploration: Any = None
    task: Any = None
    eval: Any = None
    data: Any = None


@struct.dataclass
class TrainCarry:
    """Full training state of one run (donated between chunks).

    ``replay`` is the part that checkpoints may leave out (see ``launch/sweep.py``).
    """

    key: Array
    learner: Any
    iteration: Array  # int32, iterations done
    totals: Array  # float32 [4]: env_steps, episodes, successes, updates
    lr: Array
    env_state: Any = None  # [n] task states (data="env")
    obs: Any = None  # [n, ...] what the learner acts on (stacked when stack >= 1)
    frame: Any = None  # [n, ...] newest raw observation (replay)
    explore: Any = None  # ex.ExplorationState [n], or None
    counted: Array | None = None  # int32, episodes counted by the schedule (all robots)
    layout: Any = None  # per-robot layout fields, or None
    replay: Any = None  # rp.ReplayState, or None


@struct.dataclass
class DataHyper:
    """Traced choice of the fixed data set (when the trainer holds several)."""

    index: Any = 0


def stacked_obs_spec(task, stack: int) -> ObsSpec:
    """The observation a learner reads under frame stacking ``stack`` (0: the task's own)."""
    spec = task.obs_spec
    if stack == 0:
        return spec
    return ObsSpec(shape=(*tuple(spec.shape), stack), dtype=spec.dtype)


def replay_static_for(task, st: TrainStatic, contract: Any) -> rp.ReplayStatic:
    """The replay ring of ``task``'s frames under ``st`` (capacity split over the robots);
    ``contract`` is the task's checked :class:`~homing_jax.contract.TaskContract`."""
    spec = task.obs_spec
    stack = max(st.stack, 1)
    cap = max(st.replay_size // st.n_envs, stack + st.n_step + 1)
    same_step = contract.autoreset == "same_step"
    max_steps = contract.max_steps
    # next_step: a truncated move's last frame is the next (autoreset) slot's frame
    return rp.ReplayStatic(
        capacity=cap,
        n_streams=st.n_envs,
        frame_shape=tuple(spec.shape),
        frame_dtype=jnp.dtype(spec.dtype).name,
        stack=stack,
        batch_size=st.batch_size,
        final_capacity=cap // max_steps + 1 if same_step else 0,
        n_step=st.n_step,
    )
