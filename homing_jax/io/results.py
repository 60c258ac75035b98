"""The run directory of a sweep: resolved spec, configs, checkpoints, metrics, summary, curves.

Layout (``g``: static group, ``b``: batch of runs inside it, ``c``: chunk count)::

    <run_dir>/
      spec.toml                    the resolved spec (defaults filled in)
      configs.json                 {"configs": [{config_id, group, overrides, static, hyper}],
                                    "runs": [{run_id, config_id, seed}]}
      ckpt/g000_b000.msgpack       full vmapped carry + metrics so far (resume point)
      learner/g000_b000_c0003.msgpack   learner state of the batch's runs after chunk 3
      metrics/index.json           groups -> npz file, run ids, metric shapes, diverged runs
      metrics/group000.npz         metric name -> [runs, T, ...] (rows follow index "runs")
      summary.csv, summary.json    one row per config (see :func:`summarize`)
      curves.png                   primary metric: mean and +-1 std over seeds per config

A run's id is ``c<config>_s<seed>``. The *primary metric* (the "eval metric" of the summary) is
the spec's ``primary_metric``, else the trainer's ``primary_metric`` attribute, else
``eval/score``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import threading
import tomllib
from pathlib import Path
from typing import Any

import jax
import numpy as np
import tomli_w
from rich.console import Console
from rich.table import Table
from rich.text import Text

from homing_jax.errors import UserError
from homing_jax.io import checkpoint

LATE_FRACTION = 0.25  # "level" and "stability" look at the last quarter of the evaluations
SPEED_FRACTION = 0.9  # "speed": iterations until 90% of the way from the start to the level


def run_id(config_id: int, seed: int) -> str:
    """The id of run (config, seed)."""
    return f"c{config_id:04d}_s{seed:02d}"


# ----------------------------------------------------------------------------- TOML output


def to_toml(d: dict[str, Any]) -> str:
    """TOML text of a spec dict (``tomli-w``; read back by ``tomllib`` to the same dict).

    Raises:
        ValueError: a value TOML cannot hold (``None``, an object).
    """
    try:
        return tomli_w.dumps(d)
    except TypeError as e:
        raise ValueError(f"cannot write the spec to TOML: {e}") from None


# ----------------------------------------------------------------------------- summary


def _iterations(m: dict[str, np.ndarray], iterations_per_chunk: int, n_chunks: int) -> np.ndarray:
    t = next(iter(m.values())).shape[1]
    if "iteration" in m:
        return np.asarray(m["iteration"][0], dtype=np.float64).reshape(t, -1)[:, 0]
    return (np.arange(t) + 1) * iterations_per_chunk * n_chunks / t


def diverged_runs(m: dict[str, np.ndarray]) -> np.ndarray:
    """Boolean ``[runs]``: any metric of the run is NaN or infinite."""
    bad = [
        ~np.isfinite(v.reshape(v.shape[0], -1)).all(1) for v in m.values() if v.dtype.kind == "f"
    ]
    n = next(iter(m.values())).shape[0]
    return np.any(bad, axis=0) if bad else np.zeros(n, bool)


def summarize(
    m: dict[str, np.ndarray], metric: str, iterations_per_chunk: int, n_chunks: int
) -> dict[str, Any]:
    """Level, speed and stability of one config from its metrics ``name -> [seeds, T, ...]``.

    * ``level``: mean over seeds of the mean of the last 25% of the primary metric;
    * ``speed``: iterations until the seed-mean curve first gets 90% of the way from its first
      value to ``level`` (works for rising and falling metrics);
    * ``stability_within``: mean over seeds of the std of the late evaluations;
    * ``stability_across``: std over seeds of the per-seed levels.

    Diverged seeds (NaN/inf anywhere) are left out and counted.
    """
    if metric not in m:
        raise KeyError(f"primary metric '{metric}' not in metrics; known: {', '.join(sorted(m))}")
    div = diverged_runs(m)
    y = m[metric].reshape(m[metric].shape[0], m[metric].shape[1], -1).mean(-1)[~div]
    row: dict[str, Any] = {"seeds": int(div.size), "diverged_seeds": int(div.sum())}
    row["diverged"] = bool(div.all())
    if y.shape[0] == 0:
        return {**row, "level": math.nan, "speed": math.nan, "stability_within": math.nan,
                "stability_across": math.nan}  # fmt: skip
    late = y[:, -max(1, math.ceil(y.shape[1] * LATE_FRACTION)) :]
    per_seed = late.mean(1)
    level = float(per_seed.mean())
    curve = y.mean(0)
    target = curve[0] + SPEED_FRACTION * (level - curve[0])
    reached = curve >= target if level >= curve[0] else curve <= target
    x = _iterations(m, iterations_per_chunk, n_chunks)
    speed = float(x[int(np.argmax(reached))]) if reached.any() else math.nan
    return {**row, "level": level, "speed": speed,
            "stability_within": float(late.std(1).mean()),
            "stability_across": float(per_seed.std())}  # fmt: skip


def format_table(rows: list[dict[str, Any]], keys: list[str]) -> str:
    """A plain-text table of ``rows`` restricted to ``keys`` (``rich``; no colour codes, so it
    reads the same in a terminal, a log file or a test)."""
    table = Table(box=None, pad_edge=False, header_style=None)
    for k in keys:
        table.add_column(Text(k), justify="right", no_wrap=True)
    for r in rows:  # Text cells: a value like "[a, b]" is not read as rich markup
        v = [r.get(k, "") for k in keys]
        table.add_row(*(Text(f"{x:.4g}" if isinstance(x, float) else str(x)) for x in v))
    out = io.StringIO()
    Console(file=out, width=10_000, no_color=True, highlight=False).print(table)
    return "\n".join(line.rstrip() for line in out.getvalue().splitlines())


def plot_curves(path: Path, curves: list[tuple[str, np.ndarray, np.ndarray]], metric: str) -> Path:
    """PNG of (label, x [T], y [seeds, T]) curves: seed mean and +-1 std band.

    Uses matplotlib's object API (no pyplot): it leaves the caller's backend and figures alone
    and is safe off the main thread.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    for i, (label, x, y) in enumerate(curves):
        if y.shape[0] == 0:
            continue
        mu, sd = y.mean(0), y.std(0)
        line = ax.plot(x, mu, lw=1.5, label=label if i < 12 else None)[0]
        # the band never leaves the values seen (a rate's band stays within [0, 1])
        lo, hi = np.clip(mu - sd, y.min(), y.max()), np.clip(mu + sd, y.min(), y.max())
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel("iteration")
    ax.set_ylabel(metric)
    n_seeds = max((y.shape[0] for _, _, y in curves), default=0)
    ax.set_title(f"line: mean over {n_seeds} seeds; band: mean +- 1 std over seeds", fontsize=9)
    ax.grid(alpha=0.3)
    if curves:
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def preload_plotting() -> threading.Thread:
    """Import matplotlib (and build its font cache on a fresh machine) in a daemon thread.

    A sweep starts this before compiling, which releases the GIL, so the import is hidden
    behind the compile instead of adding seconds to the end of the sweep.
    """

    def load():
        try:
            import matplotlib.backends.backend_agg  # noqa: F401
            import matplotlib.figure  # noqa: F401
            import matplotlib.font_manager  # noqa: F401
        except Exception:  # plotting reports its own error later, where it is used
            pass

    thread = threading.Thread(target=load, name="preload-matplotlib", daemon=True)
    thread.start()
    return thread


# ----------------------------------------------------------------------------- the store


def check_run_dir(out: str | Path, resume: bool, cli: bool = False) -> Path:
    """Check a run directory before anything is planned, traced or written.

    Args:
        out: the run directory.
        resume: the caller asks to continue the run in ``out``.
        cli: word the messages with the command line's flags (else the API's arguments).

    Raises:
        UserError: ``out`` is a file; ``resume`` without a run in ``out``; a run already in
            ``out`` without ``resume``.
    """
    out = Path(out)
    flag, res, other = ("--out ", "--resume", "--out") if cli else ("", "resume=True", "out")
    if out.exists() and not out.is_dir():
        raise UserError(f"{flag}{out} is a file; expected a run directory (new, or to {res})")
    has_run = (out / "spec.toml").exists()
    if resume and not has_run:
        raise UserError(f"nothing to resume in {out} (no spec.toml); drop {res} to start it")
    if not resume and has_run:
        raise UserError(f"{out} already holds a sweep; pass {res} or another {other}")
    return out


TABLE_LEGEND = (
    "level: mean over seeds of the last 25 % of the primary metric; speed: iterations until the "
    "seed-mean curve is 90 % of the way to its level; stability_within: mean over seeds of the "
    "std of those late values; stability_across: std over seeds of the per-seed levels; "
    "diverged_seeds: seeds left out for NaN/inf."
)


class RunStore:
    """Reads and writes one sweep's run directory (only process 0 writes on multi-host)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.writer = jax.process_index() == 0
        self.timings: list[dict[str, Any]] = []  # seconds per chunk step (this process)
        self.phases: dict[str, float] = {}  # seconds in the launcher's other phases (summed)

    def _ckpt(self, g: int, b: int) -> Path:
        return self.root / "ckpt" / f"g{g:03d}_b{b:03d}.msgpack"

    def begin(self, spec: dict[str, Any], records: list[dict], seeds: int, resume: bool) -> None:
        """Create the directory (or check it matches ``spec`` when resuming)."""
        text = to_toml(spec)
        spec_path = self.root / "spec.toml"
        if resume:
            if not spec_path.exists():
                raise ValueError(f"nothing to resume in {self.root} (no spec.toml)")
            if tomllib.loads(spec_path.read_text()) != tomllib.loads(text):
                raise ValueError(f"spec differs from the one in {spec_path}; use another --out")
            return
        if spec_path.exists():
            raise ValueError(f"{self.root} already holds a sweep; pass --resume or another --out")
        if not self.writer:
            return
        runs = [{"run_id": run_id(r["config_id"], s), "config_id": r["config_id"], "seed": s}
                for r in records for s in range(seeds)]  # fmt: skip
        doc = json.dumps({"configs": records, "runs": runs}, indent=1, default=str)
        checkpoint.atomic_write_bytes(self.root / "configs.json", doc.encode())
        checkpoint.atomic_write_bytes(spec_path, text.encode())

    def chunks_done(self, g: int, b: int) -> int:
        """Chunks completed by batch ``b`` of group ``g`` according to its checkpoint."""
        path = self._ckpt(g, b)
        return int(checkpoint.load_extra(path)["chunk"]) if path.exists() else 0

    def save_batch(self, g: int, b: int, carry: Any, metrics: dict, chunk: int, runs) -> None:
        """Checkpoint a batch: full carry and metrics so far in one atomic file."""
        if self.writer:
            extra = {"chunk": chunk, "runs": [list(r) for r in runs], "metrics": metrics}
            checkpoint.save_tree(self._ckpt(g, b), carry, extra)

    def load_batch(self, g: int, b: int, template: Any) -> tuple[Any, dict[str, np.ndarray]]:
        """The carry and metrics of a batch checkpoint."""
        carry, extra = checkpoint.load_tree(self._ckpt(g, b), template)
        return carry, {k: np.asarray(v) for k, v in extra["metrics"].items()}

    def _bulk(self, g: int, b: int) -> Path:
        return self.root / "ckpt" / f"g{g:03d}_b{b:03d}_replay.msgpack"

    def save_bulk(self, g: int, b: int, bulk: Any, chunk: int) -> None:
        """The replay buffers of a batch after ``chunk`` chunks (one atomic file)."""
        if self.writer:
            checkpoint.save_tree(self._bulk(g, b), bulk, {"chunk": chunk})

    def load_bulk(self, g: int, b: int, template: Any, chunk: int) -> Any | None:
        """The replay buffers saved at exactly ``chunk``, or None."""
        path = self._bulk(g, b)
        if not path.exists() or int(checkpoint.load_extra(path)["chunk"]) != chunk:
            return None
        return checkpoint.load_tree(path, template)[0]

    def save_learner(self, g: int, b: int, chunk: int, state: Any, runs) -> None:
        """Learner state of the batch's real (unpadded) runs after ``chunk`` chunks."""
        if self.writer:
            state = jax.tree.map(lambda x: x[: len(runs)], state)
            path = self._learner_file(g, b, chunk)
            checkpoint.save_tree(path, state, {"chunk": chunk, "runs": [list(r) for r in runs]})

    def _learner_file(self, g: int, b: int, chunk: int) -> Path:
        return self.root / "learner" / f"g{g:03d}_b{b:03d}_c{chunk:04d}.msgpack"

    def load_learner(self, g: int, b: int, chunk: int, template: Any) -> Any:
        """The learner states saved after ``chunk``, padded back to the template's lanes (pad
        lanes repeat the batch's last real run, as its inputs do)."""
        path = self._learner_file(g, b, chunk)
        n_real = len(checkpoint.load_extra(path)["runs"])
        sliced = jax.tree.map(
            lambda t: jax.ShapeDtypeStruct((n_real, *t.shape[1:]), t.dtype), template
        )
        state, _ = checkpoint.load_tree(path, sliced)

        def pad(x, t):
            x = np.asarray(x)
            extra = t.shape[0] - x.shape[0]
            return np.concatenate([x, np.repeat(x[-1:], extra, axis=0)]) if extra else x

        return jax.tree.map(pad, state, template)

    def prune_learners(self, g: int, b: int, keep: int) -> None:
        """Delete batch ``b``'s learner files other than chunk ``keep``'s."""
        if not self.writer:
            return
        for path in (self.root / "learner").glob(f"g{g:03d}_b{b:03d}_c*.msgpack"):
            if path != self._learner_file(g, b, keep):
                path.unlink(missing_ok=True)

    def _group_metrics(self, g: int) -> tuple[list[list[int]], dict[str, np.ndarray]]:
        runs, parts = [], []
        for path in sorted((self.root / "ckpt").glob(f"g{g:03d}_b???.msgpack")):
            extra = checkpoint.load_extra(path)
            n = len(extra["runs"])
            runs += [list(r) for r in extra["runs"]]
            parts.append({k: np.asarray(v)[:n] for k, v in extra["metrics"].items()})
        return runs, {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def add_phase(self, name: str, seconds: float) -> None:
        """Add ``seconds`` to phase ``name`` of ``timing.json`` (setup, inputs, checkpoint...)."""
        self.phases[name] = self.phases.get(name, 0.0) + seconds

    def write_timing(self) -> None:
        """``timing.json``: the device, seconds per chunk step and per launcher phase."""
        if self.writer and self.timings:
            doc = {"device": str(jax.devices()[0]), "phases": self.phases, "chunks": self.timings}
            checkpoint.atomic_write_bytes(
                self.root / "timing.json", json.dumps(doc, indent=1).encode()
            )

    def finish(self, groups, metric: str, trainer, complete: bool, quiet: bool = False):
        """Write metrics, summary and curves of a complete sweep; return its results.

        ``timing.json`` is the caller's to write (:meth:`write_timing`), once its phases are in.
        """
        if not complete:
            if not quiet:
                print(f"stopped early; continue with --resume (run dir {self.root})")
            return SweepResults(self.root, complete=False)
        if self.writer:
            self._write_metrics(groups, metric)
            res = SweepResults(self.root)
            self._write_summary(res, metric, trainer)
        res = SweepResults(self.root)
        if not quiet:
            print(res.table())
        return res

    def _write_metrics(self, groups, metric: str) -> None:
        index: dict[str, Any] = {"primary_metric": metric, "groups": []}
        (self.root / "metrics").mkdir(exist_ok=True)
        for g in groups:
            runs, m = self._group_metrics(g.index)
            name = f"group{g.index:03d}.npz"
            tmp = self.root / "metrics" / f".{name}.tmp.npz"
            np.savez(tmp, **m)
            tmp.replace(self.root / "metrics" / name)
            div = diverged_runs(m)
            index["groups"].append({
                "file": name, "static": g.static, "n_chunks": g.trainer.n_chunks,
                "iterations_per_chunk": g.trainer.iterations_per_chunk,
                "runs": [run_id(c, s) for c, s in runs],
                "diverged": [run_id(c, s) for (c, s), d in zip(runs, div, strict=True) if d],
                "metrics": {k: list(v.shape) for k, v in m.items()},
            })  # fmt: skip
        doc = json.dumps(index, indent=1, default=str).encode()
        checkpoint.atomic_write_bytes(self.root / "metrics" / "index.json", doc)

    def _write_summary(self, res: SweepResults, metric: str, trainer) -> None:
        rows = res.summary
        keys = list(dict.fromkeys(k for r in rows for k in r))
        with open(self.root / "summary.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
        doc = json.dumps(rows, indent=1, default=str).encode()
        checkpoint.atomic_write_bytes(self.root / "summary.json", doc)
        curves = []
        for r in rows:
            m = res.metrics[r["config_id"]]
            if metric in m:
                y = m[metric].reshape(m[metric].shape[0], m[metric].shape[1], -1).mean(-1)
                x = _iterations(m, res.group_info(r["group"])["iterations_per_chunk"],
                                res.group_info(r["group"])["n_chunks"])  # fmt: skip
                curves.append((res.label(r), x, y[~diverged_runs(m)]))
        plot_curves(self.root / "curves.png", curves, metric)


class SweepResults:
    """A sweep's results, read from its run directory.

    Attributes:
        run_dir: the directory.
        complete: every chunk of every run finished (else only configs/spec are available).
        spec: the resolved spec (dict).
        configs: one record per config (``config_id``, ``group``, ``overrides``, ``hyper``).
        runs: one record per run (``run_id``, ``config_id``, ``seed``).
    """

    def __init__(self, run_dir: str | Path, complete: bool = True):
        self.run_dir = Path(run_dir)
        self.complete = complete
        self.spec = tomllib.loads((self.run_dir / "spec.toml").read_text())
        doc = json.loads((self.run_dir / "configs.json").read_text())
        self.configs, self.runs = doc["configs"], doc["runs"]
        self._metrics: dict[int, dict[str, np.ndarray]] | None = None
        self._summary: list[dict[str, Any]] | None = None

    @property
    def index(self) -> dict[str, Any]:
        """``metrics/index.json``."""
        return json.loads((self.run_dir / "metrics" / "index.json").read_text())

    def group_info(self, g: int) -> dict[str, Any]:
        """The index entry of static group ``g``."""
        return self.index["groups"][g]

    @property
    def metrics(self) -> dict[int, dict[str, np.ndarray]]:
        """``{config_id: {metric name: array [seeds, T, ...]}}`` (seeds in order)."""
        if self._metrics is None:
            by_run: dict[str, dict[str, np.ndarray]] = {}
            for g in self.index["groups"]:
                with np.load(self.run_dir / "metrics" / g["file"]) as z:
                    data = {k: z[k] for k in z.files}
                for i, rid in enumerate(g["runs"]):
                    by_run[rid] = {k: v[i] for k, v in data.items()}
            out: dict[int, dict[str, list]] = {}
            for r in sorted(self.runs, key=lambda r: (r["config_id"], r["seed"])):
                for k, v in by_run[r["run_id"]].items():
                    out.setdefault(r["config_id"], {}).setdefault(k, []).append(v)
            self._metrics = {c: {k: np.stack(v) for k, v in m.items()} for c, m in out.items()}
        return self._metrics

    @property
    def varying_keys(self) -> list[str]:
        """Override keys whose value differs between configs (the swept axes)."""
        keys = list(dict.fromkeys(k for c in self.configs for k in c["overrides"]))
        vals = lambda k: {json.dumps(c["overrides"].get(k), default=str) for c in self.configs}
        return [k for k in keys if len(vals(k)) > 1]

    def label(self, row: dict[str, Any]) -> str:
        """A short label of a config for legends: its case name and other swept values."""
        keys = self.varying_keys
        if "case" in keys:  # a case's keys are named by its label
            in_case = {k for c in self.configs if "case" in c["overrides"] for k in c["overrides"]}
            keys = ["case"] + [k for k in keys if k not in in_case]
        parts = [str(row[k]) if k == "case" else
                 f"{k}={row[k]:.3g}" if isinstance(row[k], float) else f"{k}={row[k]}"
                 for k in keys if k in row]  # fmt: skip
        return ", ".join(parts) or f"config {row['config_id']}"

    @property
    def summary(self) -> list[dict[str, Any]]:
        """One dict per config: its overrides, level, speed, stability and divergence."""
        if self._summary is None:
            path = self.run_dir / "summary.json"
            if path.exists():
                self._summary = json.loads(path.read_text())
            elif not self.complete:
                self._summary = []
            else:
                metric = self.index["primary_metric"]
                rows = []
                for c in self.configs:
                    info = self.group_info(c["group"])
                    stats = summarize(self.metrics[c["config_id"]], metric,
                                      info["iterations_per_chunk"], info["n_chunks"])  # fmt: skip
                    rows.append({"config_id": c["config_id"], "group": c["group"],
                                 **c["overrides"], **stats})  # fmt: skip
                self._summary = rows
        return self._summary

    def table(self, legend: bool = True) -> str:
        """The summary as a text table (swept keys and statistics), with a legend of the
        columns below it unless ``legend`` is False."""
        stats = ["level", "speed", "stability_within", "stability_across", "diverged_seeds"]
        text = format_table(self.summary, ["config_id", *self.varying_keys, *stats])
        return text + ("\n" + TABLE_LEGEND if legend else "")

    def to_dataframe(self):
        """The summary as a ``pandas.DataFrame`` (needs pandas, an optional dependency)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("to_dataframe needs pandas: pip install pandas") from None
        return pd.DataFrame(self.summary)

    def learner_checkpoints(self) -> list[Path]:
        """Paths of the saved learner states, oldest first within each batch."""
        return sorted((self.run_dir / "learner").glob("*.msgpack"))

    def __repr__(self) -> str:
        state = "complete" if self.complete else "partial"
        return f"SweepResults({str(self.run_dir)!r}, {len(self.configs)} configs, {state})"
