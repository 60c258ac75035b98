"""Lidar: analytic ranges to the walls, out-of-range value, rounding, noise, arcs."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sensor_helpers import posed_data, quick_jit

from homing_jax.sensors.lidar import LidarHyper, LidarStatic, beam_angles, make_lidar, scan
from homing_jax.sim.scene import load_scene

POSES = [(1.5, 2.0, 0.0), (1.5, 2.0, np.pi / 2), (2.0, 2.8, 0.0)]  # last: target ahead


@pytest.fixture(scope="module")
def room8():
    sc = load_scene("room8")
    return sc, posed_data(sc, POSES)


@pytest.fixture(scope="module")
def scans(room8):
    """Four beams (ahead, left, behind, right) under several configs, one compile."""
    sc, data = room8
    lidars = {
        "raw": make_lidar(sc, LidarStatic(n_beams=4)),
        "round": make_lidar(sc, LidarStatic(n_beams=4, round_m=0.1, out_of_range=-1.0)),
        "tilted": make_lidar(sc, LidarStatic(n_beams=4, level=False)),
        "noisy": make_lidar(sc, LidarStatic(n_beams=4, max_range_m=20.0)),
    }
    hyper = LidarHyper(noise_std_m=jnp.float32(0.05))

    def one(d, key):
        out = {k: scan(li, sc.mjx_model, d) for k, li in lidars.items() if k != "noisy"}
        out["noisy"] = scan(lidars["noisy"], sc.mjx_model, d, key, hyper)
        out["clean"] = scan(lidars["noisy"], sc.mjx_model, d)
        return out

    keys = jax.random.split(jax.random.PRNGKey(0), len(POSES))
    fn = quick_jit(jax.vmap(one), data, keys)
    return {k: np.asarray(v) for k, v in fn(data, keys).items()}, np.asarray(
        data.site_xpos[:, sc.info.lidar_site]
    )


def test_analytic_ranges(scans):
    out, site = scans
    x, y = site[0, :2]
    # heading +x: east wall face at x=4, north wall at y=4 (beyond 3.5 m -> 10), ...
    ahead, left = 4.0 - x, 4.0 - y
    expect = [ahead if ahead <= 3.5 else 10.0, left if left <= 3.5 else 10.0, 10.0, 10.0]
    np.testing.assert_allclose(out["raw"][0], expect, atol=1e-4)
    x, y = site[1, :2]  # heading +y: ahead is the north wall, left the west wall (far)
    np.testing.assert_allclose(out["raw"][1, :2], [4.0 - y, 10.0], atol=1e-4)
    assert out["raw"][0, 0] == pytest.approx(2.564, abs=1e-3)  # robot at x=1.5, lidar 6.4 cm back


def test_beam_hits_target(room8, scans):
    sc, _ = room8
    out, site = scans
    tx = sc.mj_model.body_pos[sc.info.target_body][0]
    np.testing.assert_allclose(out["raw"][2, 0], tx - 0.15 - site[2, 0], atol=1e-4)


def test_rounding_and_out_of_range_value(scans):
    out, _ = scans
    r = out["round"]
    valid = r != -1.0
    np.testing.assert_allclose(r[valid] * 10, np.round(r[valid] * 10), atol=1e-4)
    assert (r[~valid] == -1.0).all() and (~valid).any()
    np.testing.assert_allclose(r[valid], np.round(out["raw"][valid], 1), atol=1e-4)


def test_level_equals_tilted_when_flat(scans):
    out, _ = scans
    np.testing.assert_allclose(out["tilted"], out["raw"], atol=1e-5)


def test_noise(scans):
    out, _ = scans
    diff = out["noisy"] - out["clean"]
    assert np.isfinite(out["noisy"]).all() and (np.abs(diff) > 0).any()
    assert np.abs(diff).max() < 0.3  # 0.05 m std


def test_beam_angles():
    np.testing.assert_allclose(np.rad2deg(beam_angles(LidarStatic(n_beams=4))), [0, 90, 180, 270])
    arc = LidarStatic(n_beams=3, arc_deg=180.0, center_deg=10.0)
    np.testing.assert_allclose(np.rad2deg(beam_angles(arc)), [-80, 10, 100], atol=1e-5)
    np.testing.assert_allclose(np.rad2deg(beam_angles(LidarStatic(n_beams=84)))[1], 360 / 84)
    with pytest.raises(ValueError):
        LidarStatic(n_beams=0)


def test_level_scan_equals_exact_rays_in_house():
    # the level scan reduces prisms, floor and fallback geoms (house: sphere, capsule) by one
    # float minimum; the tilted lidar casts every beam exactly (cast_rays): same ranges
    sc = load_scene("house")
    rng = np.random.default_rng(3)
    spawns = sc.info.spawn_xy[rng.choice(len(sc.info.spawn_xy), 3, replace=False)]
    data = posed_data(sc, [(x, y, rng.uniform(-np.pi, np.pi)) for x, y in spawns])
    kw = dict(n_beams=84, max_range_m=20.0)
    level = make_lidar(sc, LidarStatic(**kw))
    exact = make_lidar(sc, LidarStatic(level=False, **kw))
    both = jax.vmap(lambda d: (scan(level, sc.mjx_model, d), scan(exact, sc.mjx_model, d)))
    a, b = (np.asarray(x) for x in quick_jit(both, data)(data))
    assert np.isfinite(a).all() and (a < 20.0).mean() > 0.5
    np.testing.assert_allclose(a, b, atol=1e-4)
