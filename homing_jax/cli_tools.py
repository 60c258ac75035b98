"""The tool sub-commands of ``homing-jax``: ``bench``, ``rollout`` and ``render``.

Their parsers (:func:`add_parsers`, called by :func:`homing_jax.cli.build_parser`) and their
implementations; every heavy import is inside a command, so ``--help`` stays fast.

    homing-jax bench sweep [ARGS...]                  run benchmarks/NAME.py
    homing-jax rollout --scene room8 --n-envs 64      random-policy throughput + trajectories
    homing-jax render room8 --out view.png            what the robot sees, as one PNG
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from homing_jax.errors import UserError


def add_parsers(sub) -> None:
    """Register ``video``, ``bench``, ``rollout`` and ``render`` on the CLI's sub-parsers."""
    s = sub.add_parser("video", help="animated GIF of a trained run's greedy episodes")
    s.add_argument("run_dir", help="a sweep's run directory")
    s.add_argument("--out", default=None, help="GIF to write (default RUN_DIR/episode.gif)")
    s.add_argument("--episodes", type=int, default=2, help="episodes in the GIF")
    s.add_argument("--config", type=int, default=None, help="config id (default: the best)")
    s.add_argument("--seed", type=int, default=None, help="run seed (default: the config's best)")
    s.add_argument("--episode-seed", type=int, default=0, help="PRNG seed of the spawns")
    s.add_argument("--max-moves", type=int, default=None, help="moves per episode at most")
    s.add_argument("--fps", type=float, default=4.0, help="frames per second")
    s.set_defaults(fn=cmd_video)

    s = sub.add_parser("bench", help="run benchmarks/NAME.py (extra args are passed on)")
    s.add_argument("name")
    s.add_argument("args", nargs=argparse.REMAINDER, help="arguments of the benchmark")
    s.add_argument("--dir", default="benchmarks", help="benchmark folder")
    s.set_defaults(fn=cmd_bench)

    s = sub.add_parser("rollout", help="batched random-policy rollout: throughput + picture")
    s.add_argument(
        "--task", default="homing", help="a registered task with an MJX scene (default homing)"
    )
    s.add_argument("--scene", default=None, help="scene name (default: the task's own)")
    s.add_argument("--n-envs", type=int, default=64, help="robots stepped in parallel")
    s.add_argument("--steps", type=int, default=60, help="moves of every robot")
    s.add_argument(
        "--max-steps", type=int, default=None, help="episode step limit (default: the task's)"
    )
    s.add_argument("--reward", default=None, help="reward system (default: the task's)")
    s.add_argument("--seed", type=int, default=0, help="PRNG seed")
    s.add_argument(
        "--out", default="out", help="folder of rollout_summary.json and rollout.png (default out)"
    )
    s.add_argument("--quiet", action="store_true", help="no compile messages")
    s.set_defaults(fn=cmd_rollout)

    s = sub.add_parser("render", help="PNG of the robot's camera, depth, segmentation and map")
    s.add_argument("scene", help="scene name (see: homing-jax list)")
    s.add_argument("--out", default="view.png", help="PNG file to write (default view.png)")
    s.add_argument("--width", type=int, default=84, help="camera image width in pixels")
    s.add_argument("--height", type=int, default=84, help="camera image height in pixels")
    s.add_argument(
        "--pose",
        type=float,
        nargs=3,
        metavar=("X_M", "Y_M", "YAW_DEG"),
        help="robot pose (default: first spawn site, facing the target)",
    )
    s.set_defaults(fn=cmd_render)


def cmd_bench(args) -> int:
    """``homing-jax bench NAME``: run ``benchmarks/NAME.py`` with the remaining arguments."""
    import runpy

    root = Path(args.dir)
    path = root / f"{args.name}.py"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in root.glob("*.py"))) or "(none)"
        hint = "" if root.is_dir() else "; benchmarks need a source checkout: cd there or --dir"
        raise KeyError(f"unknown benchmark '{args.name}' in {root}; known: {known}{hint}")
    sys.argv = [str(path), *args.args]
    print(
        f"running {path} {' '.join(args.args)} (its compiles and timed runs take a while)",
        file=sys.stderr,
        flush=True,
    )
    runpy.run_path(str(path), run_name="__main__")
    return 0


def cmd_rollout(args) -> int:
    """``homing-jax rollout``: a batched random-policy rollout, its throughput and picture."""
    import jax
    import numpy as np

    from homing_jax.contract import check_task
    from homing_jax.engine.rollout import make_rollout
    from homing_jax.io.checkpoint import atomic_write_bytes
    from homing_jax.io.console import compiling
    from homing_jax.io.plots import plot_trajectories
    from homing_jax.io.results import check_writable_dir
    from homing_jax.registry import make_task
    from homing_jax.tasks.core import RobotTask

    for flag, v in (
        ("--n-envs", args.n_envs),
        ("--steps", args.steps),
        ("--max-steps", args.max_steps),
    ):
        if v is not None and v < 1:
            raise UserError(f"{flag} must be >= 1, got {v}")
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise UserError(f"--out {args.out} is a file; expected a folder for the rollout's files")
    check_writable_dir(Path(args.out), "--out ")
    kw = {k: v for k, v in (("reward", args.reward), ("max_steps", args.max_steps)) if v}
    try:
        env = make_task(args.task, args.scene, **kw)
    except TypeError as e:  # a keyword the task's factory does not take
        raise UserError(f"task {args.task!r}: {e}") from None
    if "scene" not in check_task(env).capabilities or not isinstance(env, RobotTask):
        raise UserError(
            f"task {args.task!r} has no MJX scene to roll robots out in (a table task?); "
            "rollout steps robot tasks (homing, facing, a registered one)"
        )
    hyper, model = env.default_hyper(), env.scene.mjx_model
    scene = env.info.name
    fn = make_rollout(env, args.n_envs, args.steps)
    t0 = time.perf_counter()
    with compiling(f"the rollout ({args.n_envs} envs x {args.steps} steps)", quiet=args.quiet):
        out = jax.block_until_ready(fn(jax.random.PRNGKey(args.seed), hyper, model))
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    tss, poses, targets = jax.block_until_ready(fn(jax.random.PRNGKey(args.seed + 1), hyper, model))
    run_s = time.perf_counter() - t0
    del out
    agent_steps = args.n_envs * args.steps
    m = {k: np.asarray(v) for k, v in tss.metrics.items()}
    episodes = float(m["episode_done"].sum())
    real = ~(np.asarray(tss.first) & ~np.asarray(tss.done))
    summary = {
        "task": args.task,
        "scene": scene,
        "device": str(jax.devices()[0]),
        "n_envs": args.n_envs,
        "steps": args.steps,
        "compile_s": round(compile_s, 2),
        "agent_steps_per_s": round(agent_steps / run_s, 1),
        "physics_steps_per_s": round(agent_steps * env.static.drive.substeps / run_s, 1),
        "episodes": int(episodes),
        **{
            f"{k}_rate": float(m[k].sum() / max(episodes, 1))
            for k in ("success", "collision")
            if k in m
        },
        # a next_step autoreset call (first & ~done) is no transition: its reward is no sample
        "mean_reward": float(np.asarray(tss.reward)[real].mean()) if real.any() else 0.0,
    }
    print(json.dumps(summary, indent=1))
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out_dir / "rollout_summary.json", json.dumps(summary, indent=1).encode())
    png = plot_trajectories(
        out_dir / "rollout.png",
        env.scene,
        np.asarray(poses),
        np.asarray(tss.done),
        title=f"random policy in {scene}: the first {min(args.n_envs, 16)} robots' paths",
        first=np.asarray(tss.first),
        targets=np.asarray(targets),
    )
    print(f"wrote {png}")
    return 0


def cmd_render(args) -> int:
    """``homing-jax render``: the sensors render what the robot sees, io draws the PNG."""
    import math

    from homing_jax.io.images import write_view_png
    from homing_jax.io.results import check_out_file
    from homing_jax.sensors.views import robot_view
    from homing_jax.sim.scene import load_scene

    for flag, v in (("--width", args.width), ("--height", args.height)):
        if v < 1:
            raise UserError(f"{flag} must be >= 1 (pixels), got {v}")
    check_out_file(args.out)
    sc, pose = load_scene(args.scene), None
    if args.pose is not None:
        x0, x1, y0, y1 = sc.info.extent_xy
        if not (x0 <= args.pose[0] <= x1 and y0 <= args.pose[1] <= y1):
            raise UserError(
                f"--pose {args.pose[0]:g} {args.pose[1]:g} is outside {args.scene}'s "
                f"floor: x in [{x0:g}, {x1:g}], y in [{y0:g}, {y1:g}] m"
            )
        pose = (args.pose[0], args.pose[1], math.radians(args.pose[2]))
    from homing_jax.io.console import compiling

    what = f"the {args.scene} sensors ({args.width}x{args.height} camera, depth, lidar)"
    with compiling(what, and_run=True):  # the ray casts compile once
        view = robot_view(sc, width=args.width, height=args.height, pose=pose)
    print(f"wrote {write_view_png(view, args.out)}")
    return 0


def cmd_video(args) -> int:
    """``homing-jax video RUN_DIR``: GIF of greedy episodes (map + path, view, Q-values)."""
    from homing_jax.io.results import check_out_file
    from homing_jax.launch.episode_gif import write_episode_gif

    run_dir = Path(args.run_dir)
    moves = 1 if args.max_moves is None else args.max_moves
    for flag, v in (("--episodes", args.episodes), ("--max-moves", moves)):
        if v < 1:
            raise UserError(f"{flag} must be >= 1, got {v}")
    if not args.fps > 0:
        raise UserError(f"--fps must be > 0 (frames per second), got {args.fps:g}")
    if not (run_dir / "spec.toml").is_file():
        raise UserError(f"{run_dir} is not a run directory (no spec.toml)")
    check_out_file(args.out or run_dir / "episode.gif")
    out = write_episode_gif(
        run_dir,
        args.out or run_dir / "episode.gif",
        args.episodes,
        config=args.config,
        seed=args.seed,
        episode_seed=args.episode_seed,
        max_moves=args.max_moves,
        fps=args.fps,
        say=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print(f"wrote {out}")
    return 0
