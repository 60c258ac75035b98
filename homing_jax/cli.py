"""``homing-jax``: the command-line entry point.

Every sub-command has ``--help``. ``main()`` is the only place that touches process-wide
settings (platform, XLA flags), never at import time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def _cmd_list(args) -> int:
    from homing_jax.rewards import list_rewards
    from homing_jax.sim.scene import list_scenes
    from homing_jax.tasks.homing import ACTION_SETS

    print("scenes:      ", ", ".join(list_scenes()))
    print("rewards:     ", ", ".join(list_rewards()))
    print("action sets: ", ", ".join(sorted(ACTION_SETS)))
    return 0


def _cmd_rollout(args) -> int:
    import jax
    import numpy as np

    from homing_jax.io.plots import plot_trajectories
    from homing_jax.tasks.homing import make_homing
    from homing_jax.training.rollout import make_rollout

    env = make_homing(args.scene, reward=args.reward, max_steps=args.max_steps)
    hyper, model = env.default_hyper(), env.scene.mjx_model
    fn = make_rollout(env, args.n_envs, args.steps)
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(jax.random.PRNGKey(args.seed), hyper, model))
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    tss, poses = jax.block_until_ready(fn(jax.random.PRNGKey(args.seed + 1), hyper, model))
    run_s = time.perf_counter() - t0
    del out
    agent_steps = args.n_envs * args.steps
    m = {k: np.asarray(v) for k, v in tss.metrics.items()}
    episodes = float(m["episode_done"].sum())
    summary = {
        "scene": args.scene,
        "device": str(jax.devices()[0]),
        "n_envs": args.n_envs,
        "steps": args.steps,
        "compile_s": round(compile_s, 2),
        "agent_steps_per_s": round(agent_steps / run_s, 1),
        "physics_steps_per_s": round(agent_steps * env.static.drive.substeps / run_s, 1),
        "episodes": int(episodes),
        "success_rate": float(m["success"].sum() / max(episodes, 1)),
        "collision_rate": float(m["collision"].sum() / max(episodes, 1)),
        "mean_reward": float(np.asarray(tss.reward).mean()),
    }
    print(json.dumps(summary, indent=1))
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "rollout_summary.json").write_text(json.dumps(summary, indent=1))
    png = plot_trajectories(
        out_dir / "rollout.png",
        env.scene,
        np.asarray(poses),
        np.asarray(tss.done),
        title=f"random policy in {args.scene}",
    )
    print(f"wrote {png}")
    return 0


def _cmd_render(args) -> int:
    from homing_jax.io.images import render_scene_png

    path = render_scene_png(args.scene, args.out, width=args.width, height=args.height)
    print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``homing-jax`` (sub-commands register here)."""
    p = argparse.ArgumentParser(prog="homing-jax", description=__doc__.splitlines()[0])
    p.add_argument(
        "--platform",
        choices=["cpu", "gpu", "auto"],
        default="auto",
        help="JAX platform (default: whatever JAX finds)",
    )
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("list", help="list scenes, rewards, action sets, presets")
    s.set_defaults(fn=_cmd_list)

    s = sub.add_parser("rollout", help="batched random-policy rollout: throughput + picture")
    s.add_argument("--scene", default="room8")
    s.add_argument("--n-envs", type=int, default=64)
    s.add_argument("--steps", type=int, default=60)
    s.add_argument("--max-steps", type=int, default=60, help="episode step limit")
    s.add_argument("--reward", default="simple")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", default="out")
    s.set_defaults(fn=_cmd_rollout)

    s = sub.add_parser("render", help="PNG of the robot's camera, depth, segmentation and map")
    s.add_argument("scene")
    s.add_argument("--out", default="view.png")
    s.add_argument("--width", type=int, default=84)
    s.add_argument("--height", type=int, default=84)
    s.set_defaults(fn=_cmd_render)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code."""
    args = build_parser().parse_args(argv)
    if args.platform != "auto":
        import jax

        jax.config.update("jax_platforms", args.platform)
    try:
        return int(args.fn(args) or 0)
    except (KeyError, ValueError) as e:
        print(f"homing-jax: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
