"""The facing study (the DSOM paper's Figs. 4 and 5) as generic-trainer programs.

:func:`build_facing` binds a facing task, a learner and a data regime into one
:class:`~homing_jax.engine.trainer.Trainer`:

* ``regime="fixed"`` -- the paper's: a set of transitions recorded once
  (``experiments/facing/data.py``: in MJX, or on the perception table; the recording policy
  is the static key ``collect``), reused; each iteration is one update on one sample drawn
  uniformly among those whose action the learner currently allows (DSOM-Q's developmental
  mask). A set without a rewarded transition under the run's threshold is refused before
  compile (``trainer.info.validate``);
* ``regime="online"`` -- the robot acts in the simulator, one update per move; the simulator
  is the perception table (``sim="table"``, cheap) or the full MJX task (``sim="mjx"``).

Every ``eval_every`` iterations the greedy policy is scored with the paper's protocol on the
perception table (:class:`FacingPaperEval`: 42 start angles, at most 12 moves, turn noise
``eval.noise_w``), logged as ``eval/success`` (the primary metric), ``eval/reward_per_move``
and ``eval/success_unique``. The learner is ``"dsom_q"`` (the paper's) or any registered one,
e.g. ``"dqn"`` with an MLP on the retina.

Scenarios are hyper-parameters (so a sweep vmaps over them): 3 actions is ``n_b = 1e30`` (never), 5
actions ``n_b = 0`` (grown at init, ``eps_l_after = eps_l``), developmental ``n_b = N_B`` with
``eps_l -> eps_l_after``; see :func:`scenario_hyper`.

Perceptual growth: ``perception="grow"`` renders the 5-stripe retina (``tasks.facing.RETINA5``:
the paper's 3 stripes plus +-28 deg) everywhere -- table, sample sets, evaluation -- and gives
DSOM-Q the outer dims masked until ``learner.n_p`` (3 stripes: ``n_p = 1e30``; 5 from the
start: ``n_p = 0``), so growth, like the motor one, is a traced hyper-parameter of one compile.
``stripes=5`` alone gives the learner all 5 stripes from the start (any learner).
"""

from __future__ import annotations

import inspect
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from homing_jax.engine.trainer import (
    PresetInfo,
    Trainer,
    TrainHyper,
    TrainStatic,
    make_trainer,
    stacked_obs_spec,
)
from homing_jax.experiments.facing.cache import cached_table
from homing_jax.experiments.facing.collect import sample_set
from homing_jax.experiments.facing.data import COLLECT_POLICIES, DEFAULT_COLLECT
from homing_jax.experiments.facing.protocol import evaluate as paper_protocol
from homing_jax.experiments.facing.table import FacingTableEnv, FacingTableStatic
from homing_jax.learners import exploration as ex
from homing_jax.learners.dsom_q import DSOMQHyper
from homing_jax.registry import make_learner
from homing_jax.sim.robot import DriveHyper
from homing_jax.tasks import facing as fc

Array = jax.Array
REGIMES = ("fixed", "online")
NEVER = 1e30  # an n_b no run reaches: 3 actions throughout (finite, as every override must be)
SIMS = ("table", "mjx")


@struct.dataclass
class FacingEvalHyper:
    """Traced evaluation parameters: the turn noise of the test episodes."""

    noise_w: Any = 0.0


class FacingPaperEval:
    """The paper's evaluation on the perception table (fits the trainer's evaluator slot).

    Args:
        table: the perception table.
        repeats: noisy episodes per start angle.
        max_moves: moves per test episode (paper: 12).
        noise_w: default evaluation turn noise (the calibration's).
        replicate: also score the same policy on a second, independent set of test episodes
            (``success_replicate``): the mean ``|success - success_replicate|`` over tests is
            the test-noise floor that a jitter between consecutive tests must exceed.
    """

    # the task hyper fields the protocol reads: its turn noise is eval.noise_w, not task.drive
    task_reads = ("threshold",)

    def __init__(
        self,
        table,
        repeats: int = 1,
        max_moves: int = 12,
        noise_w: float = 0.0,
        replicate: bool = False,
    ):
        self.table, self.repeats, self.max_moves = table, repeats, max_moves
        self.noise_w = float(noise_w)
        self.replicate = bool(replicate)

    def eval_hyper(self) -> FacingEvalHyper:
        """The evaluation's traced parameters at their defaults."""
        return FacingEvalHyper(noise_w=self.noise_w)

    def evaluate(self, key, policy, hyper, model, eval_hyper: FacingEvalHyper) -> dict:
        """``success``, ``reward_per_move``, ``success_unique`` of the greedy ``policy``."""
        del model
        task = hyper.replace(drive=DriveHyper(noise_w=eval_hyper.noise_w))

        def one(obs):  # the paper's learners read the retina alone: no frame memory
            action, _ = policy.act(policy.init(obs[None]), obs[None], jnp.ones((1,), bool))
            return action[0]

        if not self.replicate:
            out = paper_protocol(key, one, self.table, task, self.repeats, self.max_moves)
            return {k: v for k, v in out.items() if k != "per_start"}
        k_test, k_rep = jax.random.split(key)
        out = paper_protocol(k_test, one, self.table, task, self.repeats, self.max_moves)
        rep = paper_protocol(k_rep, one, self.table, task, self.repeats, self.max_moves)
        out = {k: v for k, v in out.items() if k != "per_start"}
        return {**out, "success_replicate": rep["success"]}


def scenario_hyper(
    scenario: str, eps_l: float = 0.1, eps_l_after: float | None = None, n_b: float = 5000.0
) -> DSOMQHyper:
    """DSOM-Q hyper-parameters of a paper scenario, its other values at the paper's.

    Args:
        scenario: ``"3"`` (3 actions), ``"5"`` (5 actions from the start) or ``"dev"``
            (3 actions, the 2 slow turns added at ``n_b``).
        eps_l: Q learning rate (before growth for ``"dev"``).
        eps_l_after: learning rate after growth (``"dev"`` only; default ``eps_l``).
        n_b: growth iteration of ``"dev"``.
    """
    nb = {"3": NEVER, "5": 0.0, "dev": n_b}
    if scenario not in nb:
        raise KeyError(f"unknown scenario {scenario!r}; known: {', '.join(nb)}")
    after = eps_l if (scenario != "dev" or eps_l_after is None) else eps_l_after
    return DSOMQHyper(eps_l=eps_l, eps_l_after=after, n_b=nb[scenario])


def build_facing(
    regime: str = "fixed",
    sim: str = "table",
    learner: str = "dsom_q",
    samples: str = "table",
    collect: str | None = None,
    n_samples: int = 2000,
    sample_seed: int = 0,
    n_sample_sets: int = 1,
    n_iterations: int = 20_000,
    eval_every: int = 1000,
    eval_repeats: int = 1,
    eval_replicate: bool = False,
    max_moves: int = 12,
    calibration: str = fc.DEFAULT_CALIBRATION,
    table_step_deg: float = 0.25,
    scan_unroll: int = 1,
    n_envs: int = 1,
    stack: int = 0,
    replay_size: int = 2000,
    batch_size: int = 32,
    learning_starts: int = 200,
    n_episodes: int = 0,
    stripes: int = 3,
    perception: str = "fixed",
    name: str = "facing",
    **learner_static: Any,
) -> Trainer:
    """A facing training program (see the module docstring).

    Args:
        regime: ``"fixed"`` (a sample set) or ``"online"``.
        sim: online simulator, ``"table"`` or ``"mjx"``.
        learner: registered learner name (``"dsom_q"``, ``"dqn"``, ...).
        samples: source of the fixed set, ``"mjx"`` or ``"table"``; ``n_samples`` of them,
            collected with ``sample_seed``.
        collect: the policy that recorded the fixed set (``experiments/facing/collect.py``:
            ``"uniform"``, ``"rule"`` -- eps-greedy 0.25 around the hand-made 5-action rule,
            ``"learner"`` -- the learner's own eps-greedy 0.25 while it learns online); None:
            ``DEFAULT_COLLECT`` for the calibrations with their own sets (``paper_rule``),
            ``"uniform"`` for the earlier ones. Refused in the online regime (no set).
        n_sample_sets: independently collected sets (seeds ``sample_seed``,
            ``sample_seed + 1``, ...), all held by the program; the traced ``data.index``
            chooses a run's set, so a sweep spreads seeds over data sets in one compile.
        n_iterations: learner updates per run (a multiple of ``eval_every``).
        eval_every: iterations between evaluations (paper: 1000).
        eval_repeats: noisy test episodes per start angle.
        eval_replicate: score each test twice on independent episodes (metric
            ``eval/success_replicate``): the measured test-noise floor.
        max_moves: moves per episode (paper: 12).
        calibration: rewarded zone and evaluation noise (``tasks/facing.py::CALIBRATIONS``).
        table_step_deg: yaw step of the perception table.
        scan_unroll: iterations per step of the chunk's scan.
        n_envs: robots (online) or transitions per iteration (fixed).
        stack, replay_size, batch_size, learning_starts: for replay learners (DQN).
        n_episodes: > 0 sets the report's episodic epsilon schedule over that many episodes
            (online replay learners); 0 leaves exploration to the learner.
        stripes: retina stripes, 3 (the paper's) or 5 (plus the +-28 deg outer ones); the
            reward reads the centre 3 either way.
        perception: ``"fixed"`` or ``"grow"`` (5 stripes, the outer two opened at the traced
            ``learner.n_p``; ``dsom_q`` only).
        name: run name.
        **learner_static: static fields of the learner (DSOM-Q: ``n_units``, ``topology``,
            ...; DQN: ``network``, ``network_kwargs``, ...).

    Raises:
        ValueError: unknown regime/sim/collect, ``collect`` set in the online regime, or
            ``n_iterations`` not a positive multiple of ``eval_every``. ``trainer.info.validate``
            (called by the launcher before compiling) raises ValueError for a run whose sample
            set holds no rewarded transition under its threshold.
    """
    if regime not in REGIMES:
        raise ValueError(f"regime must be one of {REGIMES}, got {regime!r}")
    if sim not in SIMS:
        raise ValueError(f"sim must be one of {SIMS}, got {sim!r}")
    if eval_every < 1 or n_iterations < 1 or n_iterations % eval_every:
        raise ValueError(
            f"n_iterations ({n_iterations}) must be a positive multiple of eval_every "
            f"({eval_every} >= 1)"
        )
    if regime == "online" and collect is not None:
        raise ValueError(
            f"collect={collect!r} does not act: the online regime records no sample set "
            "(the learner acts itself); leave collect unset or use regime='fixed'"
        )
    if collect is not None and collect not in COLLECT_POLICIES:
        raise ValueError(f"collect must be one of {COLLECT_POLICIES}, got {collect!r}")
    if perception not in ("fixed", "grow"):
        raise ValueError(f"perception must be 'fixed' or 'grow', got {perception!r}")
    if perception == "grow":
        if learner != "dsom_q":
            raise ValueError(f"perceptual growth needs the dsom_q learner, got {learner!r}")
        stripes = 5
        learner_static = {"dim_growth": fc.OUTER_CLONES, **learner_static}
    cal = fc.calibration(calibration)
    table = cached_table(table_step_deg, stripes=stripes, scene=cal.scene)
    env = FacingTableEnv(table, FacingTableStatic(max_steps=max_moves), cal.scene)
    retina = fc.RETINA3 if stripes == 3 else fc.RETINA5
    online_mjx = regime == "online" and sim == "mjx"
    task = fc.make_facing(cal.scene, max_steps=max_moves, retina=retina) if online_mjx else env
    agent = make_learner(learner, stacked_obs_spec(task, stack), task.num_actions, **learner_static)
    explore = ex.ExplorationStatic("episodic", n_episodes, False) if n_episodes > 0 else None
    static = TrainStatic(
        n_envs=n_envs,
        steps_per_chunk=eval_every,
        n_chunks=n_iterations // eval_every,
        stack=stack,
        data="dataset" if regime == "fixed" else "env",
        replay_size=replay_size,
        batch_size=batch_size,
        learning_starts=learning_starts,
        exploration=explore,
        eval_in_chunk=True,
        scan_unroll=scan_unroll,
        name=name,
    )
    dataset = None
    if regime == "fixed":
        seeds = range(sample_seed, sample_seed + max(n_sample_sets, 1))
        # the earlier calibrations share the facing_arena sets (10 % noise); others have sets
        # recorded by their own robot (scene, threshold, turn noise)
        own = None if cal.scene == "facing_arena" else calibration
        if collect is None:
            collect = "uniform" if own is None else DEFAULT_COLLECT
        dataset = [
            sample_set(
                samples, n_samples, s, stripes=stripes, calibration_name=own, collect=collect
            )
            for s in seeds
        ]
    evaluator = FacingPaperEval(
        table, eval_repeats, max_moves, cal.eval_noise_w, replicate=eval_replicate
    )
    validate = None
    if dataset is not None:
        validate = _rewarded_check(dataset, list(seeds), f"{samples}/{collect}", calibration)
    # the static keys a preset built on this function takes (`homing-jax show`, overrides)
    params = inspect.signature(build_facing).parameters
    info = PresetInfo(
        calibration=cal,
        static_keys=frozenset(params) - {"learner_static"},
        static_defaults={k: p.default for k, p in params.items() if k != "learner_static"},
        builder=build_facing,  # its Args: document the keys (`homing-jax show`)
        validate=validate,
    )
    return make_trainer(
        task,
        agent,
        static,
        dataset=dataset,
        evaluator=evaluator,
        primary_metric="eval/success",
        info=info,
    )


def _rewarded_check(dataset, seeds, source: str, cal_name: str):
    """``validate(hyper)``: refuse a run whose sample set has no rewarded transition at its
    threshold (every TD target would be 0, Q stays 0 and the greedy policy never stops)."""
    from homing_jax.experiments.facing.data import rewarded_count

    cache: dict[tuple[int, float], int] = {}

    def validate(hyper) -> None:
        index = 0 if hyper.data is None else int(jnp.clip(hyper.data.index, 0, len(seeds) - 1))
        thr = float(hyper.task.threshold)
        if (index, thr) not in cache:
            cache[(index, thr)] = rewarded_count(dataset[index], thr)
        if cache[(index, thr)] == 0:
            raise ValueError(
                f"sample set {index} (seed {seeds[index]}, {source}, calibration {cal_name!r}, "
                f"threshold {thr:g}) holds no rewarded transition: every TD target is 0 and "
                "the learner cannot learn to stop; pick another set (data.index / sample_seed) "
                "or a recording policy that reaches the rewarded zone (collect)"
            )

    return validate


def facing_hyper(trainer: Trainer, **scenario: Any) -> TrainHyper:
    """The trainer's defaults with the calibration's threshold and turn noise and a paper
    scenario."""
    hyper = trainer.default_hyper()
    cal = trainer.info.calibration
    drive = hyper.task.drive.replace(noise_w=cal.train_noise_w)  # the robot's turn noise
    task = hyper.task.replace(threshold=cal.threshold, drive=drive)
    learner = scenario_hyper(**scenario) if scenario else hyper.learner
    return hyper.replace(task=task, learner=learner)
