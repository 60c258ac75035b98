"""The result files of a complete sweep, written from its checkpoint records: per-group
metrics (``metrics/``), the summary table (``summary.csv`` / ``summary.json``) and the learning
curves (``curves.png``). :class:`~homing_jax.io.run_store.RunStore` calls them once a sweep is
complete; every file goes through the atomic writer.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from homing_jax.io import checkpoint
from homing_jax.io.results import SweepResults, run_id
from homing_jax.io.summary import _iterations, diverged_runs, plot_curves


def write_metrics(root: Path, groups, metric: str, group_metrics) -> None:
    """``metrics/groupNNN.npz`` (every run's metrics per chunk) and ``metrics/index.json`` of a
    complete sweep; ``group_metrics(g)`` gives a group's ``(runs, metrics, n_chunks)``."""
    index: dict[str, Any] = {"primary_metric": metric, "groups": []}
    for g in groups:
        runs, m, chunks = group_metrics(g.index)
        name = f"group{g.index:03d}.npz"
        buf = io.BytesIO()
        np.savez(buf, **m)
        checkpoint.atomic_write_bytes(root / "metrics" / name, buf.getvalue())
        div = diverged_runs(m)
        index["groups"].append(
            {
                "file": name,
                "static": g.static,
                "n_chunks": chunks,
                "iterations_per_chunk": g.trainer.iterations_per_chunk,
                "runs": [run_id(c, s) for c, s in runs],
                "diverged": [run_id(c, s) for (c, s), d in zip(runs, div, strict=True) if d],
                "metrics": {k: list(v.shape) for k, v in m.items()},
            }
        )
    doc = json.dumps(index, indent=1, default=str).encode()
    checkpoint.atomic_write_bytes(root / "metrics" / "index.json", doc)


REPLICATE_KEYS = ("data.index",)  # swept keys whose values are replicates (fixed data sets)


def write_summary(root: Path, res: SweepResults, metric: str, references=()) -> None:
    """``summary.csv``, ``summary.json`` and ``curves.png`` (``metric`` per config, seed
    means, diverged seeds left out; ``references``: the levels of ``metric`` its task or preset
    declares, ``contract.ReferenceLevel``, drawn as labelled lines) of a complete sweep."""
    rows = res.summary
    keys = list(dict.fromkeys(k for r in rows for k in r))
    text = io.StringIO(newline="")
    w = csv.DictWriter(text, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)
    checkpoint.atomic_write_bytes(root / "summary.csv", text.getvalue().encode())
    doc = json.dumps(rows, indent=1, default=str).encode()
    checkpoint.atomic_write_bytes(root / "summary.json", doc)
    # data sets are replicates, like seeds: a curve pools a setting's runs over them
    pooled = tuple(k for k in REPLICATE_KEYS if k in res.varying_keys)
    curves: dict[str, tuple[np.ndarray, list[np.ndarray]]] = {}
    for r in rows:
        m = res.metrics[r["config_id"]]
        if metric in m:
            y = m[metric].reshape(m[metric].shape[0], m[metric].shape[1], -1).mean(-1)
            x = _iterations(
                m,
                res.group_info(r["group"])["iterations_per_chunk"],
                res.group_info(r["group"])["n_chunks"],
            )
            label = res.label(r, drop=pooled)
            if label in curves and curves[label][0].shape != x.shape:  # another run length
                label = f"{label} ({len(x)} points)"
            curves.setdefault(label, (x, []))[1].append(y[~diverged_runs(m)])
    drawn = [(label, x, np.concatenate(ys)) for label, (x, ys) in curves.items()]
    runs = "runs (seeds x data sets)" if pooled else "seeds"
    plot_curves(root / "curves.png", drawn, metric, references, runs=runs)
