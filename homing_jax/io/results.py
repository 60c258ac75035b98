"""The run directory of a sweep: resolved spec, configs, checkpoints, metrics, summary, curves.

Layout (``g``: static group, ``b``: batch of runs inside it, ``c``: chunk count)::

    <run_dir>/
      spec.toml                    the resolved spec (defaults filled in)
      configs.json                 {"configs": [{config_id, group, overrides, static, hyper}],
                                    "runs": [{run_id, config_id, seed}]}
      ckpt/g000_b000.msgpack       commit record of the batch's newest checkpoint unit: carry
                                   without learner and replay, metrics so far, and the name,
                                   size and CRC-32 of each file of the unit
      ckpt/g000_b000.prev.msgpack  the record of the unit before it (the fallback)
      ckpt/g000_b000_replay_c0003.msgpack  replay buffers after chunk 3 (only when saved)
      learner/g000_b000_c0003.msgpack   learner state of the batch's runs after chunk 3
      metrics/index.json           groups -> npz file, run ids, metric shapes, diverged runs
      metrics/group000.npz         metric name -> [runs, T, ...] (rows follow index "runs")
      summary.csv, summary.json    one row per config (see :func:`summarize`)
      curves.png                   primary metric: mean and +-1 std over seeds per config
      timing.json                  device, seconds per chunk and per launcher phase

Every file is written atomically (:mod:`homing_jax.io.checkpoint`); the checkpoint units and
their recovery are described in :mod:`homing_jax.io.run_store`.

A run's id is ``c<config>_s<seed>``. The *primary metric* (the "eval metric" of the summary) is
the spec's ``primary_metric``, else the trainer's ``primary_metric`` attribute, else
``eval/score``.

This module holds :class:`SweepResults` (reading a finished run directory) and re-exports the
names of :mod:`homing_jax.io.summary` and :mod:`homing_jax.io.run_store`, which were once here.
"""

from __future__ import annotations

import json
import os
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from homing_jax.errors import UserError
from homing_jax.io.summary import (  # noqa: F401  (re-exported)
    LATE_FRACTION,
    SPEED_FRACTION,
    TABLE_LEGEND,
    _iterations,
    diverged_runs,
    format_table,
    plot_curves,
    preload_plotting,
    summarize,
)


def run_id(config_id: int, seed: int) -> str:
    """The id of run (config, seed)."""
    return f"c{config_id:04d}_s{seed:02d}"


def to_toml(d: dict[str, Any]) -> str:
    """TOML text of a spec dict (``tomli-w``; read back by ``tomllib`` to the same dict).

    Raises:
        ValueError: a value TOML cannot hold (``None``, an object).
    """
    try:
        return tomli_w.dumps(d)
    except TypeError as e:
        raise ValueError(f"cannot write the spec to TOML: {e}") from None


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
    check_names(out, flag)
    if out.exists() and not out.is_dir():
        raise UserError(f"{flag}{out} is a file; expected a run directory (new, or to {res})")
    check_writable_dir(out, flag)
    has_run = (out / "spec.toml").exists()
    if resume and not has_run:
        raise UserError(f"nothing to resume in {out} (no spec.toml); drop {res} to start it")
    if not resume and has_run:
        raise UserError(f"{out} already holds a sweep; pass {res} or another {other}")
    if resume:
        check_run_folders(out, res)
    return out


RUN_FOLDERS = ("ckpt", "learner", "metrics", "tensorboard")
"""The folders of a run directory that a resume writes into (besides the directory itself)."""
RUN_FILES = (
    "spec.toml",
    "configs.json",
    "summary.csv",
    "summary.json",
    "curves.png",
    "timing.json",
    ".lock",
)
"""The files of a run directory that belong to the sweep (its own, which nothing else may
replace; the checkpoint folders' files are the sweep's as well)."""


def check_run_folders(out: Path, res: str = "--resume") -> None:
    """Raise a :class:`UserError` naming the folder of run directory ``out`` that a resume
    would write into but cannot (not writable, or a file in its place), before anything runs.
    """
    for name in RUN_FOLDERS:
        sub = out / name
        if sub.exists() and not sub.is_dir():
            raise UserError(f"{sub} is a file; a run directory keeps a folder there ({res})")
        if sub.is_dir() and not os.access(sub, os.W_OK | os.X_OK):
            raise UserError(
                f"{sub} is not writable (permission denied): {res} writes its checkpoints "
                "there; make it writable (chmod u+w) or copy the run elsewhere"
            )


def run_file_owner(path: str | Path) -> Path | None:
    """The run directory ``path`` is one of the files of (spec, configs, summaries, curves,
    timing, lock, or anything under its checkpoint folders), else None."""
    path = Path(os.path.abspath(path))
    real = Path(os.path.realpath(path))
    for p in dict.fromkeys((path, real)):
        for root in p.parents:
            if (root / "spec.toml").is_file() and any(
                (root / n).exists() for n in ("configs.json", "ckpt", "learner")
            ):
                rel = p.relative_to(root).parts
                if (len(rel) == 1 and (rel[0] in RUN_FILES or rel[0].startswith("summary."))) or (
                    len(rel) > 1 and rel[0] in RUN_FOLDERS
                ):
                    return root
                break
    return None


def check_names(out: Path, flag: str = "") -> None:
    """Raise a :class:`UserError` when a component of ``out`` is too long for a file system."""
    for part in out.parts:
        if len(os.fsencode(part)) > 255:
            raise UserError(
                f"{flag}{str(out)[:60]}...: the name {part[:40]}... is {len(part)} "
                "characters long; a file system allows at most 255"
            )


def check_writable_dir(out: Path, flag: str = "") -> None:
    """Raise a :class:`UserError` unless directory ``out`` exists writable or can be created."""
    check_names(out, flag)
    parent = out
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise UserError(f"{flag}{out}: cannot be created, {parent} is a file")
    if not os.access(parent, os.W_OK | os.X_OK):
        what = "is not writable" if parent == out else f"cannot be created in {parent}"
        raise UserError(f"{flag}{out}: {what} (permission denied)")


def check_out_file(out: str | Path, flag: str = "--out ") -> Path:
    """Check, before any work, that file ``out`` can be written: not a folder, its folder
    creatable and writable.

    Raises:
        UserError: naming ``out`` and what is wrong.
    """
    out = Path(out)
    check_names(out, flag)
    if out.is_dir():
        raise UserError(f"{flag}{out} is a folder; expected a file to write")
    if (owner := run_file_owner(out)) is not None:
        raise UserError(
            f"{flag}{out} is a file of the run in {owner}; writing it would destroy that run: "
            f"name another file (e.g. {owner / 'eval.json'})"
        )
    try:
        check_writable_dir(out.parent, flag)
    except UserError as e:  # named by the file asked for, not its folder
        raise UserError(str(e).replace(f"{flag}{out.parent}:", f"{flag}{out}:", 1)) from None
    return out


def default_run_dir(name: str) -> Path:
    """``runs/<name>`` of a spec's name; a :class:`UserError` unless the name is a plain name
    (no path separators, not ``.``/``..``, at most 100 characters), so it stays in ``runs/``."""
    bad = not name or name in (".", "..") or any(c in name for c in "/\\\0") or len(name) > 100
    if bad or not name.isprintable():
        raise UserError(
            f"spec name {name[:60]!r}: expected a plain name of at most 100 "
            "characters without '/', '\\' or '..' (it names runs/<name>)"
        )
    return Path("runs") / name


def read_toml(path: Path) -> dict[str, Any]:
    """A TOML file of a run directory; a :class:`UserError` naming it when unreadable."""
    try:
        return tomllib.loads(Path(path).read_bytes().decode("utf-8-sig"))  # a BOM is no TOML
    except FileNotFoundError:
        raise UserError(f"{path}: missing (is {Path(path).parent} a run directory?)") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        why = " ".join(str(e).split())
        raise UserError(f"{path}: unreadable or damaged TOML ({why})") from None


def read_json(path: Path) -> Any:
    """A JSON file of a run directory; a :class:`UserError` naming it when unreadable."""
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise UserError(f"{path}: missing (is {Path(path).parent} a run directory?)") from None
    except (OSError, UnicodeDecodeError, ValueError) as e:
        why = " ".join(str(e).split())
        raise UserError(f"{path}: unreadable or damaged JSON ({why})") from None


def stale_configs(path: Path, doc: str) -> str | None:
    """Why ``configs.json`` at ``path`` is not the JSON text ``doc`` (None when it is)."""
    try:
        return None if read_json(path) == json.loads(doc) else f"{path}: differs from the plan"
    except UserError as e:
        return str(e)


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
        if not self.run_dir.is_dir():
            raise UserError(f"{self.run_dir}: no such run directory")
        self.spec = read_toml(self.run_dir / "spec.toml")
        doc = read_json(self.run_dir / "configs.json")
        if not isinstance(doc, dict) or not {"configs", "runs"} <= doc.keys():
            raise UserError(f"{self.run_dir / 'configs.json'}: no configs/runs lists (damaged?)")
        self.configs, self.runs = doc["configs"], doc["runs"]
        self._metrics: dict[int, dict[str, np.ndarray]] | None = None
        self._summary: list[dict[str, Any]] | None = None

    @property
    def index(self) -> dict[str, Any]:
        """``metrics/index.json`` (a :class:`UserError` while the sweep has written none)."""
        path = self.run_dir / "metrics" / "index.json"
        if not path.is_file():
            raise UserError(f"{path}: missing (the sweep in {self.run_dir} has not finished)")
        return read_json(path)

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

    def label(self, row: dict[str, Any], drop: tuple[str, ...] = ()) -> str:
        """A short label of a config for legends: its case name and the other swept values
        (those of ``drop`` left out)."""
        keys = [k for k in self.varying_keys if k not in drop]
        if "case" in keys:  # a case's own keys (one value per case) are named by its label
            by_case: dict[str, set[str]] = {}
            for c in self.configs:
                ov = c["overrides"]
                for k in ov:
                    by_case.setdefault(k, set()).add(
                        json.dumps([ov.get("case"), ov.get(k)], default=str)
                    )
            cases = {json.dumps(c["overrides"].get("case"), default=str) for c in self.configs}
            in_case = {k for k, pairs in by_case.items() if len(pairs) <= len(cases)}
            keys = ["case"] + [k for k in keys if k not in in_case]
        parts = [
            str(row[k])
            if k == "case"
            else f"{k}={row[k]:.3g}"
            if isinstance(row[k], float)
            else f"{k}={row[k]}"
            for k in keys
            if k in row
        ]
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
                    stats = summarize(
                        self.metrics[c["config_id"]],
                        metric,
                        info["iterations_per_chunk"],
                        info["n_chunks"],
                    )
                    rows.append(
                        {
                            "config_id": c["config_id"],
                            "group": c["group"],
                            **c["overrides"],
                            **stats,
                        }
                    )
                self._summary = rows
        return self._summary

    def table(self, legend: bool = True) -> str:
        """The summary as a text table (swept keys and statistics), with a legend of the
        columns below it unless ``legend`` is False."""
        stats = [
            "level",
            "speed",
            "stability_within",
            "stability_across",
            "overall",
            "diverged_seeds",
        ]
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
