"""Reading trained runs back: their learners, ``init_from`` transfer, and greedy tests.

* :func:`learner_of_run` -- the final learner of one run of a sweep's run directory;
* :func:`read_learner` -- a learner file's bytes, checked against its commit record;
* :func:`with_init_from` -- a spec's ``init_from``: a model file (msgpack params, as
  ``params_to_bytes`` writes) or an earlier run directory. From a run directory the model is
  the final learner of config ``config`` (default: the best ``level`` of its summary) and seed
  ``seed`` (default: that config's seed with the highest last primary metric). Every run of the
  new sweep starts from those params (fresh optimiser and target); the learner needs
  ``load_params``;
* :func:`evaluate_sweep` -- ``homing-jax eval``: each run's final learner tested by the task's
  protocol, optionally with overrides (another scene: a cross-room test).
"""

from __future__ import annotations

import copy
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from homing_jax.engine.batching import stack_inputs
from homing_jax.engine.loop import as_arrays
from homing_jax.engine.trainer_types import program_parts
from homing_jax.errors import UserError
from homing_jax.io import checkpoint, results
from homing_jax.launch.lapack_batch import safe_runs_for_jaxpr
from homing_jax.launch.sweep_plan import plan
from homing_jax.launch.sweep_spec import parse_spec
from homing_jax.sim.tracing import traced_once


def final_learners(run_dir: Path, group: int) -> dict[tuple[int, int], Path]:
    """(config, seed) -> the learner file of its batch's last committed chunk."""
    out = {}
    for ckpt in sorted((Path(run_dir) / "ckpt").glob(f"g{group:03d}_b???.msgpack")):
        extra = checkpoint.load_extra(ckpt)
        learner = Path(run_dir) / "learner" / f"{ckpt.stem}_c{int(extra['chunk']):04d}.msgpack"
        for c, s in extra["runs"]:
            out[(int(c), int(s))] = learner
    return out


def read_learner(path: str | Path) -> bytes:
    """The bytes of a run directory's learner file, verified against its batch's commit record.

    The record (``ckpt/gXXX_bYYY.msgpack``, itself checksummed) lists the learner file's size
    and CRC-32; this is the one reader of learner files (``eval``, ``init_from``, ``video``
    and the Python API go through it).

    Raises:
        CheckpointError: the file is missing, unreadable, or not the one its record lists
            (truncated, overwritten or damaged), naming the file and its record.
    """
    path = Path(path)
    run_dir = path.parent.parent
    ckpt = run_dir / "ckpt" / f"{path.stem.rsplit('_c', 1)[0]}.msgpack"
    units = checkpoint.load_extra(ckpt).get("unit", []) if ckpt.is_file() else []
    record = next((dict(f) for f in units if f.get("kind") == "learner"), None)
    data = checkpoint.read_bytes(path)
    if record is not None:
        if record["file"] != path.relative_to(run_dir).as_posix():
            raise checkpoint.CheckpointError(path, f"not the learner {ckpt} commits")
        why = checkpoint.check_record(run_dir, record, data)
        if why is not None:
            raise checkpoint.CheckpointError(path, f"{why} (its record: {ckpt})")
    return data


def _load_batch_learners(g, path: Path, spec) -> tuple[Any, list[tuple[int, int]], Any]:
    data = read_learner(path)
    runs = [tuple(int(x) for x in r) for r in checkpoint.load_extra(path, data)["runs"]]
    keys, hyper = stack_inputs(g, runs, spec.seed)
    tr = g.trainer
    shape = jax.eval_shape(jax.vmap(lambda k, h: tr.learner_state(tr.init(k, h))), keys, hyper)
    state, _ = checkpoint.load_tree(path, shape, data)
    return state, runs, hyper


def _span(what: str, ids: list[int]) -> str:
    if len(ids) == 1:
        return f"valid: {ids[0]} (its only {what})"
    return f"valid: {ids[0]}..{ids[-1]} ({len(ids)} {what}s)"


def learner_of_run(
    run_dir: str | Path, config: int | None = None, seed: int | None = None, who: str = "init_from"
):
    """``(trainer, learner_state, (config, seed))`` of one finished run of ``run_dir``.

    ``who`` leads the error messages (the option or command that names the run). A ``config``
    or ``seed`` outside the sweep is refused before any trainer is built.

    Raises:
        UserError: not a run directory, no learner saved yet, or the config/seed is not in it
            (naming the range).
    """
    run_dir = Path(run_dir)
    if not (run_dir / "spec.toml").is_file():
        raise UserError(f"{who}: {run_dir} is neither a model file nor a run directory")
    res = results.SweepResults(run_dir, complete=False)
    spec = parse_spec(res.spec)
    ids = sorted(int(c["config_id"]) for c in res.configs)
    if config is not None and config not in ids:
        raise UserError(f"{who}: {run_dir} has no config {config}; {_span('config', ids)}")
    if seed is not None and not 0 <= seed < spec.seeds:
        raise UserError(
            f"{who}: {run_dir} has no seed {seed}; {_span('seed', list(range(spec.seeds)))}"
        )
    groups, _ = plan(spec)
    if not any(final_learners(run_dir, g.index) for g in groups):
        raise UserError(f"{who}: {run_dir} has no learner saved yet (no chunk committed)")
    if config is None:
        rows = [r for r in res.summary if not r.get("diverged_seeds")] or res.summary
        config = int(max(rows, key=lambda r: r["level"])["config_id"]) if rows else ids[0]
    g = next((g for g in groups if config in g.config_ids), None)
    if g is None:
        raise UserError(f"{who}: {run_dir} has no config {config}")
    if seed is None:  # the best last primary metric (seed 0 of a run not finished yet)
        try:
            seed = int(np.argmax(res.metrics[config][res.index["primary_metric"]][:, -1]))
        except (OSError, KeyError, IndexError, results.UserError):  # no metrics/ yet
            seed = 0
    files = final_learners(run_dir, g.index)
    if (config, seed) not in files:
        raise UserError(f"{who}: {run_dir} has no learner of config {config} seed {seed}")
    state, runs, _ = _load_batch_learners(g, files[(config, seed)], spec)
    i = runs.index((config, seed))
    return g.trainer, jax.tree.map(lambda x: np.asarray(x)[i], state), (config, seed)


def params_bytes(source: str | Path) -> bytes:
    """The params of ``source`` (a model file or a run directory) as msgpack bytes."""
    source = Path(source)
    if source.is_file():
        return source.read_bytes()
    tr, state, _ = learner_of_run(source)
    if not hasattr(tr.learner, "params"):
        raise UserError(f"init_from: the learner of {source} exposes no params")
    return serialization.to_bytes(tr.learner.params(state))


def with_init_from(trainer: Any, source: str | Path, data: bytes | None = None) -> Any:
    """A copy of ``trainer`` whose learners start from the params of ``source``.

    ``data`` are those params already read (:func:`params_bytes`), so several trainers of one
    sweep share one read of the source.

    Raises:
        UserError: the learner cannot load params, or the saved params do not fit it.
    """
    if not hasattr(program_parts(trainer).learner, "load_params"):
        raise UserError(f"init_from: {type(trainer).__name__}'s learner cannot load params")
    new = copy.copy(trainer)
    new._init_params = params_bytes(source) if data is None else data
    try:  # fail now, before any compile, if the saved tree does not fit this learner
        hyper = as_arrays(new.default_hyper())
        jax.eval_shape(new.init_learner, jax.random.PRNGKey(0), hyper)
    except ValueError as e:
        raise UserError(
            f"init_from {source}: not a model of this learner (msgpack params as "
            f"params_to_bytes writes them): {e}"
        ) from None
    return new


def unfinished(run_dir: str | Path, groups, seeds: int) -> str | None:
    """What is not finished in ``run_dir`` (None when its sweep finished): how many runs
    have a learner and at which chunks of how many, and which configs never started."""
    run_dir = Path(run_dir)
    if (run_dir / "metrics" / "index.json").is_file():  # written only once every chunk ran
        return None
    have, short, chunks, n_chunks, missing = 0, 0, set(), set(), []
    for g in groups:
        n = int(g.trainer.n_chunks)
        n_chunks.add(n)
        started = set()
        for ckpt in sorted((run_dir / "ckpt").glob(f"g{g.index:03d}_b???.msgpack")):
            extra = checkpoint.load_extra(ckpt)
            done = int(extra["chunk"])
            budget = ckpt.with_name(f"{ckpt.stem}_budget.json")
            if budget.is_file() and results.read_json(budget).get("chunk") == done:
                done = n  # stopped at its budget: finished
            chunks.add(done)
            short += done < n
            started |= {int(c) for c, _ in extra["runs"]}
            have += len(extra["runs"])
        missing += [c for c in g.config_ids if c not in started]
    total = sum(len(g.config_ids) for g in groups) * seeds
    if have == total and not short:
        return None  # every batch at its last chunk; only the result files are not written
    at = "..".join(str(c) for c in sorted({min(chunks), max(chunks)})) if chunks else "-"
    of = "/".join(str(n) for n in sorted(n_chunks))
    why = f"{have} of {total} runs have a learner, at chunk {at} of {of}"
    if missing:
        shown = ", ".join(str(c) for c in missing[:8]) + (", ..." if len(missing) > 8 else "")
        why += f"; configs {shown} never started"
    return why


def eval_plan(
    run_dir: str | Path, overrides: Mapping[str, Any] | None = None, partial: bool = False
):
    """What :func:`evaluate_sweep` will test, checked before anything compiles: ``(spec,
    [(group, learner file)], runs)``, or None when the trainer offers no ``evaluate``.

    Every learner file is read and verified against its record here.

    Args:
        run_dir: the run directory.
        overrides: spec overrides of the test.
        partial: test the learners of a sweep that has not finished as they are (else such
            a run is refused, naming what is missing).

    Raises:
        UserError: a damaged run directory or learner file, a bad override, a run that has
            no learner saved yet, or (unless ``partial``) one that has not finished.
    """
    run_dir = Path(run_dir)
    spec = parse_spec(results.SweepResults(run_dir, complete=False).spec)
    if overrides:
        spec.overrides = {**spec.overrides, **dict(overrides)}
    groups, _ = plan(spec)
    if not callable(program_parts(groups[0].trainer).evaluate):
        return None
    batches, total = [], 0
    for g in groups:
        files = final_learners(run_dir, g.index)
        batches += [(g, p) for p in sorted(set(files.values()))]
        total += len(files)
    if not batches:
        raise UserError(f"{run_dir} has no learner saved yet (no chunk committed): nothing to test")
    for _, path in batches:
        read_learner(path)
    if (why := unfinished(run_dir, groups, spec.seeds)) is not None:
        if not partial:
            raise UserError(
                f"{run_dir}: the sweep has not finished ({why}); continue it with --resume, "
                "or pass --partial to test its learners as they are"
            )
        print(
            f"homing-jax: {run_dir}: the sweep has not finished ({why}); testing its "
            "learners as they are (--partial)",
            file=sys.stderr,
            flush=True,
        )
    return spec, batches, total


def _case_names(run_dir: str | Path) -> dict[int, str]:
    # config id -> the ``case`` label of its [[axes.cases]] entry ({} when the spec has none)
    configs = results.SweepResults(run_dir, complete=False).configs
    names = {int(c["config_id"]): c.get("overrides", {}).get("case") for c in configs}
    return {c: str(n) for c, n in names.items() if n is not None}


def evaluate_sweep(
    run_dir: str | Path,
    seed: int = 1,
    overrides: Mapping[str, Any] | None = None,
    progress: Callable[[str], None] | None = None,
    runs_per_call: int | None = None,
    planned: tuple | None = None,
    partial: bool = False,
) -> list[dict[str, Any]] | None:
    """Re-run ``trainer.evaluate(learner_state, hyper, key)`` on each run's final learner.

    Runs are tested in vmapped calls of at most :func:`~homing_jax.launch.lapack_batch.
    safe_runs_for_jaxpr` runs on CPU (the simulator's batched LAPACK calls would otherwise
    deadlock XLA's thread pool on small hosts); every call's runs are padded to that size, so
    one program serves them all.

    Args:
        run_dir: a sweep's run directory.
        seed: PRNG seed of the test episodes.
        overrides: spec overrides for the test (e.g. ``{"scene": "room10_partitions",
            "max_steps": 100}``: the trained models in a room they never saw).
        progress: called with a line after every call (``tested 12/36 runs in 41 s``).
        runs_per_call: runs per vmapped call instead of the safe size (``benchmarks/
            eval_chunks.py`` compares them; above the safe size a CPU run may hang).
        planned: what :func:`eval_plan` returned for this run directory and overrides (else
            it is called here).
        partial: test a sweep that has not finished (see :func:`eval_plan`).

    Returns:
        One row per config (``config_id``, and ``case`` where the spec has cases): metrics
        averaged over seeds, their per-seed values under
        ``per_seed`` and min/max of each under ``<name>_min`` / ``<name>_max``; None when the
        trainer offers no ``evaluate``.
    """
    planned = planned or eval_plan(run_dir, overrides, partial)
    if planned is None:
        return None
    spec, batches, total = planned
    per_config: dict[int, list[dict[str, float]]] = {}
    done, t0, programs = 0, time.perf_counter(), {}
    for g, path in batches:
        state, runs, hyper = _load_batch_learners(g, path, spec)
        base = jax.random.PRNGKey(seed)
        ekeys = np.stack(
            [np.asarray(jax.random.fold_in(base, c * spec.seeds + s)) for c, s in runs]
        )
        if g.index not in programs:
            # evaluate's Python is traced once, for one run: its jaxpr gives the safe run
            # count, and the vmapped program replays it (sim/tracing.py)
            one = jax.tree.map(lambda x: np.asarray(x)[0], (state, hyper, ekeys))
            closed, replay = traced_once(g.trainer.evaluate, *one)
            safe = None if runs_per_call else safe_runs_for_jaxpr(closed.jaxpr)
            size = min(runs_per_call or safe or len(runs), len(runs))
            programs[g.index] = (jax.jit(jax.vmap(replay)), size)
        fn, size = programs[g.index]
        for lo in range(0, len(runs), size):
            idx = np.minimum(np.arange(lo, lo + size), len(runs) - 1)  # pad with the last run
            part = jax.tree.map(lambda x, i=idx: np.asarray(x)[i], (state, hyper, ekeys))
            out = jax.device_get(fn(*part))
            for i, (c, _) in enumerate(runs[lo : lo + size]):
                row = {k: float(np.mean(v[i])) for k, v in out.items() if np.ndim(v) == 1}
                per_config.setdefault(c, []).append(row)
            done += len(runs[lo : lo + size])
            if progress is not None:
                progress(f"tested {done}/{total} runs in {time.perf_counter() - t0:.0f} s")
    rows = []
    cases = _case_names(run_dir)
    for c, rs in sorted(per_config.items()):
        row: dict[str, Any] = {"config_id": c}
        if cases:  # the label of the spec's [[axes.cases]] entry, beside its id
            row["case"] = cases.get(c, "")
        for k in rs[0]:
            vals = [r[k] for r in rs]
            row.update({k: float(np.mean(vals)), f"{k}_min": min(vals), f"{k}_max": max(vals)})
        row["per_seed"] = rs
        rows.append(row)
    return rows
