"""The facing study's data-set and evaluator kinds: the generic preset's ``data`` and ``eval``
slots (``registry.DATASETS`` / ``registry.EVALUATORS``), so the study is a value of ``generic``::

    preset = "generic"
    [overrides]
    task = { name = "facing_table", calibration = "paper_rule" }
    learner = { name = "dsom_q" }
    train = { steps_per_chunk = 1000, n_chunks = 20, eval_in_chunk = true }
    data = { name = "facing_samples", collect = "rule" }     # the fixed sample set(s)
    eval = { name = "facing_paper" }                          # the paper's test, eval/success

Both read what they need of the task it is built for: its calibration (the task's static
``calibration``: the arena, the rewarded zone, the turn noises), its stripes (the observation
width) and its episode length.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from homing_jax.engine.trainer_types import FixedData
from homing_jax.experiments.facing.cache import cached_table
from homing_jax.experiments.facing.collect import sample_set
from homing_jax.experiments.facing.data import COLLECT_POLICIES, DEFAULT_COLLECT, rewarded_count
from homing_jax.experiments.facing.protocol import evaluate as paper_protocol
from homing_jax.sim.robot import DriveHyper
from homing_jax.tasks import facing as fc

SOURCES = ("table", "mjx")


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
    primary_metric = "success"  # logged as eval/success: what a facing sweep ranks by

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


def _calibration_of(task: Any, what: str) -> str:
    name = getattr(task.static, "calibration", None)
    if name is None:
        raise ValueError(
            f"{what} needs a facing task with a calibration (task.calibration = "
            f"{fc.DEFAULT_CALIBRATION!r}, ...); {type(task).__name__} has none"
        )
    return name


def paper_test(
    task: Any, repeats: int = 1, replicate: bool = False, step_deg: float = 0.25
) -> FacingPaperEval:
    """The paper's test of a facing task (evaluator kind ``"facing_paper"``): 42 start
    angles, the task's episode length, the calibration's evaluation turn noise (traced as
    ``eval.noise_w``), on the perception table of the task's arena and stripes.

    Args:
        task: a facing task with a calibration (``facing_table`` or the MJX ``facing``).
        repeats: noisy test episodes per start angle.
        replicate: score every test twice on independent episodes (``eval/success_replicate``,
            the test-noise floor).
        step_deg: yaw step of the test's perception table.
    """
    cal = fc.calibration(_calibration_of(task, "the facing_paper evaluator"))
    stripes = int(task.obs_spec.shape[-1])
    table = cached_table(step_deg, stripes=stripes, scene=cal.scene)
    return FacingPaperEval(table, repeats, int(task.static.max_steps), cal.eval_noise_w, replicate)


def facing_samples(
    task: Any,
    source: str = "table",
    collect: str | None = None,
    n_samples: int = 2000,
    seed: int = 0,
    n_sets: int = 1,
) -> FixedData:
    """The fixed sample sets of the facing study (data kind ``"facing_samples"``), recorded
    once by ``collect`` in the task's calibration (cached) and reused.

    Args:
        task: a facing task with a calibration (its stripes are the sets' observation width).
        source: where the sets are recorded, ``"table"`` (the perception table) or ``"mjx"``.
        collect: the recording policy (``experiments/facing/collect.py``: ``"uniform"``,
            ``"rule"``, ``"learner"``); None: ``DEFAULT_COLLECT`` for the calibrations with
            their own sets, ``"uniform"`` for the earlier ``facing_arena`` ones.
        n_samples: transitions per set.
        seed: the first set's recording seed; set ``i`` has ``seed + i``.
        n_sets: independently recorded sets, all held by the program (the traced
            ``data.index`` picks a run's set: a sweep spreads seeds over sets in one compile).

    Raises:
        ValueError: unknown ``source`` or ``collect``, ``n_sets < 1``, a task without a
            calibration. The returned ``validate(hyper)`` refuses a run whose set holds no
            rewarded transition under its threshold.
    """
    if source not in SOURCES:
        raise ValueError(f"data.source must be one of {SOURCES}, got {source!r}")
    if collect is not None and collect not in COLLECT_POLICIES:
        raise ValueError(f"data.collect must be one of {COLLECT_POLICIES}, got {collect!r}")
    if n_sets < 1:
        raise ValueError(f"data.n_sets must be >= 1, got {n_sets}")
    name = _calibration_of(task, "the facing_samples data")
    # the earlier calibrations share the facing_arena sets (10 % noise); others have sets
    # recorded by their own robot (scene, threshold, turn noise)
    own = None if fc.calibration(name).scene == "facing_arena" else name
    if collect is None:
        collect = "uniform" if own is None else DEFAULT_COLLECT
    stripes = int(task.obs_spec.shape[-1])
    seeds = list(range(seed, seed + n_sets))
    sets = tuple(
        sample_set(source, n_samples, s, stripes=stripes, calibration_name=own, collect=collect)
        for s in seeds
    )
    return FixedData(sets, _rewarded_check(sets, seeds, f"{source}/{collect}", name))


def _rewarded_check(sets, seeds, source: str, cal_name: str):
    """``validate(hyper)``: refuse a run whose sample set has no rewarded transition at its
    threshold (every TD target would be 0, Q stays 0 and the greedy policy never stops)."""
    cache: dict[tuple[int, float], int] = {}

    def validate(hyper) -> None:
        index = 0 if hyper.data is None else int(jnp.clip(hyper.data.index, 0, len(seeds) - 1))
        thr = float(hyper.task.threshold)
        if (index, thr) not in cache:
            cache[(index, thr)] = rewarded_count(sets[index], thr)
        if cache[(index, thr)] == 0:
            raise ValueError(
                f"sample set {index} (seed {seeds[index]}, {source}, calibration {cal_name!r}, "
                f"threshold {thr:g}) holds no rewarded transition: every TD target is 0 and "
                "the learner cannot learn to stop; pick another set (data.index / sample_seed) "
                "or a recording policy that reaches the rewarded zone (collect)"
            )

    return validate
