"""``homing-jax eval``: the greedy tests of a run's saved learners."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from homing_jax.cli_args import parse_assignments
from homing_jax.errors import UserError


def cmd_eval(args) -> int:
    """``homing-jax eval RUN [key=value ...]``: greedy tests of a run's saved learners (or its
    summary when the trainer has no evaluation), printed and written as JSON."""
    from homing_jax.io.console import compiling
    from homing_jax.io.results import SweepResults, check_out_file
    from homing_jax.launch.runs import eval_plan, evaluate_sweep

    run_dir = Path(args.run_dir)
    if not (run_dir / "spec.toml").is_file():
        raise UserError(f"{run_dir} is not a run directory (no spec.toml)")
    out = check_out_file(args.out if args.out else run_dir / "eval.json")
    overrides = parse_assignments(args.overrides)
    SweepResults(run_dir, complete=False)  # a damaged spec.toml / configs.json: named now
    # bad overrides, damaged learners, an unfinished sweep (without --partial): before compiling
    planned = eval_plan(run_dir, overrides, partial=args.partial)
    if planned is None:  # the trainer offers no evaluate: its summary
        print(SweepResults(args.run_dir).table())
        return 0

    def progress(line: str) -> None:
        if not args.quiet:
            print(line, file=sys.stderr, flush=True)

    import jax

    from homing_jax.io.run_lock import RunLock

    lock = RunLock(run_dir)  # writing into the run: not while a sweep writes it
    inside = Path(os.path.abspath(out)).is_relative_to(Path(os.path.abspath(run_dir)))
    if inside and jax.process_index() == 0:
        lock.acquire()
    try:
        with compiling(f"the evaluation of {run_dir}", quiet=args.quiet, and_run=True):
            rows = evaluate_sweep(
                run_dir, seed=args.seed, overrides=overrides, progress=progress, planned=planned
            )
        return _write_eval(rows, out)
    finally:
        lock.release()


def _write_eval(rows, out: Path) -> int:
    import jax

    from homing_jax.io.checkpoint import atomic_write_bytes
    from homing_jax.io.results import format_table

    # means only: with every metric's min and max the table was ~26 columns (eval.json has them)
    means = [k for k in rows[0] if k != "per_seed" and not k.endswith(("_min", "_max"))]
    print(format_table(rows, means))
    print("mean over seeds; per-seed values and min/max in the JSON file")
    if jax.process_index() == 0:  # every host evaluates; one writes
        atomic_write_bytes(out, json.dumps(rows, indent=1).encode())
    print(f"wrote {out}")
    return 0
