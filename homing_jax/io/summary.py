"""A sweep's statistics, text tables and curves: level, speed, stability per config.

The *primary metric* of these statistics is the spec's ``primary_metric``, else the trainer's
``primary_metric`` attribute, else ``eval/score``; metrics are ``name -> [seeds, T, ...]``.
"""

from __future__ import annotations

import io
import math
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table
from rich.text import Text

from homing_jax.io import checkpoint

LATE_FRACTION = 0.25  # "level" and "stability" look at the last quarter of the evaluations
SPEED_FRACTION = 0.9  # "speed": iterations until 90% of the way from the start to the level


def pad_points(parts: list[np.ndarray]) -> np.ndarray:
    """Concatenate batches' metrics ``[runs, points, ...]`` over runs; a batch with fewer
    points (stopped at its budget) repeats its last point up to the longest's length."""
    t = max(x.shape[1] for x in parts)
    pads = [[(0, 0), (0, t - x.shape[1])] + [(0, 0)] * (x.ndim - 2) for x in parts]
    return np.concatenate([np.pad(x, w, mode="edge") for x, w in zip(parts, pads, strict=True)])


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
    * ``stability_across``: std over seeds of the per-seed levels;
    * ``overall``: one number for speed, level and stability (the DSOM paper's "automated
      procedure for comparing the overall performance"), for metrics where higher is better:
      ``auc - jitter``, where ``auc`` is the mean over seeds of the run's mean over *all* its
      evaluations (a run that reaches a level sooner, or a higher one, has a larger area) and
      ``jitter`` the mean over seeds of the mean absolute change between consecutive
      evaluations (at the sweep's evaluation interval; an unstable run pays what it swings).
      Both are in the metric's units; ``auc`` and ``jitter`` are reported too.

    Diverged seeds (NaN/inf anywhere) are left out and counted; ``nonfinite`` then names the
    metrics that were not finite.
    """
    if metric not in m:
        raise KeyError(f"primary metric '{metric}' not in metrics; known: {', '.join(sorted(m))}")
    div = diverged_runs(m)
    y = m[metric].reshape(m[metric].shape[0], m[metric].shape[1], -1).mean(-1)[~div]
    row: dict[str, Any] = {"seeds": int(div.size), "diverged_seeds": int(div.sum())}
    row["diverged"] = bool(div.all())
    bad = sorted(k for k, v in m.items() if v.dtype.kind == "f" and not np.isfinite(v).all())
    if bad:  # which metrics (reward terms: reward/<term>) went NaN/inf, by name
        row["nonfinite"] = ", ".join(bad)
    if y.shape[0] == 0:
        return {
            **row,
            "level": math.nan,
            "speed": math.nan,
            "stability_within": math.nan,
            "stability_across": math.nan,
            "auc": math.nan,
            "jitter": math.nan,
            "overall": math.nan,
        }
    late = y[:, -max(1, math.ceil(y.shape[1] * LATE_FRACTION)) :]
    per_seed = late.mean(1)
    level = float(per_seed.mean())
    curve = y.mean(0)
    target = curve[0] + SPEED_FRACTION * (level - curve[0])
    reached = curve >= target if level >= curve[0] else curve <= target
    x = _iterations(m, iterations_per_chunk, n_chunks)
    speed = float(x[int(np.argmax(reached))]) if reached.any() else math.nan
    return {
        **row,
        "level": level,
        "speed": speed,
        "stability_within": float(late.std(1).mean()),
        "stability_across": float(per_seed.std()),
        **overall_measure(y),
    }


def overall_measure(y: np.ndarray) -> dict[str, float]:
    """``auc``, ``jitter`` and ``overall = auc - jitter`` of curves ``y [seeds, T]`` (see
    :func:`summarize`)."""
    y = np.asarray(y, np.float64)
    auc = float(y.mean(1).mean())
    jitter = float(np.abs(np.diff(y, axis=1)).mean(1).mean()) if y.shape[1] > 1 else 0.0
    return {"auc": auc, "jitter": jitter, "overall": auc - jitter}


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


def metric_words(metric: str) -> str:
    """An axis label in words for a metric name (``eval/success`` -> ``success rate, greedy
    test (eval/success)``); the raw name stays in brackets."""
    head, _, name = metric.rpartition("/")
    words = {
        "success": "success rate",
        "spl": "SPL (success weighted by path length)",
        "score": "score",
    }.get(name, name.replace("_", " "))
    where = {"eval": ", greedy test", "train": ", while training", "reward": " (reward term)"}
    return f"{words}{where.get(head, '')} ({metric})" if head or words != metric else metric


def curves_figure(
    curves: list[tuple[str, np.ndarray, np.ndarray]],
    metric: str,
    references: Sequence = (),
    runs: str = "seeds",
):
    """The matplotlib ``Figure`` of :func:`plot_curves` (object API, no pyplot).

    Each reference level (``contract.ReferenceLevel``: ``value``, ``label``) is a dashed
    horizontal line at its value (``gid="reference"``), its label and value in the legend.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    drawn = 0
    for i, (label, x, y) in enumerate(curves):
        if y.shape[0] == 0 or not np.isfinite(y).any():  # every seed diverged: nothing to draw
            continue
        drawn += 1
        mu, sd = y.mean(0), y.std(0)
        line = ax.plot(x, mu, lw=1.5, label=label if i < 12 else None)[0]
        # the band never leaves the values seen (a rate's band stays within [0, 1])
        lo, hi = np.clip(mu - sd, y.min(), y.max()), np.clip(mu + sd, y.min(), y.max())
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
    styles = ("--", ":", "-.")
    for j, ref in enumerate(references):
        value = float(ref.value)
        shown = f"{value:.2f}" if round(value, 2) == value else f"{value:.3g}"  # 1.00, 0.138
        label = f"{ref.label} ({shown})"
        ax.axhline(value, color="0.25", ls=styles[j % 3], lw=1.2, label=label, gid="reference")
    ax.set_xlabel("iteration")
    ax.set_ylabel(metric_words(metric))
    n = max((y.shape[0] for _, _, y in curves), default=0)
    ax.set_title(f"line: mean over {n} {runs}; band: mean +- 1 std over them", fontsize=9)
    ax.grid(alpha=0.3)
    if drawn or len(references):
        ax.legend(fontsize=7, loc="best")
    if not drawn:
        ax.text(0.5, 0.5, "no finite values to draw", ha="center", transform=ax.transAxes)
    fig.tight_layout()
    return fig


def plot_curves(
    path: Path,
    curves: list[tuple[str, np.ndarray, np.ndarray]],
    metric: str,
    references: Sequence = (),
    runs: str = "seeds",
) -> Path:
    """PNG of (label, x [T], y [runs, T]) curves: the runs' mean and +-1 std band, and the
    task's reference levels of ``metric`` (``references``: ``contract.ReferenceLevel``, see
    :func:`~homing_jax.contract.reference_levels`) as labelled dashed lines; ``runs`` names
    what the rows of ``y`` are (seeds, or seeds x data sets) in the title.

    Uses matplotlib's object API (no pyplot): it leaves the caller's backend and figures alone
    and is safe off the main thread.
    """
    fig = curves_figure(curves, metric, references, runs)
    buf = io.BytesIO()  # rendered in memory, then written atomically like every result file
    fig.savefig(buf, format="png", dpi=120)
    return checkpoint.atomic_write_bytes(path, buf.getvalue())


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


TABLE_LEGEND = (
    "level: mean over seeds of the last 25 % of the primary metric; speed: iterations until the "
    "seed-mean curve is 90 % of the way to its level; stability_within: mean over seeds of the "
    "std of those late values; stability_across: std over seeds of the per-seed levels; "
    "overall: auc (mean over all evaluations) minus jitter (mean absolute change between "
    "consecutive evaluations), seed means; diverged_seeds: seeds left out for NaN/inf."
)
