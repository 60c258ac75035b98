"""DSOM-Q trainers of the facing task (the paper's Figs. 4 and 5), following ``training.loop``.

Two data regimes (``FacingTrainStatic.regime``):

* ``"fixed"`` -- the paper's: a set of transitions collected once with a random policy
  (:func:`collect_samples_mjx` in MJX, or :func:`collect_samples_table`), reused; each iteration
  is one DSOM-Q update on one sample drawn uniformly among those whose action the learner
  currently allows (its developmental mask).
* ``"online"`` -- the agent acts epsilon-greedily in the simulator, one update per move; the
  simulator is the perception table (``sim="table"``, cheap) or the full MJX task
  (``sim="mjx"``: physics, camera and retina every move; for GPUs).

Every ``eval_every`` iterations the greedy policy is scored with the paper's protocol on the
perception table (``facing_eval.evaluate``), so one chunk = ``eval_every`` iterations + one
evaluation, and ``run_chunk`` returns metrics with a leading axis of length 1:
``eval/success`` (also as ``eval/score``), ``eval/reward_per_move``, ``eval/success_unique``,
``iteration`` (int32, iterations done), ``train/td_abs`` (mean |TD error| over the chunk),
``train/reward`` (mean reward of the transitions learned from), ``train/num_allowed``
(actions allowed at the end).

Scenarios are hyper-parameters (so a sweep vmaps over them): 3 actions is ``n_b = inf``, 5
actions ``n_b = 0`` (grown at init, ``eps_l_after = eps_l``), developmental ``n_b = N_B`` with
``eps_l -> eps_l_after``; see :func:`scenario_hyper`.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from homing_jax.learners.base import Transition
from homing_jax.learners.dsom_q import DSOMQ, DSOMQHyper, DSOMQState, DSOMQStatic
from homing_jax.sim.robot import DriveHyper
from homing_jax.tasks.core import EnvState
from homing_jax.tasks.facing import (
    FacingHyper,
    FacingTask,
    PerceptionTable,
    table_move,
    table_retina,
)
from homing_jax.training.facing_eval import evaluate

Array = jax.Array
REGIMES = ("fixed", "online")
SIMS = ("table", "mjx")


@dataclasses.dataclass(frozen=True)
class FacingTrainStatic:
    """Static config of a facing training run.

    Attributes:
        regime: ``"fixed"`` (sample set) or ``"online"``.
        sim: online simulator, ``"table"`` or ``"mjx"``.
        n_iterations: learner updates per run (a multiple of ``eval_every``).
        eval_every: iterations between evaluations (paper: 1000).
        eval_repeats: noisy episodes per start angle (1 is enough when evaluation is noise-free).
        max_moves: moves per episode (paper: 12).
        learner: DSOM-Q shapes and action schedule (paper: 64 units, small world, 1 link).
        scan_unroll: iterations per step of the chunk's ``lax.scan`` (the same updates in the
            same order). A DSOM-Q update is a few tiny kernels, so on a GPU a chunk is bound by
            kernel launches; unrolling lets XLA fuse across iterations (8: 1.26x faster chunks
            on an H100, but a 5x longer compile, see benchmarks/RESULTS.md). 1 keeps compiles
            shortest.
        name: run name.
    """

    regime: str = "fixed"
    sim: str = "table"
    n_iterations: int = 20_000
    eval_every: int = 1000
    eval_repeats: int = 1
    max_moves: int = 12
    learner: DSOMQStatic = DSOMQStatic()
    scan_unroll: int = 1
    name: str = "facing"

    def __post_init__(self):
        if self.regime not in REGIMES:
            raise ValueError(f"regime must be one of {REGIMES}, got {self.regime!r}")
        if self.sim not in SIMS:
            raise ValueError(f"sim must be one of {SIMS}, got {self.sim!r}")
        if self.n_iterations % self.eval_every:
            raise ValueError("n_iterations must be a multiple of eval_every")
        if not isinstance(self.scan_unroll, int) or self.scan_unroll < 1:
            raise ValueError(f"scan_unroll must be an int >= 1, got {self.scan_unroll!r}")


@struct.dataclass
class FacingTrainHyper:
    """Traced hyper-parameters.

    Attributes:
        learner: DSOM-Q parameters (scenario via ``n_b``, ``eps_l``, ``eps_l_after``).
        task: task parameters of the training data (turn noise, threshold).
        eval_noise_w: turn noise during evaluation (0: deterministic, as the hand-made
            scores the paper quotes; see docs/facing.md).
    """

    learner: DSOMQHyper = DSOMQHyper()
    task: FacingHyper = FacingHyper()
    eval_noise_w: float | Array = 0.0


def scenario_hyper(
    scenario: str, eps_l: float = 0.1, eps_l_after: float | None = None, n_b: float = 5000.0
) -> FacingTrainHyper:
    """Hyper-parameters of a paper scenario with its other values at the paper's.

    Args:
        scenario: ``"3"`` (3 actions), ``"5"`` (5 actions from the start) or ``"dev"``
            (3 actions, the 2 slow turns added at ``n_b``).
        eps_l: Q learning rate (before growth for ``"dev"``).
        eps_l_after: learning rate after growth (``"dev"`` only; default ``eps_l``).
        n_b: growth iteration of ``"dev"``.
    """
    after = eps_l if eps_l_after is None else eps_l_after
    nb = {"3": math.inf, "5": 0.0, "dev": n_b}
    if scenario not in nb:
        raise KeyError(f"unknown scenario {scenario!r}; known: {', '.join(nb)}")
    after = eps_l if scenario != "dev" else after
    return FacingTrainHyper(learner=DSOMQHyper(eps_l=eps_l, eps_l_after=after, n_b=nb[scenario]))


@struct.dataclass
class TableEnv:
    """Online table-simulator state of one robot: yaw, current retina, moves in episode."""

    yaw_rad: Array
    obs: Array
    step: Array


@struct.dataclass
class MjxEnv:
    """Online MJX state of one robot and its current retina (not re-rendered per update)."""

    state: EnvState
    obs: Array


@struct.dataclass
class FacingCarry:
    """Training carry of one run."""

    key: Array
    learner: DSOMQState
    env: TableEnv | MjxEnv
    iteration: Array


def table_reset(key: Array, table: PerceptionTable) -> TableEnv:
    yaw = jax.random.uniform(key, (), minval=-jnp.pi, maxval=jnp.pi)
    return TableEnv(yaw_rad=yaw, obs=table_retina(table, yaw), step=jnp.int32(0))


def table_env_step(key, table, env: TableEnv, action, hyper: FacingHyper, max_moves: int):
    """One online move on the table with autoreset: ``(env, transition)``."""
    k_move, k_reset = jax.random.split(key)
    yaw, obs, r = table_move(k_move, table, env.yaw_rad, action, hyper)
    terminated = r > 0
    truncated = (env.step + 1 >= max_moves) & ~terminated
    tr = Transition(env.obs, action, r, obs, terminated, truncated)
    fresh = table_reset(k_reset, table)
    done = terminated | truncated
    new = jax.tree.map(lambda a, b: jnp.where(done, a, b), fresh, TableEnv(yaw, obs, env.step + 1))
    return new, tr


class FacingTrainer:
    """DSOM-Q on the facing task (fits ``training.loop.Trainer``).

    Args:
        static: run configuration.
        table: the perception table (evaluation; the simulator of ``sim="table"``).
        samples: the fixed sample set, a :class:`Transition` of arrays with leading axis
            ``[n_samples]`` (``regime="fixed"`` only).
        task: the MJX task (``regime="online"`` with ``sim="mjx"`` only).
    """

    def __init__(
        self,
        static: FacingTrainStatic,
        table: PerceptionTable,
        samples: Transition | None = None,
        task: FacingTask | None = None,
    ):
        if static.regime == "fixed" and samples is None:
            raise ValueError("regime 'fixed' needs a sample set")
        if static.regime == "online" and static.sim == "mjx" and task is None:
            raise ValueError("sim 'mjx' needs the FacingTask")
        self.static = static
        self.name = static.name
        self.primary_metric = "eval/success"
        self.table = table
        self.samples = None
        if samples is not None:
            self.samples = jax.tree.map(jnp.asarray, samples)
            # Indices of the samples usable before / after the motor growth: drawing one of
            # them uniformly is the paper's "sample that uses an allowed action", O(1) per step.
            actions = np.asarray(samples.action)
            self._usable = tuple(
                jnp.asarray(np.flatnonzero(static.learner.mask(g)[actions]), jnp.int32)
                for g in (False, True)
            )
            if min(u.shape[0] for u in self._usable) == 0:
                raise ValueError("the sample set has no transition with an allowed action")
        self.task = task
        self.learner = DSOMQ(static.learner)
        self.iterations_per_chunk = static.eval_every
        self.n_chunks = static.n_iterations // static.eval_every

    def default_hyper(self) -> FacingTrainHyper:
        """Developmental scenario with the paper's values."""
        return scenario_hyper("dev", eps_l=0.1, eps_l_after=0.01)

    def learner_state(self, carry: FacingCarry) -> DSOMQState:
        """The DSOM-Q state."""
        return carry.learner

    def _env_init(self, key, hyper):
        if self.static.regime == "online" and self.static.sim == "mjx":
            state, ts = self.task.reset(key, hyper.task, self.task.scene.mjx_model)
            return MjxEnv(state=state, obs=ts.obs)
        return table_reset(key, self.table)

    def init(self, key: Array, hyper: FacingTrainHyper) -> FacingCarry:
        """Fresh learner (seeded by ``key``) and environment."""
        k_learn, k_env, k_run = jax.random.split(key, 3)
        return FacingCarry(
            key=k_run,
            learner=self.learner.init(k_learn, hyper.learner),
            env=self._env_init(k_env, hyper),
            iteration=jnp.int32(0),
        )

    def _transition(self, key, carry: FacingCarry, hyper):
        """Data for one update: ``(env, transition)``."""
        st = self.static
        if st.regime == "fixed":
            before, after = self._usable
            k_b, k_a = jax.random.split(key)
            i = jnp.where(
                carry.learner.grown,
                after[jax.random.randint(k_a, (), 0, after.shape[0])],
                before[jax.random.randint(k_b, (), 0, before.shape[0])],
            )
            return carry.env, jax.tree.map(lambda x: x[i], self.samples)
        k_act, k_env = jax.random.split(key)
        a = self.learner.act(k_act, carry.learner, carry.env.obs, hyper.learner, True)
        if st.sim == "table":
            return table_env_step(k_env, self.table, carry.env, a, hyper.task, st.max_moves)
        return self._mjx_env_step(k_env, carry.env, a, hyper)

    def _mjx_env_step(self, key, env: MjxEnv, action, hyper):
        state, ts = self.task.step(key, env.state, action, hyper.task, self.task.scene.mjx_model)
        tr = Transition(env.obs, action, ts.reward, ts.final_obs, ts.terminated, ts.truncated)
        return MjxEnv(state=state, obs=ts.obs), tr

    def _iteration(self, carry: FacingCarry, hyper: FacingTrainHyper):
        key, k_data, k_upd = jax.random.split(carry.key, 3)
        env, tr = self._transition(k_data, carry, hyper)
        learner, m = self.learner.update(k_upd, carry.learner, tr, hyper.learner)
        new = FacingCarry(key=key, learner=learner, env=env, iteration=carry.iteration + 1)
        return new, (jnp.abs(m["td_error"]), tr.reward)

    def evaluate(self, key: Array, learner: DSOMQState, hyper: FacingTrainHyper) -> dict:
        """Paper protocol on the table with the greedy policy of ``learner``."""
        eval_task = hyper.task.replace(drive=DriveHyper(noise_w=hyper.eval_noise_w))

        def policy(obs):
            return self.learner.greedy(learner, obs, hyper.learner)

        st = self.static
        return evaluate(key, policy, self.table, eval_task, st.eval_repeats, st.max_moves)

    def run_chunk(
        self, carry: FacingCarry, hyper: FacingTrainHyper
    ) -> tuple[FacingCarry, dict[str, Array]]:
        """``eval_every`` iterations then one evaluation (metrics: see module docstring)."""
        carry, (td_abs, reward) = jax.lax.scan(
            lambda c, _: self._iteration(c, hyper),
            carry,
            None,
            length=self.iterations_per_chunk,
            unroll=self.static.scan_unroll,
        )
        key, k_eval = jax.random.split(carry.key)
        carry = carry.replace(key=key)
        ev = self.evaluate(k_eval, carry.learner, hyper)
        metrics = {
            "eval/score": ev["success"],
            "eval/success": ev["success"],
            "eval/reward_per_move": ev["reward_per_move"],
            "eval/success_unique": ev["success_unique"],
            "iteration": carry.iteration,
            "train/td_abs": td_abs.mean(),
            "train/reward": reward.mean(),
            "train/num_allowed": jnp.sum(carry.learner.mask).astype(jnp.int32),
        }
        return carry, jax.tree.map(lambda x: jnp.asarray(x)[None], metrics)


# ---------------------------------------------------------------------------------- presets

# scenario name -> (scenario_hyper args); the paper's Figs. 4 and 5 settings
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


def build_trainer(
    regime: str = "fixed",
    sim: str = "table",
    samples: str = "mjx",
    n_samples: int = 2000,
    table_step_deg: float = 0.25,
    **static,
) -> FacingTrainer:
    """A :class:`FacingTrainer` with the cached table and sample set (see ``facing_data``)."""
    from homing_jax.training import facing_data  # imports this module: keep it lazy

    table = facing_data.cached_table(table_step_deg)
    data = facing_data.cached_samples(samples, n_samples) if regime == "fixed" else None
    task = None
    if regime == "online" and sim == "mjx":
        from homing_jax.tasks.facing import make_facing

        task = make_facing()
    return FacingTrainer(FacingTrainStatic(regime=regime, sim=sim, **static), table, data, task)


def _overrides(setting: str) -> dict[str, float]:
    h = scenario_hyper(**PAPER_SETTINGS[setting]).learner
    return {"learner.n_b": h.n_b, "learner.eps_l": h.eps_l, "learner.eps_l_after": h.eps_l_after}


def _register_presets() -> None:
    from homing_jax.training.presets import register_preset

    def facing(**kw):
        """DSOM-Q facing (paper values; developmental 0.1 -> 0.01 at N_B = 5000)."""
        return build_trainer(**kw), {}

    register_preset("facing", facing, description=facing.__doc__, overwrite=True)
    for name in PAPER_SETTINGS:

        def preset(setting=name, **kw):
            return build_trainer(**kw), _overrides(setting)

        register_preset(f"facing_{name}", preset, description=f"facing, {name}", overwrite=True)


_register_presets()
