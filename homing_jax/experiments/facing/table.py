"""The facing task on its perception table: the same robot and reward without physics.

:class:`FacingTableEnv` follows the env protocol (``tasks/core.py``) with the ``same_step``
autoreset: a move turns the robot's yaw by the action's calibrated angle (times the drive's
turn noise, ``tasks/facing.py::table_move``), the retina is read from the table, a rewarded
stop ends the episode (terminated), ``max_moves`` moves truncate it. It is the cheap simulator
of the DSOM paper's online regime and lets any learner train on the facing task in
microseconds per move; ``model`` arguments are accepted and ignored.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from homing_jax.experiments.facing.cache import cached_table
from homing_jax.tasks import facing as fc
from homing_jax.tasks.core import Timestep, tree_where
from homing_jax.tasks.facing import (
    ACTION_NAMES,
    REFERENCE_LEVELS,
    RETINA3,
    RETINA5,
    FacingHyper,
    FacingTask,
    PerceptionTable,
    make_facing,
    reward_of,
    table_move,
    table_retina,
    task_hyper,
)
from homing_jax.types import ObsSpec

Array = jax.Array


@struct.dataclass
class TableState:
    """One robot on the table: yaw, moves in the episode and the return so far."""

    yaw_rad: Array
    step: Array
    episode_return: Array


@dataclasses.dataclass(frozen=True)
class FacingTableStatic:
    """Static config: moves per episode (paper: 12); ``autoreset`` is always ``same_step``;
    ``calibration`` (a name of ``tasks/facing.py::CALIBRATIONS``, or None: the default
    calibration's threshold and noise) sets the defaults of the traced task parameters."""

    max_steps: int = 12
    autoreset: str = "same_step"
    calibration: str | None = None

    def __post_init__(self) -> None:
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        if self.autoreset != "same_step":
            raise ValueError("the table env resets in the same step only")


class FacingTableEnv:
    """The facing task on a :class:`PerceptionTable` (see the module docstring)."""

    num_actions = 5
    action_names = ACTION_NAMES
    obs_spec = ObsSpec(shape=(3,), dtype=jnp.float32)
    reference_levels = REFERENCE_LEVELS  # the paper's hand-made scores (contract.py)
    # the task contract (homing_jax/contract.py)
    capabilities = frozenset({"relabel", "inert_hyper", "scene_twin"})
    success_metric = "success"
    relabel_reads = ("threshold",)

    def __init__(
        self,
        table: PerceptionTable,
        static: FacingTableStatic = FacingTableStatic(),
        arena: str = "facing_arena",
    ):
        self.table = table
        self.static = static
        self.arena = arena  # the scene the table was rendered in (what an episode video films)
        # the table's stripes: 3, or 5 for perceptual growth (tasks/facing.py::RETINA5)
        self.obs_spec = ObsSpec(shape=(int(table.retina.shape[-1]),), dtype=jnp.float32)

    def scene_twin(self) -> FacingTask:
        """The MJX facing task this table tabulates: its arena, its stripes, its episode length
        (what an episode video runs and films)."""
        retina = RETINA5 if int(self.obs_spec.shape[-1]) == 5 else RETINA3
        st = self.static
        return make_facing(
            self.arena, max_steps=st.max_steps, retina=retina, calibration=st.calibration
        )

    def default_hyper(self) -> FacingHyper:
        """The facing task's traced parameters: the calibration's reward threshold and
        training turn noise (``static.calibration``; None: :class:`FacingHyper`'s)."""
        cal = self.static.calibration
        return FacingHyper() if cal is None else task_hyper(cal)

    def inert_hyper(self, hyper: FacingHyper | None = None) -> dict[str, str]:
        """Fields of :class:`FacingHyper` the table never reads (it turns in place, has no
        position)."""
        why = "the perception table turns in place and has no position"
        return {
            "drive.noise_v": f"task.drive.noise_v is never read: {why} (no linear motion)",
            "spawn_jitter_m": f"task.spawn_jitter_m is never read: {why}",
        }

    def relabel(self, transition, hyper: FacingHyper):
        """A recorded transition's reward and termination judged by ``hyper`` (the reward of
        a move depends only on its action and the retina it reached), so one sample set
        serves every calibration and a sweep may vary ``task.threshold``."""
        reward = reward_of(transition.next_obs, transition.action, hyper.threshold)
        return transition.replace(reward=reward, terminated=reward > 0)

    def _fresh(self, key: Array) -> tuple[TableState, Array]:
        yaw = jax.random.uniform(key, (), minval=-jnp.pi, maxval=jnp.pi)
        zero = jnp.float32(0.0)
        return TableState(yaw, jnp.int32(0), zero), table_retina(self.table, yaw)

    @staticmethod
    def _metrics(success, done, ret, n) -> dict[str, Array]:
        f = jnp.float32
        return {
            "success": success.astype(f),
            "collision": f(0.0),
            "episode_done": done.astype(f),
            "episode_return": jnp.where(done, ret, 0.0).astype(f),
            "episode_length": jnp.where(done, n, 0).astype(f),
        }

    def reset(self, key: Array, hyper: FacingHyper, model=None) -> tuple[TableState, Timestep]:
        """A random yaw in [-pi, pi) and its retina (``first`` Timestep, zero reward)."""
        del hyper, model
        state, obs = self._fresh(key)
        false = jnp.bool_(False)
        metrics = self._metrics(false, false, jnp.float32(0.0), 0)
        return state, Timestep(obs, jnp.float32(0.0), false, false, jnp.bool_(True), obs, metrics)

    def step(self, key: Array, state: TableState, action: Array, hyper: FacingHyper, model=None):
        """One move; an ended episode restarts in the same call (``final_obs`` keeps its last
        retina)."""
        del model
        k_move, k_reset = jax.random.split(key)
        new_yaw, obs, reward = table_move(k_move, self.table, state.yaw_rad, action, hyper)
        terminated = reward > 0
        n = state.step + 1
        truncated = (n >= self.static.max_steps) & ~terminated
        done = terminated | truncated
        ret = state.episode_return + reward
        moved = TableState(new_yaw, n, ret.astype(jnp.float32))
        fresh, obs0 = self._fresh(k_reset)
        new = tree_where(done, fresh, moved)
        metrics = self._metrics(terminated, done, ret, n)
        ts = Timestep(
            jnp.where(done, obs0, obs),
            reward.astype(jnp.float32),
            terminated,
            truncated,
            done,
            obs,
            metrics,
        )
        return new, ts


def make_facing_table(
    scene: str | None = None,
    *,
    calibration: str | None = fc.DEFAULT_CALIBRATION,
    table: PerceptionTable | None = None,
    step_deg: float = 0.25,
    max_steps: int = 12,
    stripes: int = 3,
) -> FacingTableEnv:
    """The facing table env of ``scene`` (its cached perception table of ``stripes`` stripes,
    3 or 5, and yaw step ``step_deg``, unless ``table``).

    Args:
        scene: the arena; None: the calibration's (``"facing_arena"`` without one).
        calibration: a name of ``tasks/facing.py::CALIBRATIONS`` (default: the paper's rule):
            its arena, and its threshold and training turn noise as the task's hyper defaults;
            None: :class:`FacingHyper`'s values in ``scene`` (no sample sets, no paper test).

    Raises:
        ValueError: ``scene`` is not the calibration's; ``stripes`` not 3 or 5.
    """
    arena = scene or (fc.calibration(calibration).scene if calibration else "facing_arena")
    static = FacingTableStatic(max_steps=max_steps, calibration=calibration)
    if calibration is not None and fc.calibration(calibration).scene != arena:
        raise ValueError(
            f"calibration {calibration!r} is of scene {fc.calibration(calibration).scene!r}, "
            f"not {arena!r}; name a calibration of {arena!r} or calibration=None"
        )
    if table is None:
        table = cached_table(step_deg, stripes=stripes, scene=arena)
    return FacingTableEnv(table, static, arena)
