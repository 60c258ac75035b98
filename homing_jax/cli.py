"""``homing-jax``: the command-line entry point.

Every sub-command has ``--help``. ``main()`` is the only place that touches process-wide
settings (platform, XLA flags, ``jax.distributed``), never at import time.

    homing-jax list                                   tasks, scenes, rewards, learners, presets
    homing-jax train PRESET lr=3e-4 reward=x --seeds 4 --out runs/a
    homing-jax sweep train/sweeps/toy.toml [--resume] [--quiet] [--out DIR]
    homing-jax eval runs/a                            evaluate saved learners, or print summary
    homing-jax bench sweep [ARGS...]                  run benchmarks/NAME.py
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

LEARNERS = ("dqn", "dsom_q", "linear_q")
TASKS = {"homing": "homing_jax.tasks.homing", "facing": "homing_jax.tasks.facing"}


def _cmd_list(args) -> int:
    import importlib.util

    from homing_jax.rewards import list_rewards
    from homing_jax.sim.scene import list_scenes
    from homing_jax.tasks.homing import ACTION_SETS, OBS_MODES
    from homing_jax.training.presets import list_presets

    tasks = [t for t, mod in TASKS.items() if importlib.util.find_spec(mod) is not None]
    print("tasks:       ", ", ".join(tasks))
    print("scenes:      ", ", ".join(list_scenes()))
    print("rewards:     ", ", ".join(list_rewards()))
    print("learners:    ", ", ".join(LEARNERS))
    print("action sets: ", ", ".join(sorted(ACTION_SETS)))
    print("homing obs:  ", ", ".join(OBS_MODES))
    print("presets:")
    for name, desc in list_presets().items():
        print(f"  {name:<20} {desc}")
    return 0


def parse_value(raw: str) -> object:
    """One override value: TOML (``3e-4``, ``[1, 2]``, ``true``, ``{a = 1}``), else JSON
    (``{"hidden_sizes": [256, 256]}``), else the string itself (``simple``).

    An integral float written with an exponent (``1e5``) becomes an int, so that counts such
    as ``replay_size=1e5`` read as the ints they mean.
    """
    import tomllib

    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        if raw.strip()[:1] not in ("{", "["):
            return raw
        try:
            return json.loads(raw)
        except json.JSONDecodeError as e:
            raise ValueError(f"value {raw!r} is neither TOML nor JSON ({e})") from None
    if isinstance(value, float) and value.is_integer() and "e" in raw.lower():
        return int(value)
    return value


def parse_assignments(items: list[str]) -> dict[str, object]:
    """``["lr=3e-4", "reward=simple", "sizes=[1, 2]"]`` -> dict; values by :func:`parse_value`.

    Raises:
        ValueError: an item without ``=`` or a key, or a bracketed value that does not parse.
    """
    out: dict[str, object] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"expected key=value, got '{item}'")
        out[key.strip()] = parse_value(raw)
    return out


def _finish(res) -> int:
    if not res.complete:
        return 3  # stopped by --max-chunks: resumable
    print(f"results in {res.run_dir}")
    return 0


def _cmd_train(args) -> int:
    from homing_jax.training.sweep import run_sweep

    spec = {
        "name": args.preset,
        "preset": args.preset,
        "seeds": args.seeds,
        "seed": args.seed,
        "overrides": parse_assignments(args.overrides),
    }
    # A fresh, timestamped directory per `train` unless --out names one (needed to --resume).
    if args.out is None and args.resume:
        raise ValueError("--resume needs --out (the run directory to continue)")
    out = args.out or time.strftime(f"runs/{args.preset}_%Y%m%d-%H%M%S")
    res = run_sweep(spec, out, resume=args.resume, quiet=args.quiet, max_chunks=args.max_chunks)
    return _finish(res)


def _cmd_sweep(args) -> int:
    from homing_jax.training.sweep import parse_spec, run_sweep

    spec = parse_spec(args.spec)
    res = run_sweep(
        spec, args.out, resume=args.resume, quiet=args.quiet, max_chunks=args.max_chunks
    )
    return _finish(res)


def _cmd_eval(args) -> int:
    from homing_jax.io.results import SweepResults, format_table
    from homing_jax.training.sweep import evaluate_sweep

    rows = evaluate_sweep(args.run_dir, seed=args.seed)
    if rows is None:
        print(SweepResults(args.run_dir).table())
        return 0
    print(format_table(rows, list(rows[0])))
    out = Path(args.run_dir) / "eval.json"
    out.write_text(json.dumps(rows, indent=1))
    print(f"wrote {out}")
    return 0


def _cmd_bench(args) -> int:
    import runpy

    root = Path(args.dir)
    path = root / f"{args.name}.py"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in root.glob("*.py"))) or "(none)"
        raise KeyError(f"unknown benchmark '{args.name}' in {root}; known: {known}")
    sys.argv = [str(path), *args.args]
    runpy.run_path(str(path), run_name="__main__")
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
    real = ~(np.asarray(tss.first) & ~np.asarray(tss.done))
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
        # a next_step autoreset call (first & ~done) is no transition: its reward is no sample
        "mean_reward": float(np.asarray(tss.reward)[real].mean()) if real.any() else 0.0,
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
        first=np.asarray(tss.first),
    )
    print(f"wrote {png}")
    return 0


def _cmd_render(args) -> int:
    from homing_jax.io.images import render_scene_png

    pose = None
    if args.pose is not None:
        import math

        pose = (args.pose[0], args.pose[1], math.radians(args.pose[2]))
    path = render_scene_png(args.scene, args.out, width=args.width, height=args.height, pose=pose)
    print(f"wrote {path}")
    return 0


def _run_options(s: argparse.ArgumentParser) -> None:
    s.add_argument("--out", default=None, help="run directory (default runs/<name>)")
    s.add_argument("--resume", action="store_true", help="continue the sweep in --out")
    s.add_argument("--quiet", action="store_true", help="no progress bar or summary table")
    s.add_argument(
        "--max-chunks",
        type=int,
        default=None,
        help="stop after N chunk steps (exit code 3); continue later with --resume",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``homing-jax`` (sub-commands register here)."""
    p = argparse.ArgumentParser(prog="homing-jax", description=__doc__.splitlines()[0])
    p.add_argument(
        "--platform",
        choices=["cpu", "gpu", "auto"],
        default="auto",
        help="JAX platform (default: whatever JAX finds)",
    )
    p.add_argument(
        "--import",
        dest="imports",
        action="append",
        default=[],
        metavar="MODULE_OR_FILE",
        help="import user code first (registers rewards/presets); repeatable",
    )
    p.add_argument(
        "--distributed",
        action="store_true",
        help="call jax.distributed.initialize() first (multi-host; JAX_COORDINATOR_ADDRESS, "
        "JAX_NUM_PROCESSES, JAX_PROCESS_ID or SLURM)",
    )
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("list", help="list tasks, scenes, rewards, learners, presets")
    s.set_defaults(fn=_cmd_list)

    s = sub.add_parser("train", help="train a preset (key=value overrides) over seeds")
    s.add_argument("preset", help="preset name (see `homing-jax list`)")
    s.add_argument("overrides", nargs="*", metavar="key=value", help="static or hyper key")
    s.add_argument("--seeds", type=int, default=1, help="independent runs (>= 1)")
    s.add_argument("--seed", type=int, default=0, help="base PRNG seed")
    _run_options(s)
    s.set_defaults(fn=_cmd_train)

    s = sub.add_parser("sweep", help="run a TOML sweep spec (one compile per static group)")
    s.add_argument("spec", help="sweep spec, e.g. train/sweeps/toy.toml")
    _run_options(s)
    s.set_defaults(fn=_cmd_sweep)

    s = sub.add_parser("eval", help="evaluate a run directory's saved learners (or summarise)")
    s.add_argument("run_dir")
    s.add_argument("--seed", type=int, default=1, help="PRNG seed of the evaluation episodes")
    s.set_defaults(fn=_cmd_eval)

    s = sub.add_parser("bench", help="run benchmarks/NAME.py (extra args are passed on)")
    s.add_argument("name")
    s.add_argument("args", nargs=argparse.REMAINDER, help="arguments of the benchmark")
    s.add_argument("--dir", default="benchmarks", help="benchmark folder")
    s.set_defaults(fn=_cmd_bench)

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
    s.add_argument(
        "--pose",
        type=float,
        nargs=3,
        metavar=("X_M", "Y_M", "YAW_DEG"),
        help="robot pose (default: first spawn site, facing the target)",
    )
    s.set_defaults(fn=_cmd_render)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code."""
    args = build_parser().parse_args(argv)
    if args.platform != "auto":
        import jax

        jax.config.update("jax_platforms", args.platform)
    if args.distributed:
        _init_distributed()
    import homing_jax

    homing_jax.import_mjx_quietly()  # stdout: only what the command prints
    try:
        if args.imports:
            from homing_jax.training.presets import import_user_code

            import_user_code(args.imports)
        return int(args.fn(args) or 0)
    except KeyError as e:
        print(f"homing-jax: error: {e.args[0] if e.args else e}", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"homing-jax: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ninterrupted; every finished chunk is saved: rerun with --resume", file=sys.stderr)
        return 130


def _init_distributed() -> None:
    import os

    import jax

    kw = {}
    if "JAX_NUM_PROCESSES" in os.environ:
        kw["num_processes"] = int(os.environ["JAX_NUM_PROCESSES"])
    if "JAX_PROCESS_ID" in os.environ:
        kw["process_id"] = int(os.environ["JAX_PROCESS_ID"])
    jax.distributed.initialize(**kw)  # coordinator from JAX_COORDINATOR_ADDRESS or auto-detect


if __name__ == "__main__":
    sys.exit(main())
