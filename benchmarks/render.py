"""Ray-cast sensor throughput against n_envs, with ``mjx.ray`` per pixel as the baseline.

Prints one JSON object: device, scene, image size, and per n_envs, for each workload the
compile time (lower + compile, s) and the steady-state frames/s (images or scans per second
summed over envs, best of 3 timing windows; one robot pose per env, random heading at a spawn
site):

* ``depth_rgb``      -- 84x84 depth + RGB (the column fast path; its shading caster is
  ``camera.shading_caster()``'s for the backend);
* ``depth_rgb_lit`` or ``depth_rgb_coded`` -- (``--ab``) the same images by the shading
  caster that is not the default: ``cast_grid_lit`` (a running minimum carrying distance,
  geom and lambert term) or ``cast_grid_coded`` (one integer minimum over face-coded keys,
  then one table lookup);
* ``dqn_obs``        -- the report's 85x84 uint8 DQN frame (grey + target mark + lidar row);
* ``lidar``          -- the 84-beam lidar alone;
* ``dqn_obs_lit``    -- (``--ab``) the DQN frame the previous way: the float image of
  ``render`` (``cast_grid_lit``), then ``encode_frame`` (same bytes, tested);
* ``depth_rgb_exact``-- (``--with-exact``) depth + RGB with every pixel cast exactly;
* ``mjx_ray_depth``  -- the same 84x84 depth images from ``mjx.ray`` vmapped over pixels and
  envs (the baseline; it misses cylinders, so in scenes with cylinders its image differs);

and the ratios ``depth_rgb / mjx_ray_depth`` and ``dqn_obs / mjx_ray_depth``. A workload that
fails (e.g. out of memory) reports its error and the run goes on.

    python benchmarks/render.py                                  # CPU: 16 and 64 envs
    python benchmarks/render.py --n-envs 1024 4096 16384          # GPU
"""

from __future__ import annotations

import homing_jax

homing_jax.import_mjx_quietly()  # mujoco.mjx prints import notes: keep the JSON on stdout clean

import argparse
import json
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _measure(fn, data, min_time_s: float, windows: int = 3) -> dict:
    """Compile time, then the best of ``windows`` timing windows lasting ``min_time_s`` in all
    (the best window filters out other processes sharing the machine)."""
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(data).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(data))  # warm-up
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(data))
    once = max(time.perf_counter() - t0, 1e-6)
    iters = int(max(2, min(1000, np.ceil(min_time_s / windows / once))))
    best = float("inf")
    for _ in range(windows):
        t0 = time.perf_counter()
        out = None
        for _ in range(iters):
            out = compiled(data)
        jax.block_until_ready(out)
        best = min(best, (time.perf_counter() - t0) / iters)
    return {"compile_s": round(compile_s, 3), "iters": iters, "s_per_call": best}


def _batched_data(scene, n: int, seed: int):
    """n robot poses (spawn sites, random headings) after MJX kinematics."""
    from mujoco import mjx

    from homing_jax.sim.robot import set_pose

    rng = np.random.default_rng(seed)
    xy = scene.info.spawn_xy[rng.integers(0, len(scene.info.spawn_xy), n)]
    yaw = rng.uniform(-np.pi, np.pi, n).astype(np.float32)
    m, info = scene.mjx_model, scene.info
    d0 = mjx.make_data(m)

    def place(x, y, a):
        return mjx.kinematics(m, set_pose(d0, info, x, y, a, jnp.float32(0.0)))

    return jax.jit(jax.vmap(place))(jnp.asarray(xy[:, 0]), jnp.asarray(xy[:, 1]), yaw)


def _workloads(scene, args):
    from mujoco import mjx

    from homing_jax.sensors.camera import CameraStatic, make_camera, pixel_slopes, render
    from homing_jax.sensors.lidar import LidarStatic, make_lidar, scan
    from homing_jax.sensors.observation import DqnObsStatic, make_dqn_observer, observe

    mx = scene.mjx_model
    cst = CameraStatic(width=args.width, height=args.height)
    ost = DqnObsStatic(camera=cst, lidar=LidarStatic(n_beams=args.width, round_m=0.1))
    cam = make_camera(scene, cst, column_reduce=args.reduce)
    obs = make_dqn_observer(scene, ost, column_reduce=args.reduce)
    lidar = make_lidar(scene, ost.lidar, column_reduce=args.reduce)
    u, v = pixel_slopes(cst)
    robot_bodies = sorted({int(scene.mj_model.geom_bodyid[g]) for g in scene.info.robot_geoms})

    def depth_rgb(cam_):
        def f(d):
            img = jax.vmap(lambda x: render(cam_, mx, x))(d)
            return img.depth, img.rgb

        return f

    def mjx_ray_depth(d):
        def one(x):
            o, mat = x.site_xpos[scene.info.camera_site], x.site_xmat[scene.info.camera_site]
            dirs = mat[:, 0] + u[None, :, None] * mat[:, 1] + v[:, None, None] * mat[:, 2]
            norm = jnp.linalg.norm(dirs, axis=-1, keepdims=True)
            dirs = (dirs / norm).reshape(-1, 3)
            dist, _ = jax.vmap(lambda vec: mjx.ray(mx, x, o, vec, bodyexclude=robot_bodies))(dirs)
            z = dist.reshape(cst.height, cst.width) / norm[..., 0]
            return jnp.where(dist.reshape(z.shape) >= 0, jnp.minimum(z, cst.far_m), cst.far_m)

        return jax.vmap(one)(d)

    out = {
        "depth_rgb": depth_rgb(cam),
        "dqn_obs": lambda d: jax.vmap(lambda x: observe(obs, mx, x))(d),
        "lidar": lambda d: jax.vmap(lambda x: scan(lidar, mx, x))(d),
    }
    if args.ab:  # the previous DQN frame: render()'s float image (cast_grid_lit), then encode
        from homing_jax.sensors._grid_shading import cast_grid_coded, cast_grid_lit
        from homing_jax.sensors.camera import _render, shading_caster
        from homing_jax.sensors.observation import encode_frame

        def depth_rgb_with(caster):  # depth + RGB by one named shading caster
            def f(d):
                img = jax.vmap(lambda x: _render(cam, mx, x, caster))(d)
                return img.depth, img.rgb

            return f

        other = cast_grid_lit if shading_caster() is cast_grid_coded else cast_grid_coded
        out["depth_rgb_" + other.__name__.rsplit("_", 1)[1]] = depth_rgb_with(other)

        def dqn_obs_lit(d):
            def one(x):
                img = render(obs.camera, mx, x)
                return encode_frame(img.grey, img.target, scan(obs.lidar, mx, x), obs.static)

            return jax.vmap(one)(d)

        out["dqn_obs_lit"] = dqn_obs_lit
    if args.with_exact:
        out["depth_rgb_exact"] = depth_rgb(
            make_camera(scene, CameraStatic(width=args.width, height=args.height, fast=False))
        )
    if not args.no_baseline:
        out["mjx_ray_depth"] = mjx_ray_depth
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scene", default="room10_partitions")
    p.add_argument(
        "--n-envs",
        nargs="+",
        default=["16", "64"],
        help="batch sizes, space or comma separated (GPU: 1024 4096 16384)",
    )
    p.add_argument("--width", type=int, default=84)
    p.add_argument("--height", type=int, default=84)
    p.add_argument(
        "--reduce",
        choices=["auto", "packed", "variadic", "unrolled"],
        default="auto",
        help="per-pixel reduction of the column caster",
    )
    p.add_argument(
        "--min-time",
        type=float,
        default=None,
        help="seconds of steady-state timing per workload (CPU 1, GPU 3)",
    )
    p.add_argument("--with-exact", action="store_true", help="also time the per-pixel caster")
    p.add_argument("--no-baseline", action="store_true", help="skip mjx.ray")
    p.add_argument(
        "--ab",
        action="store_true",
        help="also time the previous DQN frame path (float render + encode) as dqn_obs_lit and"
        " depth + RGB by the other shading caster",
    )
    args = p.parse_args(argv)

    from homing_jax.sensors.camera import shading_caster
    from homing_jax.sensors.raycast import make_caster_spec
    from homing_jax.sim.scene import load_scene

    dev = jax.devices()[0]
    min_time = args.min_time or (1.0 if dev.platform == "cpu" else 3.0)
    n_list = [int(x) for s in args.n_envs for x in str(s).split(",") if x]
    scene = load_scene(args.scene)
    report = {
        "benchmark": "render",
        "device": dev.device_kind,
        "platform": dev.platform,
        "scene": args.scene,
        "image": [args.height, args.width],
        "dqn_frame": [args.height + 1, args.width],
        "lidar_beams": args.width,
        "column_reduce": make_caster_spec(scene.mj_model, column_reduce=args.reduce).column_reduce,
        "shading_caster": shading_caster().__name__,
        "results": [],
    }
    for n in n_list:
        data = _batched_data(scene, n, seed=n)
        row = {"n_envs": n}
        for name, fn in _workloads(scene, args).items():
            _log(f"[render] n_envs={n} {name} ...")
            try:
                m = _measure(fn, data, min_time)
                m["frames_per_s"] = round(n / m.pop("s_per_call"), 1)
            except Exception as e:  # an OOM at one size must not lose the other numbers
                m = {"error": f"{type(e).__name__}: {str(e)[:200]}"}
            row[name] = m
        base = row.get("mjx_ray_depth", {}).get("frames_per_s")
        for name in ("depth_rgb", "depth_rgb_lit", "depth_rgb_coded", "dqn_obs", "dqn_obs_lit"):
            fps = row.get(name, {}).get("frames_per_s")
            if base and fps:
                row[f"ratio_{name}_vs_mjx_ray"] = round(fps / base, 2)
        report["results"].append(row)
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
