"""Sweeps: many (config x seed) training runs, one compile per static group, sharded, resumable.

The spec (TOML or dict: preset, overrides, grid/random axes, seeds) is parsed by
:mod:`homing_jax.launch.sweep_spec`, expanded and grouped by :mod:`homing_jax.launch.sweep_plan`
(their names are re-exported here). Each group
compiles ``jit(vmap(init))`` and ``jit(vmap(run_chunk), donate carry)`` once over the flattened
(config x seed) axis; the runs go in batches of at most ``max_batch`` (each padded to the same
size, a multiple of the device count, so every batch reuses the compile), sharded over a 1-D
``Mesh`` of all devices with ``NamedSharding(mesh, P("runs"))``.

Every ``checkpoint_every`` chunks (default 1) and after the last, the vmapped carry *without
its replay buffer* (learner, robots, exploration schedule) and the metrics so far are written
as one unit: the learner file, then the batch checkpoint, which records the unit's files
(names, sizes, checksums) and whose ``chunk`` commits the unit (msgpack, atomic writes; see
:mod:`homing_jax.io.run_store`), so a sweep killed at any point resumes from its last complete
chunk and repeats no recorded one, and a damaged newest unit falls back to the one before:
``run_sweep(..., resume=True)`` (``homing-jax sweep spec.toml --resume``). The replay buffer,
GBs per run at GPU scale, is written only every
``replay_checkpoint_every`` chunks (default 0: never). A resume at a chunk whose replay was
saved is bit-identical to the uninterrupted run; otherwise the replay restarts empty, learning
pauses until ``learning_starts`` transitions are stored again, and the run continues from the
saved learner and robots (statistically the same, not bit-identical).
While chunks run, their metrics reach the host on a worker thread, several short chunks at a
time (every 0.25 s at most; see ``_InFlight``), so the loop only dispatches; ``timing.json``
records each chunk step and the launcher's other phases.
A run whose metrics turn NaN/inf is flagged ``diverged``; its lane keeps computing harmlessly
(vmap lanes are independent) and the summary leaves it out.

Multi-host: start the same command on every host after ``jax.distributed.initialize()``
(``homing-jax --distributed sweep ...`` calls it; set ``JAX_COORDINATOR_ADDRESS=host0:port``,
``JAX_NUM_PROCESSES`` and ``JAX_PROCESS_ID``, or rely on SLURM/TPU auto-detection; see
docs/multihost.md). The mesh then spans ``jax.devices()`` of all hosts; inputs are built
identically on every host, metrics and checkpoints are all-gathered (one program per tree, on
the main thread, one chunk behind the dispatch, in the same order on every host) and written by
process 0 only, so ``--out`` must be storage every host sees (checked at the start, as is the
resume point of every batch). A failed collective (a process died) raises
:class:`ProcessLostError`; JAX's heartbeat (``heartbeat_timeout_seconds``) ends a process
whose peer hangs.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import signal
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from homing_jax.engine.batching import stack_inputs
from homing_jax.engine.loop import Trainer
from homing_jax.engine.trainer_types import program_parts
from homing_jax.errors import ProcessLostError, UserError
from homing_jax.io import results
from homing_jax.io.console import compiling
from homing_jax.io.progress import ProgressBar
from homing_jax.io.run_store import RunStore
from homing_jax.launch import memory, stop
from homing_jax.launch.budget import budget_spent, chunks_done, mark_budget_spent, progress_line
from homing_jax.launch.carry_store import restore_unit, save_unit
from homing_jax.launch.distributed import (
    _put,
    _same_everywhere,
    _sync,
)
from homing_jax.launch.inflight import InFlight
from homing_jax.launch.programs import _auto_batch, _programs
from homing_jax.launch.runs import evaluate_sweep, params_bytes, with_init_from
from homing_jax.launch.sweep_plan import Group, _cached, count_groups, expand, plan
from homing_jax.launch.sweep_spec import SweepSpec, parse_spec

# In-process cache: (trainer, metric, sharding, batch size, width) -> primary metric checked.
_CHECKED: dict[tuple[Any, ...], Trainer] = {}


def _batches(group: Group, seeds: int, max_batch: int | None, n_dev: int):
    runs = [(c, s) for c in group.config_ids for s in range(seeds)]
    size = min(max_batch or len(runs), len(runs))
    size = -(-size // n_dev) * n_dev  # pad up to a multiple of the device count
    return [runs[i : i + size] for i in range(0, len(runs), size)], size


def _layout(g: Group, spec: SweepSpec, n_dev: int):
    max_batch = spec.max_batch
    if max_batch == "auto":
        max_batch = _auto_batch(g.trainer, g.hypers[0], n_dev)
    return _batches(g, spec.seeds, max_batch, n_dev)


def _batch_inputs(group: Group, runs, size: int, seed: int, sharding: NamedSharding):
    padded = runs + [runs[-1]] * (size - len(runs))  # pad lanes repeat a real run, then dropped
    keys, hyper = stack_inputs(group, padded, seed)
    return _put(keys, sharding), _put(hyper, sharding)


def run_sweep(
    spec: Mapping[str, Any] | str | Path | SweepSpec,
    out: str | Path | None = None,
    *,
    resume: bool = False,
    quiet: bool = False,
    max_chunks: int | None = None,
    devices: Sequence[jax.Device] | None = None,
    yes: bool = False,
) -> results.SweepResults:
    """Run (or resume) a sweep into a run directory and return its results.

    Args:
        spec: TOML path, dict or :class:`SweepSpec`.
        out: run directory (default ``runs/<spec name>``).
        resume: continue the sweep already in ``out`` (its spec must be the same).
        quiet: no progress bars or summary table.
        max_chunks: stop after this many chunk steps (resumable later), e.g. on time-sliced
            clusters; the returned results are then partial (``complete`` is False).
        devices: devices of the mesh (default: all of ``jax.devices()``).
        yes: run however many static groups (compiles) the spec makes (else more than the
            spec's ``max_groups`` is an error), and a plan whose memory estimate exceeds the
            device's (``launch/memory.py``; else refused before any compile).

    Raises:
        KeyError, ValueError: bad spec or override, before anything is compiled.
    """
    t_start = time.perf_counter()
    quiet = quiet or jax.process_index() != 0  # multi-host: process 0 reports for all
    spec = parse_spec(spec)
    on_axes = set(spec.grid) | set(spec.random) | {k for c in spec.cases for k in c}
    if clash := sorted(set(spec.overrides) & on_axes):
        raise UserError(
            f"{', '.join(clash)}: set in [overrides] and varied on the spec's axes "
            "(the axis would win); keep one of them"
        )
    run_dir = results.check_run_dir(
        Path(out) if out else results.default_run_dir(spec.name), resume
    )
    if yes:  # lift the cap on static groups to this spec's count (recorded in spec.toml)
        spec = dataclasses.replace(spec, max_groups=max(spec.max_groups, count_groups(spec)))
    groups, records = plan(spec)
    if spec.init_from:  # every learner starts from an earlier run's model (transfer)
        data = params_bytes(spec.init_from)  # read (or planned from its run dir) once
        for g in groups:
            g.trainer = with_init_from(g.trainer, spec.init_from, data)
    trainer = groups[0].trainer
    metric = spec.primary_metric or program_parts(trainer).primary_metric or "eval/score"
    devices = list(devices) if devices is not None else jax.devices()
    sharding = NamedSharding(Mesh(np.array(devices), ("runs",)), PartitionSpec("runs"))
    layouts = [_layout(g, spec, len(devices)) for g in groups]
    memory.check_plan(groups, layouts, spec.vmap_width, sharding, devices, yes, quiet)
    for g, (_, size) in zip(groups, layouts, strict=True):
        check = functools.partial(_check_metric, g, metric, sharding, size, spec.vmap_width)
        _cached(_CHECKED, (id(g.trainer), metric, sharding, size, spec.vmap_width), check)
    store = RunStore(run_dir)
    try:  # the run directory's lock, taken in begin, is released however this ends
        with stop.graceful_stop():  # SIGTERM: stop at the next chunk boundary (launch/stop.py)
            run = _Run(store, spec, records, resume, groups, layouts, sharding, metric, quiet)
            return _run_all(run, trainer, max_chunks, t_start)
    except OSError as e:
        if e.errno not in stop.DISK_FULL:
            raise
        raise stop.disk_full(e, store.root) from None
    finally:
        store.close()


@dataclasses.dataclass
class _Run:
    """What every phase of one sweep reads: its run store, spec and plan, and how it runs."""

    store: RunStore
    spec: SweepSpec
    records: Any
    resume: bool
    groups: list
    layouts: list
    sharding: NamedSharding
    metric: str
    quiet: bool


def _run_all(run: _Run, trainer, max_chunks: int | None, t_start: float) -> results.SweepResults:
    store, spec, groups, quiet = run.store, run.spec, run.groups, run.quiet
    _begin(store, spec, run.records, run.resume)
    results.preload_plotting()  # hidden behind the compile; the summary plots at the end
    store.add_phase("setup_s", time.perf_counter() - t_start)
    budget = [max_chunks if max_chunks is not None else math.inf]
    complete = True
    for g, layout in zip(groups, run.layouts, strict=True):
        complete &= _run_group(g, layout, spec, store, run.sharding, quiet, budget)
        if not complete:
            break
    if not complete and (signum := stop.requested()) is not None:
        store.add_phase("total_s", time.perf_counter() - t_start)
        store.write_timing()
        raise stop.Terminated(
            signum,
            f"stopped by {signal.Signals(signum).name}; every finished chunk is saved in "
            f"{store.root}",
        )
    t_finish = time.perf_counter()
    if store.writer:
        res = store.finish(groups, run.metric, trainer, complete, quiet=quiet)
    _sync("finish")  # the others read the run directory once process 0 has written it
    if not store.writer:
        res = store.finish(groups, run.metric, trainer, complete, quiet=True)
    store.add_phase("finish_s", time.perf_counter() - t_finish)
    store.add_phase("total_s", time.perf_counter() - t_start)
    store.write_timing()
    return res


def _begin(store, spec: SweepSpec, records, resume: bool) -> None:
    # Multi-host: the other processes check the run directory (new, or the same spec) before
    # process 0 writes into it, and see its spec.toml and configs.json before going on.
    args = (spec.to_dict(), records, spec.seeds)
    if not store.writer:
        store.begin(*args, resume=resume)  # writes nothing
    _sync("begin")
    if store.writer:
        store.begin(*args, resume=resume)
    _sync("begun")
    if jax.process_count() > 1:
        seen = int((store.root / "spec.toml").is_file())
        _same_everywhere(
            "views of the run directory (1: spec.toml seen)",
            [seen],
            f"--out {store.root} must be storage that every host sees (process 0 writes it)",
        )


def _check_metric(
    g: Group, metric: str, sharding: NamedSharding, size: int, width: int | None
) -> Trainer:
    # Trace (no compile) the group's programs to learn the metric names before anything is
    # written. Traced through the jitted programs at the batch's exact shapes and sharding, so
    # the first real call reuses these traces (tracing a DQN chunk alone takes ~10 s on CPU).
    init, chunk = _programs(g.trainer, sharding, width)
    keys, hyper = memory.abstract_inputs(g, size, sharding)
    _, m = chunk.eval_shape(init.eval_shape(keys, hyper), hyper)
    if metric not in m:
        raise KeyError(
            f"primary metric '{metric}' is not among the metrics of {g.trainer.name}: "
            f"{', '.join(sorted(m))}; set primary_metric in the spec"
        )
    return g.trainer  # kept in the cache so that its id stays unique


def _run_group(g: Group, layout, spec: SweepSpec, store, sharding, quiet: bool, budget):
    tr = g.trainer
    batches, size = layout
    done = [chunks_done(store, g, b) for b in range(len(batches))]
    _same_everywhere(
        f"group {g.index}: chunks done per batch",
        done,
        "every host must see the same run directory (shared storage) and resume together",
    )
    bar = ProgressBar(
        len(batches) * tr.n_chunks,
        f"group {g.index} ({len(batches)}x{size} runs)",
        tr.iterations_per_chunk,
        quiet=quiet,
        initial=sum(done),
    )
    init, chunk = _programs(tr, sharding, spec.vmap_width)
    try:
        for b, runs in enumerate(batches):
            if done[b] >= tr.n_chunks:
                continue
            if stop.requested() is not None:  # SIGTERM: no new batch (its init compiles)
                return False
            t_inputs = time.perf_counter()
            keys, hyper = _batch_inputs(g, runs, size, spec.seed, sharding)
            store.add_phase("inputs_s", time.perf_counter() - t_inputs)
            t_init = time.perf_counter()
            if done[b] == 0:
                with compiling(f"group {g.index} init ({size} runs)", quiet or b > 0):
                    carry, metrics = init(keys, hyper), {}  # compiles on first use
            else:
                carry, metrics = restore_unit(store, g, b, init.eval_shape(keys, hyper), quiet)
                carry = _put(carry, sharding)
            store.add_phase("init_s", time.perf_counter() - t_init)
            flight = InFlight(g.index, b, size, len(runs), metrics, store, bar)
            try:
                for k in range(done[b], tr.n_chunks):
                    if budget[0] <= 0 or stop.requested() is not None:
                        flight.collect()  # chunks since the last checkpoint are abandoned
                        return False
                    # hand chunk k-1's metrics to the worker, then dispatch chunk k: the
                    # worker's host work overlaps the device instead of idling it
                    flight.before_dispatch()
                    t_dispatch = time.perf_counter()
                    first = k == done[b] and b == next(
                        i for i, d in enumerate(done) if d < tr.n_chunks
                    )
                    with compiling(f"group {g.index} chunk ({size} runs)", quiet or not first):
                        carry, m = chunk(carry, hyper)
                    flight.push(k, m, time.perf_counter() - t_dispatch)
                    budget[0] -= 1
                    if k + 1 == tr.n_chunks or (k + 1) % spec.checkpoint_every == 0:
                        flight.collect()  # the carry is donated to the next chunk: save it first
                        t_ckpt = time.perf_counter()
                        every = spec.replay_checkpoint_every
                        save_unit(
                            store,
                            g,
                            b,
                            k + 1,
                            carry,
                            flight.metrics,
                            runs,
                            bool(every) and (k + 1) % every == 0,
                        )
                        store.add_phase("checkpoint_s", time.perf_counter() - t_ckpt)
                        spent = budget_spent(tr, flight.metrics, len(runs))
                        progress_line(
                            g,
                            b,
                            k + 1,
                            tr.n_chunks,
                            flight.metrics,
                            len(runs),
                            quiet,
                            spent,
                            spec.primary_metric,
                        )
                        if spent and k + 1 < tr.n_chunks:  # stop_at_budget: nothing left to learn
                            mark_budget_spent(store, g, b, k + 1)
                            break
            finally:
                flight.close()
        return True
    finally:
        bar.close()


__all__ = [
    "Group",
    "ProcessLostError",
    "SweepSpec",
    "evaluate_sweep",
    "expand",
    "parse_spec",
    "plan",
    "run_sweep",
]
