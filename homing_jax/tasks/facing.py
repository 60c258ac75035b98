"""The DSOM paper's facing task (Dutech et al., "Self-organizing developmental RL"), in MJX.

A differential-drive robot stands in a red arena in front of a blue diamond and turns in place.
Five actions (paper order, the DSOM-Q learner's default): 0 turn-right, 1 turn-left (34 deg),
2 stop, 3 turn-right-slowly, 4 turn-left-slowly (20 deg). A turn is ``v = 0`` and a constant
``w`` held for ``drive.substeps`` physics steps, then ``settle_substeps`` steps of zero command so
the robot is at rest when it perceives; ``w`` is scaled by ``turn_gain``, calibrated so that the
MJX servos achieve the nominal angle (see :func:`measure_turns`). The turn is noisy through
``DriveHyper.noise_w`` (multiplicative Gaussian noise on ``w``; default 10 %). Stop is no motion.

Perception: the retina (``sensors.retina``) of the camera image, three stripes 2 deg wide at
+16, 0, -16 deg (B1 left, B2 centre, B3 right), each the ratio of blue pixels. Reward +1 when
the robot *stops* while ``0.7 B1 + B2 + 0.7 B3 > 1.4`` (terminated), else 0; 12 moves truncate.
The 5-stripe retina (:data:`RETINA5`, for perceptual growth) appends two outer stripes at
+28 / -28 deg (B0 far left, B4 far right; inside the camera's +-31.1 deg half-fov) as dims 3
and 4; the reward still reads dims 0-2, so every score and calibration is unchanged.
Each episode starts at the spawn site with a uniform random yaw (optional position jitter).

Perception table. Because the robot turns in place, its retina is a function of its yaw only;
:func:`perception_table` renders it once with the MJX camera on a fine yaw grid, and
:func:`table_move` simulates a move by yaw kinematics (the calibrated angle times the same
multiplicative noise) plus periodic linear interpolation of the table. Evaluation and the
fixed-sample-set trainer use it; ``tests/test_facing.py`` checks it against the MJX rollout.
Yaw 0 faces the diamond; positive yaw is to the left (counter-clockwise).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from mujoco import mjx

from homing_jax.contract import ReferenceLevel
from homing_jax.sensors.camera import CameraStatic, make_camera, render
from homing_jax.sensors.retina import RetinaStatic, retina
from homing_jax.sim import robot
from homing_jax.sim.robot import DriveHyper, DriveStatic, drive, kinematics
from homing_jax.sim.scene import Scene, load_scene
from homing_jax.tasks.core import RobotTask, RobotTaskStatic, Sensed
from homing_jax.types import ObsSpec

Array = jax.Array

ACTION_NAMES = ("turn-right", "turn-left", "stop", "turn-right-slowly", "turn-left-slowly")
STOP = 2
# Nominal yaw change of each action (deg; positive = left / counter-clockwise).
ACTION_ANGLES_DEG = (-34.0, 34.0, 0.0, -20.0, 20.0)
# The paper's evaluation start angles; "and their symmetric" -> see start_angles_deg.
PAPER_ANGLES_DEG = (0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 25, 30, 35, 40, 45, 50, 90, 180)
STRIPE_WEIGHTS = (0.7, 1.0, 0.7)
# The paper's scores of its best hand-made policies over the 42 starts, by number of actions
# (docs/facing.md); the curves of a facing sweep show them (contract: ``reference_levels``).
PAPER_HAND_MADE_SCORES = {3: 0.138, 5: 0.39}
REFERENCE_LEVELS = tuple(
    ReferenceLevel(v, f"paper: best hand-made policy, {n} actions", ("eval/success",))
    for n, v in PAPER_HAND_MADE_SCORES.items()
)
# The paper's stripes and the 5-stripe retina of perceptual growth: the outer two come *after*
# the paper's three so that dims 0-2 (what the reward and a 3-stripe learner read) never move.
# +-28 deg, not wider: the camera's half-fov is 31.1 deg and a stripe is 2 deg wide.
RETINA3 = RetinaStatic(positions=(16.0, 0.0, -16.0), width=2.0, units="deg", hfov_deg=62.2)
RETINA5 = RetinaStatic(
    positions=(16.0, 0.0, -16.0, 28.0, -28.0), width=2.0, units="deg", hfov_deg=62.2
)
# Perceptual growth: (new dim, source dim) -- each outer stripe starts as a clone of its
# neighbour (+28 <- +16, -28 <- -16), the paper's "cloning a few of these values".
OUTER_CLONES = ((3, 0), (4, 2))
# Free-joint height of the robot at rest on the floor: spawning there (not at 0) makes the first
# move of an episode turn as far as the later ones (at 0 the robot drops 1.4 mm and slips).
REST_Z_M = -0.00136


@dataclasses.dataclass(frozen=True)
class Calibration:
    """How the arena is built and scored: scene, rewarded zone and the robot's turn noise.

    Attributes:
        threshold: reward threshold on ``0.7 B1 + B2 + 0.7 B3`` (the paper's: 1.4).
        eval_noise_w: relative std of a turn during evaluation (0: deterministic).
        scene: the arena (its diamond's size sets the stripe values, hence the zone).
        train_noise_w: relative std of a turn when the sample sets are recorded and in the
            online simulator; the paper's robot has one noise, so ``paper_rule`` uses one
            value for both (the older calibrations keep 10 % for training).
    """

    threshold: float
    eval_noise_w: float
    scene: str = "facing_arena"
    train_noise_w: float = 0.1


CALIBRATIONS = {
    # the paper's reward rule as written (threshold 1.4, weights 0.7 / 1 / 0.7); fitted: the
    # diamond's size (facing_arena_paper, 0.948 x) and ONE turn noise (9 %, samples and test),
    # so that the computed optimal 3- and 5-action policies score 0.138 / 0.39
    # (benchmarks/results/facing_optimum.json, docs/facing.md)
    "paper_rule": Calibration(
        threshold=1.4, eval_noise_w=0.09, scene="facing_arena_paper", train_noise_w=0.09
    ),
    # the robustness neighbours of paper_rule (docs/facing.md, "Robustness"): the rewarded zone
    # one grid row (0.25 deg) narrower / wider (3 / 5 rewarded rows of the table instead of 4:
    # the threshold stands for the zone) and the turn noise one step (0.01) lower / higher
    "paper_rule_narrow": Calibration(
        threshold=1.402, eval_noise_w=0.08, scene="facing_arena_paper", train_noise_w=0.08
    ),
    "paper_rule_wide": Calibration(
        threshold=1.399, eval_noise_w=0.10, scene="facing_arena_paper", train_noise_w=0.10
    ),
    # fitted to both hand-made scores with hand-written rule families (0.138, 0.39;
    # docs/facing.md): threshold moved to 1.48, zone [-1.30, +1.53] deg, 2 % turn noise in
    # evaluation, 10 % in the sample sets
    "paper2": Calibration(threshold=1.48, eval_noise_w=0.02),
    # the first calibration: the paper's threshold (zone [-3.23, +3.49] deg), noise-free
    # evaluation; it fits the 3-action score only
    "legacy_noise_free": Calibration(threshold=1.4, eval_noise_w=0.0),
}
DEFAULT_CALIBRATION = "paper_rule"


def calibration(name: str = DEFAULT_CALIBRATION) -> Calibration:
    """The named calibration (see :data:`CALIBRATIONS`)."""
    if name not in CALIBRATIONS:
        raise KeyError(f"unknown calibration {name!r}; known: {', '.join(CALIBRATIONS)}")
    return CALIBRATIONS[name]


def task_hyper(name: str = DEFAULT_CALIBRATION, noise_w: float | None = None) -> FacingHyper:
    """Task parameters of a calibration (``noise_w``: the training turn noise; None: the
    calibration's ``train_noise_w``)."""
    cal = calibration(name)
    noise = cal.train_noise_w if noise_w is None else noise_w
    return FacingHyper(threshold=cal.threshold, drive=DriveHyper(noise_w=noise))


def start_angles_deg(unique: bool = False) -> np.ndarray:
    """The paper's start angles and their symmetric.

    Args:
        unique: False (default) lists +a and -a for every paper angle, so 0 and 180 (whose
            symmetric is themselves) count twice: 42 starts. True drops the duplicates: 40.
    """
    a = np.asarray(PAPER_ANGLES_DEG, np.float32)
    both = np.concatenate([a, -a])
    if unique:
        both = np.unique(np.where(both == -180.0, 180.0, both))
    return both.astype(np.float32)


def facing_score(obs: Array) -> Array:
    """The paper's ``0.7 B1 + B2 + 0.7 B3`` of a retina ``[..., 3]`` or ``[..., 5]`` (the
    outer stripes of a 5-stripe retina are not judged)."""
    return obs[..., :3] @ jnp.asarray(STRIPE_WEIGHTS, obs.dtype)


def reward_of(obs: Array, action: Array, threshold: Array | float) -> Array:
    """+1 (float32) when ``action`` is stop and the perception passes the threshold."""
    return ((action == STOP) & (facing_score(obs) > threshold)).astype(jnp.float32)


@dataclasses.dataclass(frozen=True)
class FacingStatic(RobotTaskStatic):
    """Static config of the facing task.

    Attributes:
        scene: scene name or MJCF path.
        max_steps: moves before truncation (paper: 12).
        drive: substeps of the turn (25 x 0.04 s = 1 s).
        settle_substeps: zero-command substeps after the turn (the robot comes to rest).
        turn_gain: command scale so that MJX achieves the nominal angles (measured: 34 deg
            commanded over 1 s gives 32.97 deg at rest, 20 gives 19.42).
        camera: camera config (square 128 px, 62.2 deg; a grey sky so it is never blue).
        retina: stripes at +16/0/-16 deg (paper's B1, B2, B3), 2 deg wide, blue hue;
            :data:`RETINA5` adds the outer +-28 deg stripes.
        autoreset: ``"same_step"``: the facing trainers pair consecutive Timesteps into
            transitions, which a ``next_step`` reset call would corrupt; the price is a second
            render per call, the retina of the fresh spawn (see ``tasks/core.py``).
        calibration: a name of :data:`CALIBRATIONS` (its scene is the task's, its threshold
            and training turn noise the defaults of :class:`FacingHyper`), or None: the
            default calibration's threshold and noise in any scene.
    """

    scene: str = "facing_arena"
    max_steps: int = 12
    autoreset: str = "same_step"
    drive: DriveStatic = DriveStatic(substeps=25)
    settle_substeps: int = 10
    turn_gain: float = 1.031
    camera: CameraStatic = CameraStatic(width=128, height=128, sky_rgb=(0.5, 0.5, 0.5))
    retina: RetinaStatic = RETINA3
    calibration: str | None = None

    def __post_init__(self):
        super().__post_init__()
        if self.calibration and (arena := calibration(self.calibration).scene) != self.scene:
            raise ValueError(
                f"calibration {self.calibration!r} is of {arena!r}, not {self.scene!r}"
            )


@struct.dataclass
class FacingHyper:
    """Traced parameters of the facing task.

    Attributes:
        threshold: reward threshold on ``0.7 B1 + B2 + 0.7 B3`` (paper: 1.4; default: the
            default calibration's, see :data:`CALIBRATIONS`).
        spawn_jitter_m: half-side of the uniform position jitter of a new episode (0: the
            perception table is exact; > 0 only for the MJX regime).
        drive: actuation noise (``noise_w``: relative std of the turn; default the default
            calibration's ``train_noise_w``).
    """

    threshold: float | Array = CALIBRATIONS[DEFAULT_CALIBRATION].threshold
    spawn_jitter_m: float | Array = 0.0
    drive: DriveHyper = DriveHyper(
        noise_v=0.0, noise_w=CALIBRATIONS[DEFAULT_CALIBRATION].train_noise_w
    )


@struct.dataclass
class FacingState:
    """Task state: the yaw the episode started from (for metrics)."""

    start_yaw_rad: Array


class FacingTask(RobotTask):
    """MJX facing env. Build with :func:`make_facing` or ``FacingTask(scene, static)``."""

    num_actions = len(ACTION_NAMES)
    action_names = ACTION_NAMES
    obs_spec = ObsSpec(shape=(3,), dtype=jnp.float32)
    reference_levels = REFERENCE_LEVELS  # the paper's hand-made scores (contract.py)

    def __init__(self, scene: Scene, static: FacingStatic = FacingStatic()):
        super().__init__(scene, static)
        self.obs_spec = ObsSpec(shape=(len(static.retina.positions),), dtype=jnp.float32)
        self.camera = make_camera(scene, static.camera)
        self.move_s = static.drive.substeps * float(scene.mj_model.opt.timestep)
        self.spawn_xy = np.asarray(scene.info.spawn_xy[0], np.float32)
        self._angles = jnp.deg2rad(jnp.asarray(ACTION_ANGLES_DEG, jnp.float32))

    def default_hyper(self) -> FacingHyper:
        """The calibration's threshold and training turn noise (``static.calibration``; None:
        the default calibration's), no position jitter."""
        cal = self.static.calibration
        return FacingHyper() if cal is None else task_hyper(cal)

    def command(self, action: Array, hyper: FacingHyper) -> tuple[Array, Array]:
        """In-place turn: ``v = 0``, ``w = gain * angle / move duration``."""
        return jnp.float32(0.0), self.static.turn_gain * self._angles[action] / self.move_s

    def spawn(self, key, hyper, model, data):
        k_yaw, k_xy = jax.random.split(key)
        yaw = jax.random.uniform(k_yaw, (), minval=-jnp.pi, maxval=jnp.pi)
        jitter = hyper.spawn_jitter_m * jax.random.uniform(k_xy, (2,), minval=-1.0, maxval=1.0)
        xy = jnp.asarray(self.spawn_xy) + jitter
        data = robot.set_pose(data, self.info, xy[0], xy[1], yaw, jnp.float32(REST_Z_M))
        return data, FacingState(start_yaw_rad=yaw)

    def sense(self, key, model, data, task_state, hyper) -> Sensed:
        """Retina [stripes] of the camera image (deterministic: the key is unused)."""
        return Sensed(retina(render(self.camera, model, data).rgb, self.static.retina))

    def judge_obs(self, obs: Array, task: FacingState, action: Array, hyper: FacingHyper):
        """Reward of a move from the perception it reached (stop = no motion)."""
        reward = reward_of(obs, action, hyper.threshold)
        metrics = {"success": reward, "facing_score": facing_score(obs)}
        return task, reward, reward > 0, metrics

    def judge(self, state, data, task, action, collided, sensed, hyper, model):
        return self.judge_obs(sensed.obs, task, action, hyper)

    def move(self, key, model, data, action, hyper):
        """Turn, then settle with zero command: ``(data, collided)``."""
        k_drive, _ = jax.random.split(key)
        v, w = self.command(action, hyper)
        st = self.static
        return drive(k_drive, model, data, v, w, self.info, st.drive, hyper.drive,
                     settle_substeps=st.settle_substeps)  # fmt: skip


def make_facing(scene: str | None = None, **static_kwargs) -> FacingTask:
    """Build a :class:`FacingTask` (other :class:`FacingStatic` fields as kwargs); ``scene``
    None: the calibration's (``calibration=``), else ``"facing_arena"``."""
    if scene is None:
        cal = static_kwargs.get("calibration")
        scene = "facing_arena" if cal is None else calibration(cal).scene
    static = FacingStatic(scene=scene, **static_kwargs)
    return FacingTask(load_scene(scene), static)


def yaw_of(task: FacingTask, data: mjx.Data) -> Array:
    """Robot yaw (rad) read from ``data``."""
    return robot.pose(data, task.info)[2]


def posed_data(task: FacingTask, model: mjx.Model, yaw_rad: Array) -> mjx.Data:
    """Data with the robot at the spawn site and ``yaw_rad``, kinematics done."""
    xy = task.spawn_xy
    data = robot.set_pose(task._data0, task.info, xy[0], xy[1], yaw_rad, jnp.float32(REST_Z_M))
    return kinematics(model, data)


# --------------------------------------------------------------------------- perception table


@struct.dataclass
class PerceptionTable:
    """Retina as a function of yaw on a uniform periodic grid.

    Attributes:
        yaw0_rad: yaw of row 0 (-pi).
        step_rad: grid step.
        retina: [n, stripes] retina at ``yaw0_rad + i * step_rad`` (3, or 5 with the outer
            stripes of :data:`RETINA5`).
        turn_rad: [num_actions] mean yaw change of each action (calibrated).
    """

    yaw0_rad: Array
    step_rad: Array
    retina: Array
    turn_rad: Array


def perception_table(task: FacingTask, step_deg: float = 0.25, chunk: int = 240) -> PerceptionTable:
    """Render the retina with the MJX camera on a yaw grid (host side, once).

    Args:
        task: the facing task (its scene model and camera).
        step_deg: grid step in degrees; 360 must be a multiple of it.
        chunk: yaws rendered per compiled batch (bounds memory).
    """
    n = int(round(360.0 / step_deg))
    yaws = -np.pi + np.arange(n) * np.deg2rad(step_deg)
    model = task.scene.mjx_model
    render_yaws = jax.jit(
        jax.vmap(lambda y: task.observe(None, model, posed_data(task, model, y), None, None))
    )
    parts = []
    for i in range(0, n, chunk):
        part = yaws[i : i + chunk].astype(np.float32)
        pad = chunk - part.shape[0]
        out = np.asarray(render_yaws(jnp.asarray(np.pad(part, (0, pad)))))
        parts.append(out[: chunk - pad])
    return PerceptionTable(
        yaw0_rad=jnp.float32(-np.pi),
        step_rad=jnp.float32(np.deg2rad(step_deg)),
        retina=jnp.asarray(np.concatenate(parts), jnp.float32),
        turn_rad=jnp.deg2rad(jnp.asarray(ACTION_ANGLES_DEG, jnp.float32)),
    )


def wrap(a: Array) -> Array:
    """Angle wrapped to [-pi, pi)."""
    return jnp.mod(a + jnp.pi, 2.0 * jnp.pi) - jnp.pi


def table_retina(table: PerceptionTable, yaw_rad: Array) -> Array:
    """Retina [stripes] at ``yaw_rad`` by periodic linear interpolation of the table."""
    n = table.retina.shape[0]
    x = jnp.mod(yaw_rad - table.yaw0_rad, 2.0 * jnp.pi) / table.step_rad
    i0 = jnp.floor(x).astype(jnp.int32) % n
    f = x - jnp.floor(x)
    return (1.0 - f) * table.retina[i0] + f * table.retina[(i0 + 1) % n]


def table_move(
    key: Array, table: PerceptionTable, yaw_rad: Array, action: Array, hyper: FacingHyper
) -> tuple[Array, Array, Array]:
    """One move by yaw kinematics: ``(new_yaw, new_obs, reward)``.

    The yaw changes by the action's angle times ``1 + noise_w * N(0, 1)`` (the drive's noise
    model); the reward is judged on the perception after the move, as in :class:`FacingTask`.
    """
    noise = 1.0 + hyper.drive.noise_w * jax.random.normal(key)
    new_yaw = wrap(yaw_rad + table.turn_rad[action] * noise)
    obs = table_retina(table, new_yaw)
    return new_yaw, obs, reward_of(obs, action, hyper.threshold)


def measure_turns(task: FacingTask, hyper: FacingHyper | None = None) -> np.ndarray:
    """Achieved noise-free yaw change (deg) of every action in MJX, from yaw 0 at rest."""
    hyper = FacingHyper(drive=DriveHyper()) if hyper is None else hyper
    model = task.scene.mjx_model
    key = jax.random.PRNGKey(0)

    def one(action):
        state, _ = task.reset(key, hyper, model)
        state = state.replace(data=posed_data(task, model, jnp.float32(0.0)))
        data = task.move(key, model, state.data, action, hyper)[0]
        return jnp.rad2deg(wrap(yaw_of(task, data)))

    return np.asarray(jax.jit(jax.vmap(one))(jnp.arange(task.num_actions)))
