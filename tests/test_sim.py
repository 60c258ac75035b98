"""Scenes load; the robot drives on its wheels; walls stop it; bad input is refused clearly."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx
from sensor_helpers import jit_quick

from homing_jax.sim.robot import DriveHyper, DriveStatic, drive, pose, set_pose
from homing_jax.sim.scene import SceneError, list_scenes, load_scene

SCENES = ["facing_arena", "room8", "room10_partitions", "house"]


def test_all_scenes_listed():
    assert set(SCENES) <= set(list_scenes())


@pytest.mark.parametrize("name", SCENES)
def test_scene_loads(name):
    sc = load_scene(name)
    info = sc.info
    assert info.spawn_xy.shape[1] == 2 and info.spawn_xy.shape[0] >= 1
    assert info.target_geoms and info.obstacle_geoms
    assert not set(info.robot_geoms) & set(info.obstacle_geoms)
    assert info.floor_geom not in info.obstacle_geoms
    assert abs(info.wheel_radius_m - 0.033) < 1e-9 and abs(info.track_m - 0.288) < 1e-9
    # explicit pairs: 4 floor supports + one per obstacle; the broad phase is off
    assert sc.mj_model.npair == 4 + len(info.obstacle_geoms)
    assert int(sc.mj_model.geom_contype.sum()) == 0
    mass = sc.mj_model.body_subtreemass[info.robot_body]
    assert 1.6 < mass < 2.0


@pytest.fixture(scope="module")
def drive_fn(room8):
    m, info = room8.mjx_model, room8.info
    st = DriveStatic(substeps=25)

    @jit_quick  # four moves per call: the compile is what costs
    def run(key, x, y, yaw, v, w, n_moves):
        d = set_pose(mjx.make_data(m), info, x, y, yaw, jnp.float32(0.0))
        d = mjx.kinematics(m, d)

        def move(c, k):
            d, hit = c
            d, h = drive(k, m, d, v, w, info, st, DriveHyper())
            return (d, hit | h), pose(d, info)

        (d, hit), poses = jax.lax.scan(move, (d, jnp.array(False)), jax.random.split(key, 4))
        return poses, hit

    return run


def _go(fn, x, y, yaw, v, w):
    f = jnp.float32
    poses, hit = fn(jax.random.PRNGKey(0), f(x), f(y), f(yaw), f(v), f(w), 4)
    return np.asarray(poses), bool(hit)


def test_drive_straight_covers_vT(drive_fn):
    # 4 moves of 1 s at 0.3 m/s; the wheel servo's start-up lag costs under 5 %
    poses, hit = _go(drive_fn, -2.0, 0.0, 0.0, 0.3, 0.0)
    assert not hit
    assert poses[-1, 0] - (-2.0) == pytest.approx(1.2, rel=0.05)
    assert abs(poses[-1, 1]) < 0.01 and abs(poses[-1, 2]) < 0.01


def test_turn_in_place_gives_wT(drive_fn):
    poses, _ = _go(drive_fn, 0.0, 0.0, 0.0, 0.0, 0.6)
    assert np.unwrap(poses[:, 2])[-1] == pytest.approx(2.4, rel=0.05)
    assert np.hypot(poses[-1, 0], poses[-1, 1]) < 0.02  # the robot stays in place


def test_turn_direction_and_arc(drive_fn):
    poses, _ = _go(drive_fn, 0.0, 0.0, 0.0, 0.3, -0.3)
    assert np.unwrap(poses[:, 2])[-1] == pytest.approx(-1.2, rel=0.06)
    assert poses[-1, 1] < -0.1  # clockwise turn bends the path to the right


def test_wall_stops_robot_and_flags_collision(drive_fn):
    # the east wall's inner face is at x = 4; the bumper reaches 0.106 m ahead of the axle
    poses, hit = _go(drive_fn, 3.0, 0.0, 0.0, 0.3, 0.0)
    assert hit
    assert 3.85 < poses[-1, 0] < 3.91
    poses, hit = _go(drive_fn, 0.0, 0.0, 0.0, 0.3, 0.0)
    assert not hit


def test_missing_file_lists_known_scenes():
    with pytest.raises(SceneError, match="does not exist.*room8"):
        load_scene("no_such_room")


def _write(tmp_path, body, name="bad.xml"):
    from homing_jax.sim.scene import mjcf_dir

    p = tmp_path / name
    src = (mjcf_dir() / "room8.xml").read_text()
    txt = body(src).replace('file="', f'file="{mjcf_dir()}/')
    p.write_text(txt)
    return p


def test_invalid_mjcf_names_file(tmp_path):
    p = tmp_path / "broken.xml"
    p.write_text("<mujoco><worldbody><geom type='box' size='1'</worldbody></mujoco>")
    with pytest.raises(SceneError, match="broken.xml: invalid MJCF"):
        load_scene(p)


def test_missing_target_and_spawn(tmp_path):
    p = _write(tmp_path, lambda s: s.replace('name="target"', 'name="goal"'))
    with pytest.raises(SceneError, match="missing body named 'target'"):
        load_scene(p)
    p = _write(tmp_path, lambda s: s.replace('name="spawn_', 'name="start_'), "nospawn.xml")
    with pytest.raises(SceneError, match="no spawn site"):
        load_scene(p)


def test_missing_robot(tmp_path):
    p = _write(tmp_path, lambda s: s.replace('<include file="robot_waffle.xml"/>', ""))
    with pytest.raises(SceneError, match="missing body named 'robot'"):
        load_scene(p)


def test_unsupported_obstacle_geom(tmp_path):
    hfield = (
        '<asset><hfield name="hf" nrow="2" ncol="2" size="1 1 0.1 0.1"/></asset>\n  <worldbody>'
        '<geom name="bump" type="hfield" hfield="hf"/>'
    )
    p = _write(tmp_path, lambda s: s.replace("<worldbody>", hfield, 1))
    with pytest.raises(SceneError, match="'bump' is a height field"):
        load_scene(p)


def test_default_contact_variant(room8):
    sc = load_scene("room8", contact="default")
    assert sc.mj_model.npair == 0 and sc.mj_model.opt.iterations == 100
    with pytest.raises(SceneError, match="contact must be"):
        load_scene("room8", contact="fast")
