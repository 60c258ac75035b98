"""Sweeps: many (config x seed) training runs, one compile per static group, sharded, resumable.

A sweep spec (TOML, or the same structure as a dict) names a preset, overrides and axes::

    name = "dqn-lr"                # run directory name (default: the file's stem)
    preset = "dqn_homing"
    seeds = 4                      # runs per config (>= 1); seed i uses fold_in(key(seed), i)
    seed = 0
    max_batch = 256                # runs per compiled call (memory bound); "auto" or absent
    checkpoint_every = 1           # chunks between full-carry checkpoints
    primary_metric = "eval/score"  # default: trainer.primary_metric, else "eval/score"
    imports = ["my_rewards.py"]    # user code run first (registers rewards, presets); .py
                                   # paths relative to the spec file, or module names

    [overrides]                    # dotted key = value, into static or hyper
    reward = "max_distance"
    "dqn.gamma" = 0.99

    [axes.grid]                    # Cartesian product
    "dqn.lr" = [1e-4, 3e-4]
    n_envs = [32, 64]              # a static key: one compile per value

    [axes.random]                  # `count` draws, crossed with the grid
    count = 8
    "exploration.eps_end" = { uniform = [0.01, 0.1] }
    "dqn.tau" = { log_uniform = [1e-3, 1e-1] }

Every key is classified against the preset's trainer (see :mod:`homing_jax.training.presets`):
hyper leaves are traced, static keys split configs into *groups*. Each group compiles
``jit(vmap(init))`` and ``jit(vmap(run_chunk), donate carry)`` once over the flattened
(config x seed) axis; the runs go in batches of at most ``max_batch`` (each padded to the same
size, a multiple of the device count, so every batch reuses the compile), sharded over a 1-D
``Mesh`` of all devices with ``NamedSharding(mesh, P("runs"))``.

After each chunk the whole vmapped carry and the metrics so far are written to one msgpack
checkpoint (atomically), so a sweep killed at any point loses or repeats no finished chunk:
``run_sweep(..., resume=True)`` (``homing-jax sweep spec.toml --resume``) continues it.
A run whose metrics turn NaN/inf is flagged ``diverged``; its lane keeps computing harmlessly
(vmap lanes are independent) and the summary leaves it out.

Multi-host: start the same command on every host after ``jax.distributed.initialize()``
(``homing-jax --distributed sweep ...`` calls it; set ``JAX_COORDINATOR_ADDRESS=host0:port``,
``JAX_NUM_PROCESSES`` and ``JAX_PROCESS_ID``, or rely on SLURM/TPU auto-detection). The mesh then
spans ``jax.devices()`` of all hosts; inputs are built identically on every host, metrics and
checkpoints are all-gathered and written by process 0 only, so ``--out`` must be shared storage.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import time
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from homing_jax.io import checkpoint, results
from homing_jax.io.progress import ProgressBar
from homing_jax.training import presets
from homing_jax.training.loop import Trainer, as_arrays

_SPEC_KEYS = {
    "name", "preset", "seeds", "seed", "max_batch", "checkpoint_every", "primary_metric",
    "overrides", "axes", "imports",
}  # fmt: skip
_DISTS = ("uniform", "log_uniform")
# In-process caches, so that repeated sweeps (notebooks, resume, tests) do not rebuild
# trainers or recompile: (preset fn, static overrides) -> built trainer, and
# (trainer, sharding) -> jitted programs. Small and FIFO: trainers can hold big constants.
_CACHE_SIZE = 16
_TRAINERS: dict[tuple[Any, str], tuple[Trainer, dict[str, Any]]] = {}
_PROGRAMS: dict[tuple[int, Any], tuple[Trainer, Any, Any]] = {}
_CHECKED: dict[tuple[int, str], Trainer] = {}


def _cached(cache: dict, key: Any, make) -> Any:
    if key not in cache:
        if len(cache) >= _CACHE_SIZE:
            cache.pop(next(iter(cache)))
        cache[key] = make()
    return cache[key]


@dataclasses.dataclass
class SweepSpec:
    """A parsed sweep spec (see the module docstring for the TOML form)."""

    preset: str | presets.Preset
    name: str = "sweep"
    seeds: int = 1
    seed: int = 0
    max_batch: int | str | None = None
    checkpoint_every: int = 1
    primary_metric: str | None = None
    overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    grid: dict[str, list[Any]] = dataclasses.field(default_factory=dict)
    random: dict[str, tuple[str, float, float]] = dataclasses.field(default_factory=dict)
    random_count: int = 0
    imports: list[str] = dataclasses.field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The resolved spec in its TOML structure (written as ``spec.toml``)."""
        d: dict[str, Any] = {
            "name": self.name,
            "preset": self.preset if isinstance(self.preset, str) else self.preset.name,
            "seeds": self.seeds,
            "seed": self.seed,
            "checkpoint_every": self.checkpoint_every,
        }
        if self.imports:
            d["imports"] = list(self.imports)
        if self.max_batch is not None:
            d["max_batch"] = self.max_batch
        if self.primary_metric:
            d["primary_metric"] = self.primary_metric
        d["overrides"] = dict(self.overrides)
        rnd: dict[str, Any] = {k: {dist: [lo, hi]} for k, (dist, lo, hi) in self.random.items()}
        if rnd:
            rnd = {"count": self.random_count, **rnd}
        d["axes"] = {"grid": dict(self.grid), "random": rnd}
        return d


def _flatten(table: Mapping[str, Any], stop, prefix: str = "") -> dict[str, Any]:
    # TOML dotted keys (learner.lr = 1) arrive as nested tables: flatten back to "learner.lr".
    out = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and not stop(v):
            out.update(_flatten(v, stop, key + "."))
        else:
            out[key] = v
    return out


def _positive_int(d: Mapping[str, Any], key: str, default: int, minimum: int = 1) -> int:
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise ValueError(f"spec '{key}' must be an integer >= {minimum}, got {v!r}")
    return v


def _parse_random(table: Mapping[str, Any]) -> tuple[dict[str, tuple[str, float, float]], int]:
    table = dict(table)
    count = _positive_int(table, "count", 1) if table else 0
    table.pop("count", None)
    axes = {}
    for key, v in _flatten(table, lambda t: any(d in t for d in _DISTS)).items():
        if not isinstance(v, Mapping) or len(v) != 1 or next(iter(v)) not in _DISTS:
            raise ValueError(f"random axis '{key}' must be {{uniform = [lo, hi]}} or log_uniform")
        dist, rng = next(iter(v.items()))
        if len(rng) != 2 or not all(isinstance(x, int | float) for x in rng):
            raise ValueError(f"random axis '{key}': range must be [lo, hi], got {rng!r}")
        lo, hi = float(rng[0]), float(rng[1])
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"random axis '{key}': need finite lo < hi, got {rng!r}")
        if dist == "log_uniform" and lo <= 0:
            raise ValueError(f"random axis '{key}': log_uniform needs lo > 0, got {lo}")
        axes[key] = (dist, lo, hi)
    return axes, count


def parse_spec(
    spec: Mapping[str, Any] | str | Path | SweepSpec, name: str | None = None
) -> SweepSpec:
    """Parse a spec from a TOML file path, a dict of the same structure, or pass a SweepSpec.

    Raises:
        ValueError: unknown top-level keys, seeds < 1, malformed axes.
    """
    if isinstance(spec, SweepSpec):
        return spec
    base = Path.cwd()
    if isinstance(spec, str | Path):
        path = Path(spec)
        with open(path, "rb") as f:
            d = tomllib.load(f)
        name, base = name or path.stem, path.resolve().parent
    else:
        d = dict(spec)
    imports = d.get("imports", [])
    if not isinstance(imports, list) or not all(isinstance(i, str) for i in imports):
        raise ValueError(f"spec 'imports' must be a list of module names or .py paths: {imports!r}")
    # .py paths are relative to the spec file; stored absolute so resume/eval work from anywhere.
    imports = [str((base / i).resolve()) if i.endswith(".py") else i for i in imports]
    unknown = set(d) - _SPEC_KEYS
    if unknown:
        raise ValueError(f"unknown spec keys {sorted(unknown)}; known: {sorted(_SPEC_KEYS)}")
    if "preset" not in d:
        raise ValueError("spec needs a 'preset'")
    axes = dict(d.get("axes", {}))
    if set(axes) - {"grid", "random"}:
        raise ValueError(f"unknown axes kinds {sorted(set(axes) - {'grid', 'random'})}")
    grid = _flatten(axes.get("grid", {}), lambda t: False)
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise ValueError(f"grid axis '{k}' must be a non-empty list, got {v!r}")
    rnd, count = _parse_random(axes.get("random", {}))
    if set(grid) & set(rnd):
        raise ValueError(f"keys on both grid and random axes: {sorted(set(grid) & set(rnd))}")
    max_batch = d.get("max_batch")
    if max_batch is not None and max_batch != "auto":
        max_batch = _positive_int(d, "max_batch", 1)
    return SweepSpec(
        preset=d["preset"],
        name=str(d.get("name") or name or "sweep"),
        seeds=_positive_int(d, "seeds", 1),
        seed=_positive_int(d, "seed", 0, minimum=0),
        max_batch=max_batch,
        checkpoint_every=_positive_int(d, "checkpoint_every", 1),
        primary_metric=d.get("primary_metric"),
        overrides=_flatten(d.get("overrides", {}), lambda t: False),
        grid=grid,
        random=rnd,
        random_count=count,
        imports=imports,
    )


def expand(spec: SweepSpec) -> list[dict[str, Any]]:
    """All configs of a spec: overrides + (grid product x random draws), in a fixed order."""
    rng = np.random.default_rng(spec.seed)
    draws = []
    for _ in range(spec.random_count if spec.random else 1):
        draw = {}
        for key, (dist, lo, hi) in spec.random.items():
            u = rng.uniform(0.0, 1.0)
            draw[key] = (
                lo + u * (hi - lo)
                if dist == "uniform"
                else math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
            )
        draws.append(draw)
    keys = list(spec.grid)
    configs = []
    for values in itertools.product(*(spec.grid[k] for k in keys)):
        for draw in draws:
            configs.append({**spec.overrides, **dict(zip(keys, values, strict=True)), **draw})
    return configs


@dataclasses.dataclass
class Group:
    """Configs sharing one static config, hence one compiled program."""

    index: int
    static: dict[str, Any]
    trainer: Trainer
    config_ids: list[int]
    hypers: list[Any]
    preset_hyper: dict[str, Any] = dataclasses.field(default_factory=dict)


def _resolve_preset(p: str | presets.Preset | Trainer) -> presets.Preset:
    if isinstance(p, str):
        return presets.get_preset(p)
    if isinstance(p, presets.Preset):
        return p
    # A trainer object (Python API): wrap it; it has no static keys to vary.
    return presets.Preset(getattr(p, "name", "trainer"), lambda: p)


def plan(spec: SweepSpec) -> tuple[list[Group], list[dict[str, Any]]]:
    """Validate every config and group them by static overrides; nothing is compiled.

    Returns:
        ``(groups, config_records)``; a record holds the config's overrides and resolved hyper.
    """
    presets.import_user_code(spec.imports)  # user rewards/presets register themselves
    preset = _resolve_preset(spec.preset)
    base_trainer, _ = _cached(_TRAINERS, (preset.fn, json.dumps({})), preset.build)
    groups: dict[str, Group] = {}
    records = []
    for cid, overrides in enumerate(expand(spec)):
        try:
            static, hyper_ov = presets.split_overrides(overrides, preset, base_trainer)
            gkey = json.dumps(static, sort_keys=True, default=str)
            if gkey not in groups:
                for k, v in static.items():
                    presets.check_static_value(k, v)
                trainer, preset_hyper = _cached(
                    _TRAINERS, (preset.fn, gkey), lambda static=static: preset.build(**static)
                )
                groups[gkey] = Group(len(groups), static, trainer, [], [], preset_hyper)
            g = groups[gkey]
            hyper = presets.apply_hyper(g.trainer.default_hyper(), g.preset_hyper)
            hyper = presets.apply_hyper(hyper, hyper_ov)
            if callable(getattr(g.trainer, "validate", None)):
                g.trainer.validate(hyper)
        except (KeyError, ValueError) as e:
            msg = e.args[0] if e.args else str(e)
            raise type(e)(f"config {cid} {overrides}: {msg}") from e
        g.config_ids.append(cid)
        g.hypers.append(hyper)
        leaves = {k: np.asarray(v).tolist() for k, v in presets.hyper_leaves(hyper).items()}
        records.append(
            {"config_id": cid, "group": g.index, "overrides": overrides, "static": static,
             "hyper": leaves}
        )  # fmt: skip
    return list(groups.values()), records


def _auto_batch(trainer: Trainer, hyper: Any, n_devices: int) -> int | None:
    # Size batches from the carry's bytes and the device's memory limit (GPUs report one; CPU
    # does not, hence no limit). Factor 4: carry, donated copy, metrics and temporaries.
    stats = jax.devices()[0].memory_stats() or {}
    limit = stats.get("bytes_limit")
    if not limit:
        return None
    shape = jax.eval_shape(trainer.init, jax.random.PRNGKey(0), as_arrays(hyper))
    per_run = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(shape))
    return max(1, int(0.8 * limit * n_devices / (4 * max(per_run, 1))))


def _put(tree: Any, sharding: NamedSharding) -> Any:
    if jax.process_count() == 1:
        return jax.device_put(tree, sharding)
    return jax.tree.map(
        lambda x: jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx]), tree
    )


def _get(tree: Any) -> Any:
    if jax.process_count() == 1:
        return jax.device_get(tree)
    from jax.experimental import multihost_utils

    return multihost_utils.process_allgather(tree, tiled=True)


def _programs(trainer: Trainer, sharding: NamedSharding):
    # Every output leaf carries the (config x seed) axis first: one sharding covers them all.
    def make():
        init = jax.jit(jax.vmap(trainer.init), out_shardings=sharding)
        chunk = jax.jit(jax.vmap(trainer.run_chunk), donate_argnums=0, out_shardings=sharding)
        return trainer, init, chunk  # the trainer is kept alive so that its id stays unique

    _, init, chunk = _cached(_PROGRAMS, (id(trainer), sharding), make)
    return init, chunk


def _batches(group: Group, seeds: int, max_batch: int | None, n_dev: int):
    runs = [(c, s) for c in group.config_ids for s in range(seeds)]
    size = min(max_batch or len(runs), len(runs))
    size = -(-size // n_dev) * n_dev  # pad up to a multiple of the device count
    return [runs[i : i + size] for i in range(0, len(runs), size)], size


def _stack_inputs(group: Group, runs, seed: int) -> tuple[np.ndarray, Any]:
    # Host-side (keys, hyper) stacked over `runs`; seed i gets fold_in(key(seed), i) in every
    # config (common random numbers across configs, distinct keys across seeds).
    pos = {c: i for i, c in enumerate(group.config_ids)}
    hypers = [as_arrays(group.hypers[pos[c]]) for c, _ in runs]
    hyper = jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *hypers)
    base = jax.random.PRNGKey(seed)
    keys = np.stack([np.asarray(jax.random.fold_in(base, s)) for _, s in runs])
    return keys, hyper


def _batch_inputs(group: Group, runs, size: int, seed: int, sharding: NamedSharding):
    padded = runs + [runs[-1]] * (size - len(runs))  # pad lanes repeat a real run, then dropped
    keys, hyper = _stack_inputs(group, padded, seed)
    return _put(keys, sharding), _put(hyper, sharding)


def run_sweep(
    spec: Mapping[str, Any] | str | Path | SweepSpec,
    out: str | Path | None = None,
    *,
    resume: bool = False,
    quiet: bool = False,
    max_chunks: int | None = None,
    devices: Sequence[jax.Device] | None = None,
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

    Raises:
        KeyError, ValueError: bad spec or override, before anything is compiled.
    """
    spec = parse_spec(spec)
    groups, records = plan(spec)
    trainer = groups[0].trainer
    metric = spec.primary_metric or getattr(trainer, "primary_metric", None) or "eval/score"
    for g in groups:
        _cached(_CHECKED, (id(g.trainer), metric), lambda g=g: _check_metric(g, metric))
    store = results.RunStore(Path(out) if out else Path("runs") / spec.name)
    store.begin(spec.to_dict(), records, spec.seeds, resume=resume)
    devices = list(devices) if devices is not None else jax.devices()
    sharding = NamedSharding(Mesh(np.array(devices), ("runs",)), PartitionSpec("runs"))
    budget = [max_chunks if max_chunks is not None else math.inf]
    complete = True
    for g in groups:
        complete &= _run_group(g, spec, store, sharding, len(devices), quiet, budget)
        if not complete:
            break
    return store.finish(groups, metric, trainer, complete, quiet=quiet)


def _check_metric(g: Group, metric: str) -> Trainer:
    # Trace (no compile) one run's chunk to learn the metric names before anything is written.
    keys, hyper = _stack_inputs(g, [(g.config_ids[0], 0)], 0)
    carry = jax.eval_shape(jax.vmap(g.trainer.init), keys, hyper)
    _, m = jax.eval_shape(jax.vmap(g.trainer.run_chunk), carry, hyper)
    if metric not in m:
        raise KeyError(
            f"primary metric '{metric}' is not among the metrics of {g.trainer.name}: "
            f"{', '.join(sorted(m))}; set primary_metric in the spec"
        )
    return g.trainer  # kept in the cache so that its id stays unique


def _run_group(g: Group, spec: SweepSpec, store, sharding, n_dev: int, quiet: bool, budget):
    tr = g.trainer
    max_batch = spec.max_batch
    if max_batch == "auto":
        max_batch = _auto_batch(tr, g.hypers[0], n_dev)
    batches, size = _batches(g, spec.seeds, max_batch, n_dev)
    done = [store.chunks_done(g.index, b) for b in range(len(batches))]
    bar = ProgressBar(
        len(batches) * tr.n_chunks, f"group {g.index} ({len(batches)}x{size} runs)",
        tr.iterations_per_chunk, quiet=quiet, initial=sum(done),
    )  # fmt: skip
    init, chunk = _programs(tr, sharding)
    try:
        for b, runs in enumerate(batches):
            if done[b] >= tr.n_chunks:
                continue
            keys, hyper = _batch_inputs(g, runs, size, spec.seed, sharding)
            if done[b] == 0:
                carry, metrics = init(keys, hyper), {}
            else:
                template = jax.eval_shape(init, keys, hyper)
                carry_np, metrics = store.load_batch(g.index, b, template)
                carry = _put(carry_np, sharding)
            for k in range(done[b], tr.n_chunks):
                if budget[0] <= 0:
                    return False
                t0 = time.perf_counter()
                carry, metrics, env_steps = _step(chunk, carry, hyper, metrics, len(runs))
                if k + 1 == tr.n_chunks or (k + 1) % spec.checkpoint_every == 0:
                    host = _get(carry)
                    store.save_batch(g.index, b, host, metrics, k + 1, runs)
                    store.save_learner(g.index, b, k + 1, tr.learner_state(host), runs)
                budget[0] -= 1
                store.timings.append(
                    {"group": g.index, "batch": b, "chunk": k, "runs": size,
                     "seconds": time.perf_counter() - t0}
                )  # fmt: skip
                bar.update(1, env_steps)
        return True
    finally:
        bar.close()


def _step(chunk, carry, hyper, metrics: dict, n_real: int):
    # One compiled chunk; metrics come to the host (this also waits for the device).
    carry, m = chunk(carry, hyper)
    m = {name: np.asarray(v) for name, v in _get(m).items()}
    env_steps = _env_steps_delta(m, metrics, n_real)
    metrics = {n: np.concatenate([metrics[n], v], 1) if n in metrics else v for n, v in m.items()}
    return carry, metrics, env_steps


def _env_steps_delta(m: dict, previous: dict, n_real: int) -> float:
    # 'env_steps' is cumulative per evaluation point: the chunk's share is last minus previous.
    if "env_steps" not in m:
        return 0.0
    now = m["env_steps"][:n_real, -1].astype(np.float64)
    before = previous["env_steps"][:n_real, -1].astype(np.float64) if previous else 0.0
    return float(np.sum(now - before))


def evaluate_sweep(run_dir: str | Path, seed: int = 1) -> list[dict[str, Any]] | None:
    """Re-run ``trainer.evaluate(learner_state, hyper, key)`` on each run's last checkpoint.

    Returns:
        One row per config (metrics averaged over seeds), or None when the trainer offers no
        ``evaluate``.
    """
    run_dir = Path(run_dir)
    spec = parse_spec(results.SweepResults(run_dir, complete=False).spec)
    groups, _ = plan(spec)
    if not callable(getattr(groups[0].trainer, "evaluate", None)):
        return None
    per_config: dict[int, list[dict[str, float]]] = {}
    for g in groups:
        tr = g.trainer
        state_shape = jax.vmap(lambda k, h, tr=tr: tr.learner_state(tr.init(k, h)))
        latest = {}  # batch -> newest learner checkpoint (names sort by chunk)
        for path in sorted((run_dir / "learner").glob(f"g{g.index:03d}_b*_c*.msgpack")):
            latest[path.name.split("_c")[0]] = path
        for path in latest.values():
            runs = [tuple(r) for r in checkpoint.load_extra(path)["runs"]]
            keys, hyper = _stack_inputs(g, runs, spec.seed)
            state, _ = checkpoint.load_tree(path, jax.eval_shape(state_shape, keys, hyper))
            base = jax.random.PRNGKey(seed)
            ekeys = np.stack([np.asarray(jax.random.fold_in(base, c * spec.seeds + s))
                              for c, s in runs])  # fmt: skip
            out = jax.device_get(jax.jit(jax.vmap(tr.evaluate))(state, hyper, ekeys))
            for i, (c, _) in enumerate(runs):
                row = {k: float(np.mean(v[i])) for k, v in out.items()}
                per_config.setdefault(c, []).append(row)
    return [
        {"config_id": c, **{k: float(np.mean([r[k] for r in rs])) for k in rs[0]}}
        for c, rs in sorted(per_config.items())
    ]


__all__ = ["Group", "SweepSpec", "evaluate_sweep", "expand", "parse_spec", "plan", "run_sweep"]
