"""Load a scene from ``envs_mjcf`` into MuJoCo and MJX, with the static facts tasks need.

A scene is an MJCF file that ``<include>``s ``robot_waffle.xml`` and names, by convention:

* ``floor``      -- the ground plane;
* ``target``     -- a mocap body (and its geom) that tasks move per episode;
* ``spawn_*``    -- sites where the robot (and, in homing, the target) may be placed;
* every other geom outside the robot and the target is an *obstacle*: it stops the robot and
  is seen by the sensors.

The loader writes the explicit contact pairs itself (wheels and casters with the floor, the
bumper with every obstacle) and switches the broad phase off, which is what makes a batched
``mjx.step`` fast (see docs/architecture.md). ``contact="default"`` keeps MuJoCo's own contype
filtering and default solver options instead: the baseline of ``benchmarks/env_step.py``.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import mujoco
import numpy as np
from mujoco import mjx

from homing_jax import resources

ROBOT_BODY = "robot"
ROBOT_JOINT = "robot_root"
WHEEL_GEOMS = ("wheel_left", "wheel_right")
CASTER_GEOMS = ("caster_rear_l", "caster_rear_r")
BUMPER_GEOM = "bumper"
FLOOR_GEOM = "floor"
TARGET_BODY = "target"
SPAWN_PREFIX = "spawn_"
# Geom types the MJX (impl="jax") collision table cannot pair with the bumper sphere.
_MJX_UNSUPPORTED = {mujoco.mjtGeom.mjGEOM_HFIELD: "height field", mujoco.mjtGeom.mjGEOM_SDF: "sdf"}


class SceneError(ValueError):
    """A scene file cannot be used; the message names the file and the problem."""


# defined with the package's files (no MuJoCo import: `homing-jax list` reads them)
mjcf_dir = resources.mjcf_dir
list_scenes = resources.list_scenes


@dataclasses.dataclass(frozen=True, eq=False)
class SceneInfo:
    """Static ids and arrays of a loaded scene (numpy, never traced).

    Attributes:
        name: scene name (file stem).
        path: the MJCF file.
        robot_body: body id of the robot.
        robot_geoms: ids of every geom of the robot subtree (sensors ignore them).
        bumper_geom: id of the collision bumper.
        floor_geom: id of the floor plane.
        target_body: body id of the target, ``target_mocap`` its mocap index.
        target_geoms: ids of the target's geoms.
        obstacle_geoms: ids of the geoms that stop the robot and that sensors see.
        spawn_names: names of the ``spawn_*`` sites, ``spawn_xy`` their (x, y) in m, [n, 2].
        camera_site / lidar_site: site ids of the sensors.
        qpos_adr / qvel_adr: address of the robot's free joint in qpos / qvel.
        wheel_qvel_adr: qvel addresses of the (left, right) wheel hinges.
        actuators: actuator ids of the (left, right) wheel servos.
        wheel_radius_m / track_m: drive geometry read from the model.
        extent_xy: (xmin, xmax, ymin, ymax) of the obstacles' bounding box in m.
    """

    name: str
    path: Path
    robot_body: int
    robot_geoms: tuple[int, ...]
    bumper_geom: int
    floor_geom: int
    target_body: int
    target_mocap: int
    target_geoms: tuple[int, ...]
    obstacle_geoms: tuple[int, ...]
    spawn_names: tuple[str, ...]
    spawn_xy: np.ndarray
    camera_site: int
    lidar_site: int
    qpos_adr: int
    qvel_adr: int
    wheel_qvel_adr: tuple[int, int]
    actuators: tuple[int, int]
    wheel_radius_m: float
    track_m: float
    extent_xy: tuple[float, float, float, float]


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """A compiled scene: the C model (ground truth, host side), the MJX model and its info."""

    mj_model: mujoco.MjModel
    mjx_model: mjx.Model
    info: SceneInfo


def resolve_path(scene: str | os.PathLike) -> Path:
    """Map a scene name (``room8``) or a path to an existing MJCF file."""
    p = Path(scene)
    if p.suffix != ".xml":
        p = mjcf_dir() / f"{scene}.xml"
    if not p.is_file():
        known = ", ".join(list_scenes())
        raise SceneError(f"scene file {p} does not exist; known scenes: {known}")
    return p


def _robot_subtree(m: mujoco.MjModel, root: int) -> set[int]:
    bodies = {root}
    for b in range(m.nbody):
        if b != root and m.body_parentid[b] in bodies:
            bodies.add(b)
    return bodies


def _require(m: mujoco.MjModel, kind: mujoco.mjtObj, name: str, path: Path) -> int:
    i = mujoco.mj_name2id(m, kind, name)
    if i < 0:
        what = str(kind).split("mjOBJ_")[-1].lower()
        raise SceneError(f"{path}: missing {what} named '{name}'")
    return i


def _add_pairs(spec: mujoco.MjSpec, obstacles: list[str]) -> None:
    for g in (*WHEEL_GEOMS, *CASTER_GEOMS):
        # casters are frictionless supports: a 1-D contact keeps them from braking the turn
        condim = 1 if g in CASTER_GEOMS else 3
        spec.add_pair(geomname1=FLOOR_GEOM, geomname2=g, condim=condim)
    for g in obstacles:
        spec.add_pair(geomname1=BUMPER_GEOM, geomname2=g, condim=1)


def _classify(m: mujoco.MjModel, path: Path) -> dict:
    robot = _robot_subtree(m, _require(m, mujoco.mjtObj.mjOBJ_BODY, ROBOT_BODY, path))
    target_body = _require(m, mujoco.mjtObj.mjOBJ_BODY, TARGET_BODY, path)
    if m.body_mocapid[target_body] < 0:
        raise SceneError(f"{path}: body '{TARGET_BODY}' must be mocap=\"true\"")
    floor = _require(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM, path)
    robot_geoms, target_geoms, obstacles = [], [], []
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b in robot:
            robot_geoms.append(g)
        elif b == target_body:
            target_geoms.append(g)
        elif g != floor:
            t = int(m.geom_type[g])
            if t in _MJX_UNSUPPORTED or t == mujoco.mjtGeom.mjGEOM_MESH:
                gname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
                kind = _MJX_UNSUPPORTED.get(t, "mesh")
                raise SceneError(
                    f"{path}: obstacle geom '{gname}' is a {kind}; the MJX bumper contacts and "
                    "the ray caster support plane, box, sphere, capsule, cylinder and ellipsoid"
                )
            obstacles.append(g)
    if not target_geoms:
        raise SceneError(f"{path}: body '{TARGET_BODY}' has no geom")
    spawns = [
        (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, s), m.site_pos[s][:2].copy())
        for s in range(m.nsite)
        if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, s) or "").startswith(SPAWN_PREFIX)
    ]
    if not spawns:
        raise SceneError(f'{path}: no spawn site (a <site name="{SPAWN_PREFIX}..."/>)')
    return dict(
        robot=robot,
        target_body=target_body,
        floor=floor,
        robot_geoms=robot_geoms,
        target_geoms=target_geoms,
        obstacles=obstacles,
        spawns=spawns,
    )


def _parse(path: Path) -> mujoco.MjSpec:
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as e:  # mujoco raises ValueError with the parser's text
        raise SceneError(f"{path}: invalid MJCF: {e}") from e


def load_scene(scene: str | os.PathLike, contact: str = "pairs") -> Scene:
    """Load a scene into ``mujoco.MjModel`` and ``mjx.Model`` (impl="jax").

    Args:
        scene: a scene name from ``envs_mjcf`` or a path to an MJCF file.
        contact: ``"pairs"`` (default) writes explicit contact pairs and disables the broad
            phase; ``"default"`` keeps contype/conaffinity filtering and MuJoCo's default
            solver iterations (the benchmark baseline). In both modes the wheels and casters
            touch only the floor and the bumper only obstacles.

    Returns:
        A :class:`Scene`.

    Raises:
        SceneError: unreadable or invalid MJCF, a missing robot/target/floor/spawn element,
            or geoms that MJX cannot collide.
    """
    if contact not in ("pairs", "default"):
        raise SceneError(f"contact must be 'pairs' or 'default', got {contact!r}")
    path = resolve_path(scene)
    spec = _parse(path)
    try:
        m0 = spec.compile()
    except Exception as e:
        raise SceneError(f"{path}: MJCF does not compile: {e}") from e
    c = _classify(m0, path)
    names = [mujoco.mj_id2name(m0, mujoco.mjtObj.mjOBJ_GEOM, g) for g in c["obstacles"]]
    if any(n is None for n in names):
        raise SceneError(f"{path}: every obstacle geom needs a name (for its contact pair)")
    if contact == "pairs":
        spec = _parse(path)
        _add_pairs(spec, names)
        m = spec.compile()
        m.geom_contype[:] = 0
        m.geom_conaffinity[:] = 0
    else:
        m = _default_contacts(spec.compile(), c)
        m.opt.iterations, m.opt.ls_iterations = 100, 50
        m.opt.enableflags = 0
        m.opt.disableflags = 0
    try:
        mx = mjx.put_model(m, impl="jax")
    except NotImplementedError as e:
        raise SceneError(f"{path}: MJX cannot collide some geom pair: {e}") from e
    info = _make_info(m, path, c)
    return Scene(mj_model=m, mjx_model=mx, info=info)


def _default_contacts(m: mujoco.MjModel, c: dict) -> mujoco.MjModel:
    """contype/conaffinity so that wheels/casters hit the floor and the bumper obstacles."""
    m.geom_contype[:] = 0
    m.geom_conaffinity[:] = 0
    floor, obst = c["floor"], c["obstacles"]
    m.geom_contype[floor], m.geom_conaffinity[floor] = 1, 1
    for g in obst:
        m.geom_contype[g], m.geom_conaffinity[g] = 2, 2
    for n in (*WHEEL_GEOMS, *CASTER_GEOMS):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)
        m.geom_contype[g], m.geom_conaffinity[g] = 1, 0
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, BUMPER_GEOM)
    m.geom_contype[b], m.geom_conaffinity[b] = 2, 0
    return m


def _make_info(m: mujoco.MjModel, path: Path, c: dict) -> SceneInfo:
    gid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
    jnt = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, ROBOT_JOINT)
    if jnt < 0 or m.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
        raise SceneError(f"{path}: the robot needs a free joint named '{ROBOT_JOINT}'")
    wl, wr = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in WHEEL_GEOMS)
    acts = tuple(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in WHEEL_GEOMS)
    if min(wl, wr, *acts) < 0:
        raise SceneError(f"{path}: robot needs wheel joints/actuators {WHEEL_GEOMS}")
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for g in c["obstacles"]:
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:  # exact axis-aligned half extents
            r = np.abs(d.geom_xmat[g].reshape(3, 3)[:2]) @ m.geom_size[g]
        else:
            r = m.geom_rbound[g]
        lo = np.minimum(lo, d.geom_xpos[g][:2] - r)
        hi = np.maximum(hi, d.geom_xpos[g][:2] + r)
    body_l = m.body(WHEEL_GEOMS[0]).pos
    body_r = m.body(WHEEL_GEOMS[1]).pos
    return SceneInfo(
        name=path.stem,
        path=path,
        robot_body=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ROBOT_BODY),
        robot_geoms=tuple(c["robot_geoms"]),
        bumper_geom=gid(BUMPER_GEOM),
        floor_geom=c["floor"],
        target_body=c["target_body"],
        target_mocap=int(m.body_mocapid[c["target_body"]]),
        target_geoms=tuple(c["target_geoms"]),
        obstacle_geoms=tuple(c["obstacles"]),
        spawn_names=tuple(n for n, _ in c["spawns"]),
        spawn_xy=np.stack([xy for _, xy in c["spawns"]]).astype(np.float32),
        camera_site=_require(m, mujoco.mjtObj.mjOBJ_SITE, "camera", path),
        lidar_site=_require(m, mujoco.mjtObj.mjOBJ_SITE, "lidar", path),
        qpos_adr=int(m.jnt_qposadr[jnt]),
        qvel_adr=int(m.jnt_dofadr[jnt]),
        wheel_qvel_adr=(int(m.jnt_dofadr[wl]), int(m.jnt_dofadr[wr])),
        actuators=(int(acts[0]), int(acts[1])),
        wheel_radius_m=float(m.geom_size[gid(WHEEL_GEOMS[0])][0]),
        track_m=float(abs(body_l[1] - body_r[1])),
        extent_xy=(float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])),
    )
