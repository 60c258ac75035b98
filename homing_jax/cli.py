"""``homing-jax``: the command-line entry point.

Every sub-command has ``--help``. ``main()`` is the only place that touches process-wide
settings (platform, XLA flags and logging, the compilation cache, ``jax.distributed``), never at
import time. A mistake of the user's (a missing file, a bad key or value, failing user code)
ends with one line, ``homing-jax: error: ...``, and exit code 2.

    homing-jax list                                   tasks, scenes, rewards, learners, presets
    homing-jax show PRESET                            every key of a preset: default, type, help
    homing-jax train PRESET lr=3e-4 reward=x --seeds 4 --out runs/a
    homing-jax sweep train/sweeps/quickstart.toml [key=value ...] [--resume] [--out DIR]
    homing-jax eval runs/a                            evaluate saved learners, or print summary
    homing-jax bench sweep [ARGS...]                  run benchmarks/NAME.py
    homing-jax rollout | render ...                   tools (homing_jax.cli_tools)
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

from homing_jax import cli_tools
from homing_jax.cli_args import parse_assignments, parse_value  # noqa: F401  (public here too)
from homing_jax.cli_eval import cmd_eval as _cmd_eval
from homing_jax.errors import ProcessLostError, UserError

_MAX_GROUPS = 32  # homing_jax.launch.sweep_spec.MAX_GROUPS, without importing it for --help


def _cmd_list(args) -> int:
    from homing_jax.launch.catalog import catalog

    kinds = catalog()
    width = max(len(k) for k in kinds) + 2
    for kind, names in kinds.items():
        if kind == "presets":
            print(f"{kind}:")
            print("\n".join(f"  {line}" for line in names))
        else:
            print(f"{kind + ':':<{width}}{', '.join(names)}")
    return 0


def _finish(res) -> int:
    if not res.complete:
        return 3  # stopped by --max-chunks: resumable
    print(f"results in {res.run_dir}")
    return 0


def check_out(out: str | Path, resume: bool) -> Path:
    """Check a run directory before anything is planned (see ``io.results.check_run_dir``)."""
    from homing_jax.io.results import check_run_dir

    return check_run_dir(out, resume, cli=True)


def _confirm_groups(spec, yes: bool):
    # --yes lifts the cap on static groups to this spec's count, so that the run directory's
    # spec.toml records it and `eval` / `--resume --yes` plan the same spec.
    from homing_jax.launch.sweep_plan import count_groups

    if not yes:
        return spec
    return dataclasses.replace(spec, max_groups=max(spec.max_groups, count_groups(spec)))


def _run(spec, out: Path, args) -> int:
    from homing_jax.launch.sweep import run_sweep

    if args.max_chunks is not None and args.max_chunks < 1:
        raise UserError(f"--max-chunks must be >= 1, got {args.max_chunks}")
    res = run_sweep(
        spec,
        out,
        resume=args.resume,
        quiet=args.quiet,
        max_chunks=args.max_chunks,
        yes=getattr(args, "yes", False),
    )
    return _finish(res)


def _cmd_train(args) -> int:
    from homing_jax.launch.sweep import parse_spec

    spec = parse_spec(
        {
            "name": args.preset,
            "preset": args.preset,
            "seeds": args.seeds,
            "seed": args.seed,
            "overrides": parse_assignments(args.overrides),
        }
    )
    # A fresh, timestamped directory per `train` unless --out names one (needed to --resume).
    if args.out is None and args.resume:
        raise UserError("--resume needs --out (the run directory to continue)")
    out = check_out(args.out or time.strftime(f"runs/{args.preset}_%Y%m%d-%H%M%S"), args.resume)
    return _run(spec, out, args)


def _cmd_sweep(args) -> int:
    from homing_jax.launch.sweep import parse_spec

    spec = parse_spec(args.spec)
    overrides = parse_assignments(args.overrides)
    axis_keys = set(spec.grid) | set(spec.random) | {k for c in spec.cases for k in c}
    on_axes = sorted(set(overrides) & axis_keys)
    if on_axes:
        raise UserError(
            f"{args.spec}: {', '.join(on_axes)} vary on the spec's axes; an override would be "
            "replaced by them (edit the axes instead)"
        )
    spec = dataclasses.replace(spec, overrides={**spec.overrides, **overrides})
    if args.tensorboard:
        spec = dataclasses.replace(spec, tensorboard=True)
    from homing_jax.io.results import default_run_dir

    out = check_out(args.out or default_run_dir(spec.name), args.resume)
    return _run(_confirm_groups(spec, args.yes), out, args)


def _cmd_show(args) -> int:
    from homing_jax.launch.describe import describe_preset, format_rows
    from homing_jax.launch.memory import preset_estimate

    rows = describe_preset(args.preset)
    print(f"preset {args.preset}: the values it runs with (key=value to override)")
    print(format_rows(rows, long=args.long))
    est = preset_estimate(args.preset)  # shapes only: nothing compiles
    print(f"memory of one run at these values: {est.line().split(': ', 1)[1]}")
    return 0


def _run_options(s: argparse.ArgumentParser, out_default: str) -> None:
    s.add_argument("--out", default=None, help=f"run directory (default {out_default})")
    s.add_argument("--resume", action="store_true", help="continue the sweep in --out")
    s.add_argument("--quiet", action="store_true", help="no progress bar or summary table")
    s.add_argument(
        "--max-chunks",
        type=int,
        default=None,
        help="stop after N chunk steps (exit code 3); continue later with --resume",
    )


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors, a sub-command's too, end in one ``homing-jax: error:``
    line naming the sub-command (argparse's own would start ``homing-jax train: error:``)."""

    def error(self, message: str):
        self.print_usage(sys.stderr)
        cmd = self.prog.removeprefix("homing-jax").strip()
        self.exit(2, f"homing-jax: error: {cmd + ': ' if cmd else ''}{message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``homing-jax`` (sub-commands register here)."""
    p = _Parser(
        prog="homing-jax",
        description="Vectorised JAX/MJX training of differential-drive robots: list what "
        "exists, show a preset's keys, train a preset or run a sweep spec, evaluate a run.",
        epilog="User mistakes end with 'homing-jax: error: ...' (exit code 2). Compiled "
        "programs are cached in ~/.cache/homing_jax/jax ($XDG_CACHE_HOME/homing_jax/jax; "
        "--no-compile-cache or HOMING_JAX_NO_CACHE=1: off).",
    )
    p.add_argument(
        "--no-compile-cache",
        action="store_true",
        help="compile every program afresh: no persistent compilation cache "
        "(same as HOMING_JAX_NO_CACHE=1)",
    )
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
    s.set_defaults(fn=_cmd_list, light=True)  # starts no JAX (unless --import asks for it)

    s = sub.add_parser("show", help="a preset's static and traced keys: default, type, help")
    s.add_argument("preset", help="preset name (see: homing-jax list)")
    s.add_argument("--long", action="store_true", help="the whole help of every key")
    s.set_defaults(fn=_cmd_show)

    s = sub.add_parser("train", help="train a preset (key=value overrides) over seeds")
    s.add_argument("preset", help="preset name (see: homing-jax list; keys: homing-jax show)")
    s.add_argument("overrides", nargs="*", metavar="key=value", help="static or traced key")
    s.add_argument("--seeds", type=int, default=1, help="independent runs (>= 1)")
    s.add_argument("--seed", type=int, default=0, help="base PRNG seed")
    _run_options(s, "runs/<preset>_<YYYYmmdd-HHMMSS>, a new one per call")
    s.add_argument(
        "--yes", action="store_true", help="run even if the memory estimate exceeds the device's"
    )
    s.set_defaults(fn=_cmd_train)

    s = sub.add_parser("sweep", help="run a TOML sweep spec (one compile per static group)")
    s.add_argument("spec", help="sweep spec, e.g. train/sweeps/quickstart.toml")
    s.add_argument(
        "overrides",
        nargs="*",
        metavar="key=value",
        help="static or traced key, merged into the spec's [overrides]",
    )
    _run_options(s, "runs/<spec name>")
    s.add_argument(
        "--yes",
        action="store_true",
        help=f"run a spec of more than {_MAX_GROUPS} static groups (one compile each), or "
        "one whose memory estimate exceeds the device's",
    )
    s.add_argument(
        "--tensorboard",
        action="store_true",
        help="live TensorBoard event files in RUN_DIR/tensorboard (extra [tensorboard])",
    )
    s.set_defaults(fn=_cmd_sweep)

    s = sub.add_parser("eval", help="evaluate a run directory's saved learners (or summarise)")
    s.add_argument("run_dir", help="a directory written by train or sweep")
    s.add_argument(
        "overrides",
        nargs="*",
        metavar="key=value",
        help="test in another setting, e.g. scene=room10_partitions max_steps=100",
    )
    s.add_argument("--seed", type=int, default=1, help="PRNG seed of the evaluation episodes")
    s.add_argument("--quiet", action="store_true", help="no compile messages")
    s.add_argument(
        "--out", default=None, help="JSON file of the results (default: RUN_DIR/eval.json)"
    )
    s.add_argument(
        "--partial",
        action="store_true",
        help="test a sweep that has not finished, its learners as they are (else refused)",
    )
    s.set_defaults(fn=_cmd_eval)

    cli_tools.add_parsers(sub)
    return p


def _on_cpu(platform: str) -> bool:
    # Decided before JAX starts its backends: asked for, or no GPU plugin installed.
    import importlib.util

    if platform != "auto" or os.environ.get("JAX_PLATFORMS"):
        return (platform if platform != "auto" else os.environ["JAX_PLATFORMS"]) == "cpu"
    plugins = ("jax_cuda12_plugin", "jax_cuda13_plugin", "jax_rocm60_plugin", "libtpu")
    return all(importlib.util.find_spec(p) is None for p in plugins)


def _setup(args) -> None:
    if _on_cpu(args.platform):
        # XLA:CPU logs "Very slow compile? If you want to file a bug..." at level ERROR for the
        # long MJX compiles that are normal here; its real errors reach Python as exceptions.
        os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
    import jax

    if args.platform != "auto":
        jax.config.update("jax_platforms", args.platform)
    from homing_jax.io.console import NO_CACHE_ENV, enable_compilation_cache, import_mjx_quietly

    if args.no_compile_cache:  # the environment too: API calls of the command read it
        os.environ[NO_CACHE_ENV] = "1"
    enable_compilation_cache()  # a rerun loads its compiled programs instead of compiling
    import_mjx_quietly()  # no "Failed to import warp" notices


def _error_text(e: Exception) -> str:
    # A KeyError's str() is the repr of its key (quoted); its message is args[0].
    text = str(e.args[0]) if isinstance(e, KeyError) and e.args else str(e)
    return " ".join(text.split()) or type(e).__name__  # one line


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (2: a user error, printed as one line)."""
    args = build_parser().parse_args(argv)
    # `list` starts no JAX; where JAX runs already (or user code may need it), set it up
    if args.imports or not getattr(args, "light", False) or "jax" in sys.modules:
        _setup(args)
    if args.distributed:
        _init_distributed()
    try:
        if args.imports:
            from homing_jax.launch.overrides import import_user_code

            import_user_code(args.imports, "--import")
        return int(args.fn(args) or 0)
    except ProcessLostError as e:
        # another host died: skip JAX's shutdown barrier, which would wait for it
        print(f"homing-jax: error: {_error_text(e)}", file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(1)
    except (UserError, KeyError, ValueError) as e:
        print(f"homing-jax: error: {_error_text(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        from homing_jax.launch.stop import Terminated

        if isinstance(e, Terminated):  # SIGTERM (a scheduler, a preemption): as Ctrl-C
            print(f"homing-jax: {e}: rerun with --resume", file=sys.stderr, flush=True)
            return 128 + e.signum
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
    if "HOMING_JAX_HEARTBEAT_S" in os.environ:  # how soon a lost host is noticed (JAX: 100 s)
        kw["heartbeat_timeout_seconds"] = int(os.environ["HOMING_JAX_HEARTBEAT_S"])
    jax.distributed.initialize(**kw)  # coordinator from JAX_COORDINATOR_ADDRESS or auto-detect


if __name__ == "__main__":
    sys.exit(main())
