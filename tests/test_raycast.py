"""The JAX caster against C ``mujoco.mj_ray``: same geom, distance within 1e-4 m, same normal.

Rays: random (origins anywhere, some below the floor), level camera-like rays, grazing rays
(through a surface point at 0.1-3 deg from the tangent plane) and origins inside every geom.
Geometry is rounded to float32 before the C reference sees it, so both cast the same scene.

Documented exclusions (tiny tolerance bands; each kind must stay rare):
* *edge rays*: jittering the origin by 5e-6 m flips mj_ray's geom id or normal -- the ray
  clips an edge or silhouette within float32 resolution;
* *ties*: another geom is hit within 1e-4 m of the nearest (coincident faces such as a wall's
  bottom on the floor): only the distance is compared, not the id.
Distances beyond 100 m (the infinite floor seen over low walls) use a 1e-6 relative tolerance,
the float32 resolution there.
"""

import copy

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from homing_jax.sensors._grid import cast_grid
from homing_jax.sensors._grid_shading import cast_grid_coded, cast_grid_lit
from homing_jax.sensors.raycast import (
    NO_HIT,
    UnsupportedGeomError,
    cast_rays,
    make_caster_spec,
)
from homing_jax.sim.scene import load_scene

SCENES = ["facing_arena", "room8", "room10_partitions", "house"]
PRIMITIVES = """
<mujoco>
  <default><geom contype="0" conaffinity="0"/></default>
  <asset><material name="m" rgba="0.5 0.5 0.5 1"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.1"/>
    <geom name="tile" type="plane" size="0.5 0.4 0.1" pos="2 2 0.6" euler="20 -15 30"/>
    <geom name="ball" type="sphere" size="0.3" pos="-1 1 0.5"/>
    <geom name="egg" type="ellipsoid" size="0.4 0.2 0.3" pos="1 -1 0.6" euler="30 40 10"/>
    <geom name="pill" type="capsule" size="0.15 0.4" pos="-1.5 -1 0.6" euler="60 20 0"/>
    <geom name="can" type="cylinder" size="0.25 0.3" pos="0 1.8 0.5" euler="35 0 15"/>
    <geom name="post" type="cylinder" size="0.2 0.5" pos="-2 0 0.5"/>
    <geom name="crate" type="box" size="0.3 0.2 0.25" pos="1.5 0.5 0.4" euler="25 10 50"/>
    <geom name="slab" type="box" size="0.4 0.6 0.1" pos="0 -2 0.4"
          xyaxes="0 0 1 -0.342 0.940 0"/>
    <body name="arm" pos="-0.5 -0.5 0.5">
      <joint type="hinge" axis="0 0 1"/>
      <geom name="paddle" type="box" size="0.3 0.05 0.2"/>
    </body>
    <body name="goal" mocap="true" pos="2 -2 0.3">
      <geom name="drum" type="cylinder" size="0.2 0.3" material="m"/>
    </body>
  </worldbody>
</mujoco>
"""
N_RANDOM, N_LEVEL, N_GRAZE, N_INSIDE = 240, 80, 120, 100
JITTER_M = 5e-6  # origin jitter of the edge test: a few float32 ulps of room coordinates
GRID_H, GRID_W = 9, 24  # odd height: the middle row is exactly horizontal


def quick_compile(fn, *args):
    """Compile for tiny test arrays: low XLA optimisation halves the compile time here."""
    return jax.jit(fn).lower(*args).compile({"xla_backend_optimization_level": 0})


def _f32_data(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """Round the world poses to float32, so the C reference casts the JAX scene exactly."""
    for f in ("geom_xpos", "geom_xmat", "site_xpos", "site_xmat"):
        arr = getattr(d, f)
        arr[:] = arr.astype(np.float32)


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _surface(m, d, g, w):
    """Exit point and outward normal of geom ``g`` from its centre along unit ``w``."""
    c, n = d.geom_xpos[g].copy(), np.zeros(3)
    t = mujoco.mju_rayGeom(c, d.geom_xmat[g], m.geom_size[g], c, w, int(m.geom_type[g]), n)
    return c + t * w, n


def _make_rays(m, d, geoms, rng):
    """Random, level, grazing and inside rays (float32) and a category label per ray."""
    solid = [g for g in geoms if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE]
    centres = d.geom_xpos[solid]
    lo, hi = centres.min(0) - 0.5, centres.max(0) + 0.5
    o = [rng.uniform([lo[0], lo[1], -0.2], [hi[0], hi[1], 1.3], (N_RANDOM, 3))]
    v = [_unit(rng.normal(size=(N_RANDOM, 3)))]
    o.append(np.c_[rng.uniform(lo[:2], hi[:2], (N_LEVEL, 2)), np.full(N_LEVEL, 0.112)])
    a = rng.uniform(0, 2 * np.pi, N_LEVEL)
    v.append(_unit(np.c_[np.cos(a), np.sin(a), rng.uniform(-0.3, 0.3, N_LEVEL)]))
    for kind, n in (("graze", N_GRAZE), ("inside", N_INSIDE)):
        for g in rng.choice(solid, n):
            s, nrm = _surface(m, d, g, _unit(rng.normal(size=3)))
            if kind == "inside":
                o.append((d.geom_xpos[g] + rng.uniform(0, 0.9) * (s - d.geom_xpos[g]))[None])
                v.append(_unit(rng.normal(size=(1, 3))))
                continue
            tan = _unit(np.cross(nrm, rng.normal(size=3)))
            ang = np.deg2rad(rng.uniform(0.1, 3.0)) * rng.choice([-1, 1])
            dv = _unit(tan * np.cos(ang) + nrm * np.sin(ang))
            o.append((s - rng.uniform(0.2, 2.0) * dv)[None])
            v.append(dv[None])
    labels = ["random"] * N_RANDOM + ["level"] * N_LEVEL + ["graze"] * N_GRAZE
    labels += ["inside"] * N_INSIDE
    o = np.concatenate(o).astype(np.float32)
    return o, _unit(np.concatenate(v)).astype(np.float32), np.array(labels)


def _mj_cast(m, d, o, v):
    gid, n = np.zeros(1, np.int32), np.zeros(3)
    t = mujoco.mj_ray(m, d, o.astype(float), v.astype(float), None, 1, -1, gid, n)
    return t, int(gid[0]), n.copy()


def _reference(m, d, o, v, geoms, rng):
    """mj_ray results plus the edge / tie flags of the module docstring."""
    out = [_mj_cast(m, d, o[i], v[i]) for i in range(len(o))]
    t = np.array([x[0] for x in out])
    gid = np.array([x[1] for x in out])
    nrm = np.array([x[2] for x in out])
    edge = np.zeros(len(o), bool)
    tie = np.zeros(len(o), bool)
    for i in range(len(o)):
        for _ in range(4):
            tj, gj, nj = _mj_cast(m, d, o[i] + JITTER_M * _unit(rng.normal(size=3)), v[i])
            edge[i] |= gj != gid[i] or (gj >= 0 and np.dot(nj, nrm[i]) < 0.999)
        if gid[i] >= 0:
            ts = [
                mujoco.mju_rayGeom(
                    d.geom_xpos[g],
                    d.geom_xmat[g],
                    m.geom_size[g],
                    o[i].astype(float),
                    v[i].astype(float),
                    int(m.geom_type[g]),
                )
                for g in geoms
                if g != gid[i]
            ]
            tie[i] = any(0 <= x <= t[i] + 1e-4 for x in ts)
    return t, gid, nrm, edge, tie


def _grid_rays(rng, origin):
    yaw = rng.uniform(0, 2 * np.pi)
    u = np.linspace(0.6, -0.6, GRID_W)
    hdir = np.c_[np.cos(yaw) - u * np.sin(yaw), np.sin(yaw) + u * np.cos(yaw)]
    vs = np.linspace(0.4, -0.4, GRID_H)
    dirs = np.stack(np.broadcast_arrays(hdir[None, :, 0], hdir[None, :, 1], vs[:, None]), -1)
    return hdir.astype(np.float32), vs.astype(np.float32), dirs.astype(np.float32)


def _case(m, seed, exclude=()):
    """Everything a scene's tests compare, computed with one compiled function."""
    rng = np.random.default_rng(seed)
    d = mujoco.MjData(m)
    if m.nq >= 7:  # a robot scene: put the robot somewhere, turned
        d.qpos[3:7] = [np.cos(0.4), 0, 0, np.sin(0.4)]
    mujoco.mj_forward(m, d)
    _f32_data(m, d)
    spec = make_caster_spec(m, exclude)
    geoms = spec.geoms
    o, v, labels = _make_rays(m, d, geoms, rng)
    origin = np.array([*d.geom_xpos[list(geoms)].mean(0)[:2], 0.112], np.float32)
    hdir, vs, dirs = _grid_rays(rng, origin)
    mx = mjx.put_model(m)
    dx = mjx.put_data(m, d)

    def run(o, v, origin, hdir, vs):
        return cast_rays(spec, mx, dx, o, v), cast_grid(spec, mx, dx, origin, hdir, vs)

    n = len(o)
    o_all = np.concatenate([o, np.broadcast_to(origin, dirs.shape).reshape(-1, 3)])
    v_all = np.concatenate([v, dirs.reshape(-1, 3)])
    args = (o_all, v_all, origin, hdir, vs)
    hits, grid = jax.tree.map(np.asarray, quick_compile(run, *args)(*args))
    grid_ref = jax.tree.map(lambda x: x[n:].reshape(*grid.geom.shape, *x.shape[1:]), hits)
    hits = jax.tree.map(lambda x: x[:n], hits)
    ref = _reference(m, d, o, v, geoms, rng)
    return dict(hits=hits, ref=ref, labels=labels, grid=grid, grid_ref=grid_ref, spec=spec)


@pytest.fixture(scope="module", params=[*SCENES, "primitives"])
def case(request):
    if request.param == "primitives":
        return _case(mujoco.MjModel.from_xml_string(PRIMITIVES), 7)
    return _case(load_scene(request.param).mj_model, 3)


def test_matches_mj_ray(case):
    h, (t, gid, nrm, edge, tie), labels = case["hits"], case["ref"], case["labels"]
    for lab in np.unique(labels):
        limit = 0.1 if lab == "graze" else 0.03  # at 0.1 deg an edge band is 1/sin wider
        assert edge[labels == lab].mean() < limit, f"too many edge rays in {lab}"
    assert tie.mean() < 0.05
    ok = ~edge
    assert np.isfinite(h.dist).all() and np.isfinite(h.normal).all()
    np.testing.assert_array_equal(h.geom[ok & ~tie], gid[ok & ~tie])
    assert ((h.geom < 0) == (h.dist == NO_HIT)).all()
    hit = ok & (gid >= 0)
    tol = np.maximum(1e-4, 1e-6 * t[hit])
    err = np.abs(h.dist[hit] - t[hit])
    assert (err <= tol).all(), f"max distance error {err.max():.2e} m"
    same = hit & ~tie
    dots = np.sum(h.normal[same] * nrm[same], axis=1)
    assert (dots > 0.999).all(), f"normals differ: min dot {dots.min():.4f}"
    np.testing.assert_allclose(np.linalg.norm(h.normal[hit], axis=1), 1.0, atol=1e-5)


def test_categories_exercised(case):
    h, (_, gid, *_), labels = case["hits"], case["ref"], case["labels"]
    assert (gid[labels == "inside"] >= 0).all()  # an inside origin always exits its geom
    assert (gid[labels == "graze"] >= 0).mean() > 0.3
    assert (h.geom[labels == "random"] < 0).any()  # rays into the open sky miss
    kind_of = {g: kind for kind, ids in case["spec"].groups for g in ids}
    assert {kind_of[g] for g in gid[gid >= 0]} == set(kind_of.values())  # every type is hit


def test_grid_equals_rays(case):
    g, r = case["grid"], case["grid_ref"]
    assert g.dist.shape == (GRID_H, GRID_W) and np.isfinite(g.dist).all()
    same = g.geom == r.geom
    assert same.mean() >= 0.995, f"{(~same).sum()} grid pixels differ"
    np.testing.assert_allclose(g.dist[same], r.dist[same], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(g.normal[same], r.normal[same], atol=1e-4)


def test_primitive_classification():
    m = mujoco.MjModel.from_xml_string(PRIMITIVES)
    spec = make_caster_spec(m)
    name = lambda i: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i)  # noqa: E731
    assert {name(i) for i in spec.column_ids} == {"post", "slab", "drum"}
    fallback = {name(i) for _, ids in spec.fallback for i in ids}
    assert {"crate", "can", "paddle", "tile", "ball", "egg", "pill"} == fallback
    assert [name(i) for i in spec.row_planes] == ["floor"]
    axis = {name(i): a for i, a in zip(spec.column_ids, spec.column_axis, strict=True)}
    assert axis == {"post": 2, "slab": 0, "drum": 2}  # the slab stands on its local x axis


def test_selection_rules():
    m = mujoco.MjModel.from_xml_string(PRIMITIVES)
    assert make_caster_spec(m, group_mask=[False] * 6).geoms == ()
    assert 0 not in make_caster_spec(m, exclude_geoms=[0]).geoms
    m2 = copy.deepcopy(m)
    m2.geom_rgba[2, 3] = 0.0  # invisible, no material: mj_ray skips it, so do we
    assert 2 not in make_caster_spec(m2).geoms
    assert 2 in make_caster_spec(m2, include_invisible=True).geoms
    sc = load_scene("room8")
    spec = make_caster_spec(sc.mj_model, sc.info.robot_geoms)
    assert not set(spec.geoms) & set(sc.info.robot_geoms)


def test_unsupported_geom_is_refused():
    xml = """<mujoco><asset><hfield name="h" nrow="3" ncol="3" size="1 1 0.1 0.1"/></asset>
      <worldbody><geom name="terrain" type="hfield" hfield="h"/>
      <geom type="sphere" size="0.1"/></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    with pytest.raises(UnsupportedGeomError, match="terrain.*HFIELD"):
        make_caster_spec(m)
    assert make_caster_spec(m, exclude_geoms=[0]).geoms == (1,)


def test_grid_reducers_agree():
    """The three reductions of the grid path give the same hits (boxes, cylinders, mocap)."""
    m = mujoco.MjModel.from_xml_string(PRIMITIVES)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(5)
    specs = [make_caster_spec(m, column_reduce=r) for r in ("packed", "variadic", "unrolled")]
    origin = np.array([0.3, -0.2, 0.3], np.float32)
    hdir, vs, _ = _grid_rays(rng, origin)
    mx, dx = mjx.put_model(m), mjx.put_data(m, d)

    def run(origin, hdir, vs):
        return [cast_grid(s, mx, dx, origin, hdir, vs) for s in specs]

    out = jax.tree.map(np.asarray, quick_compile(run, origin, hdir, vs)(origin, hdir, vs))
    for h in out[1:]:
        np.testing.assert_array_equal(h.geom, out[0].geom)
        np.testing.assert_allclose(h.dist, out[0].dist, rtol=1e-6)
        np.testing.assert_allclose(h.normal, out[0].normal, atol=1e-6)
    assert (out[0].geom >= 0).mean() > 0.5


@pytest.mark.parametrize("caster", [cast_grid_lit, cast_grid_coded])
def test_grid_lit_matches_grid_hits(caster):
    """The shading casters give the grid caster's distances, geoms and lambert terms."""
    m = mujoco.MjModel.from_xml_string(PRIMITIVES)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(11)
    spec = make_caster_spec(m)
    assert spec.column_ids and spec.row_planes  # prisms, the floor (and maybe fallbacks)
    light = np.array([0.3, 0.2, -1.0], np.float32)
    light /= np.linalg.norm(light)
    mx, dx = mjx.put_model(m), mjx.put_data(m, d)

    def run(origin, hdir, vs):
        return cast_grid(spec, mx, dx, origin, hdir, vs), caster(
            spec, mx, dx, origin, hdir, vs, light
        )

    compiled = None  # one program for both origins (same shapes)
    for origin in (np.array([0.3, -0.2, 0.3], np.float32), np.array([-0.4, 0.5, 0.05], np.float32)):
        hdir, vs, _ = _grid_rays(rng, origin)
        if compiled is None:
            compiled = quick_compile(run, origin, hdir, vs)
        h, (t, g, lam) = jax.tree.map(np.asarray, compiled(origin, hdir, vs))
        np.testing.assert_array_equal(g, h.geom)
        np.testing.assert_allclose(t, h.dist, rtol=1e-6)
        want = np.maximum(0.0, -(h.normal @ light))
        np.testing.assert_allclose(lam, want, atol=1e-6)
        assert np.isfinite(lam).all() and (g >= 0).mean() > 0.5
