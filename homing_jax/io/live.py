"""Live metrics of a running sweep as TensorBoard event files (optional: ``[tensorboard]``).

While a sweep runs, each config gets its own TensorBoard run, ``RUN_DIR/tensorboard/cNNNN``
(so the same tag of every config overlays in one chart), with one point per chunk::

    <primary>/mean, <primary>/min, <primary>/max     over the config's seeds (e.g. success_rate)
    loss/mean, loss/min, loss/max                    (when the learner reports a loss)
    epsilon/mean, epsilon/min, epsilon/max           (with an exploration schedule)
    env_steps_per_s                                  the config's seeds together, wall clock

and watch it with ``tensorboard --logdir RUN_DIR``. The x axis is the evaluation point: the chunk
index (0-based) for trainers that report one point per chunk, as the generic trainer does.
The files are written by ``tensorboardX`` (numpy + protobuf; the TensorBoard viewer is not
needed to write or to read them back: :func:`read_scalars`).

Off by default. A sweep turns it on with ``tensorboard = true`` in its spec (``spec.toml`` of
the run directory) or the environment variable ``HOMING_JAX_TENSORBOARD=1``. The launcher's
hook is :meth:`LiveMetrics.for_flight` (built per batch of runs) and :meth:`LiveMetrics.add`.
A config whose seeds are split over several batches gets a writer per batch in the same run
directory; each batch's points are over the seeds it holds.
"""

from __future__ import annotations

import json
import os
import struct
import time
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

ENV_FLAG = "HOMING_JAX_TENSORBOARD"
SUBDIR = "tensorboard"
SPREAD = ("loss", "epsilon")  # metrics written as mean/min/max beside the primary one
PRIMARY_DEFAULTS = ("eval/success", "success_rate", "eval/score")


def enabled(run_dir: str | Path) -> bool:
    """Whether the sweep in ``run_dir`` asked for live metrics (spec key or environment)."""
    if os.environ.get(ENV_FLAG, "").strip().lower() in ("1", "true", "yes", "on"):
        return True
    path = Path(run_dir) / "spec.toml"
    if not path.is_file():
        return False
    return bool(tomllib.loads(path.read_text()).get("tensorboard", False))


def _writer_cls():
    try:
        from tensorboardX import SummaryWriter
    except ImportError as e:  # pragma: no cover - depends on the install
        raise ImportError(
            "live TensorBoard metrics need tensorboardX: pip install 'homing_jax[tensorboard]'"
        ) from e
    return SummaryWriter


def config_dir(run_dir: str | Path, config_id: int) -> Path:
    """The TensorBoard run directory of one config."""
    return Path(run_dir) / SUBDIR / f"c{int(config_id):04d}"


class LiveMetrics:
    """TensorBoard writers of a set of configs (see the module docstring).

    Args:
        run_dir: the sweep's run directory.
        primary: the sweep's primary metric; None: the first of ``PRIMARY_DEFAULTS`` that the
            metrics hold (the presets' defaults).
        lanes: config id of each real lane of the batch, in lane order (for :meth:`by_config`).
        labels: per config id, a text shown in TensorBoard's text tab (e.g. its overrides).
        suffix: file-name suffix of the event files (one per batch).
    """

    def __init__(
        self,
        run_dir: str | Path,
        primary: str | None,
        lanes: Sequence[int] = (),
        labels: Mapping[int, str] | None = None,
        suffix: str = "",
    ):
        self.run_dir = Path(run_dir)
        self.primary = primary
        self.lanes = np.asarray(list(lanes), np.int64)
        self.labels = dict(labels or {})
        self.suffix = suffix
        self._writers: dict[int, Any] = {}
        self._last_t: float | None = None
        self._last_steps: dict[int, float] = {}

    @classmethod
    def for_flight(cls, flight: Any) -> LiveMetrics | None:
        """The writers of one launcher batch, or None when the sweep did not ask for them.

        ``flight`` is the launcher's in-flight record of the batch (``store`` with the run
        directory as ``root``, ``group``, ``batch``, ``size``, ``n_real``). Lanes are mapped to
        configs as the launcher lays them out: the group's configs (ascending id) times its
        seeds, cut into batches of ``size``.
        """
        import jax

        store = flight.store
        root = getattr(store, "root", None) or getattr(store, "run_dir", None)
        if root is None:  # a store without a run directory (tests drive the hand-over alone)
            return None
        run_dir = Path(root)
        if jax.process_index() != 0 or not enabled(run_dir):
            return None
        spec = tomllib.loads((run_dir / "spec.toml").read_text())
        doc = json.loads((run_dir / "configs.json").read_text())
        configs = sorted(
            (c for c in doc["configs"] if int(c.get("group", 0)) == flight.group),
            key=lambda c: int(c["config_id"]),
        )
        seeds = int(spec.get("seeds", 1))
        runs = [int(c["config_id"]) for c in configs for _ in range(seeds)]
        start = flight.batch * flight.size
        lanes = runs[start : start + flight.n_real]
        labels = {int(c["config_id"]): json.dumps(c.get("overrides", {})) for c in configs}
        primary = spec.get("primary_metric")  # None: the presets' defaults, see add()
        return cls(run_dir, primary, lanes, labels, suffix=f".g{flight.group}b{flight.batch}")

    def _writer(self, config_id: int):
        w = self._writers.get(config_id)
        if w is None:
            w = _writer_cls()(
                logdir=str(config_dir(self.run_dir, config_id)),
                filename_suffix=self.suffix,
                flush_secs=5,
            )
            if config_id in self.labels:
                w.add_text("config", self.labels[config_id], 0)
            self._writers[config_id] = w
        return w

    def by_config(self, metrics: Mapping[str, Any]) -> dict[int, dict[str, np.ndarray]]:
        """``{name: [lanes, n]}`` (padding lanes past ``len(lanes)`` are dropped) ->
        ``{config_id: {name: [seeds, n]}}``."""
        n_real = len(self.lanes)
        arrays = {k: np.asarray(v)[:n_real] for k, v in metrics.items() if np.ndim(v) == 2}
        return {
            int(c): {k: v[self.lanes == c] for k, v in arrays.items()}
            for c in dict.fromkeys(self.lanes.tolist())
        }

    def add(
        self,
        chunk_index: int,
        metrics_by_config: Mapping[int, Mapping[str, Any]],
        n_chunks: int | None = None,
    ) -> None:
        """Write the points of ``n_chunks`` consecutive chunks per config.

        A chunk may report several evaluation points (``n / n_chunks`` columns); the step of
        column ``j`` is ``chunk_index * points_per_chunk + j`` (the chunk index when a chunk
        reports one point, as the generic trainer's do).

        Args:
            chunk_index: index of the first chunk in the arrays.
            metrics_by_config: ``{config_id: {name: [seeds, n]}}`` host arrays.
            n_chunks: chunks the ``n`` columns cover (default ``n``: one point per chunk).
        """
        now = time.time()
        dt = None if self._last_t is None else now - self._last_t
        self._last_t = now
        for cid, m in metrics_by_config.items():
            if self.primary is None:
                self.primary = next((k for k in PRIMARY_DEFAULTS if k in m), PRIMARY_DEFAULTS[1])
            w = self._writer(cid)
            n = next(iter(m.values())).shape[1] if m else 0
            first = chunk_index * (n // (n_chunks or n) if n else 1)
            for name in (self.primary, *SPREAD):
                if name not in m:
                    continue
                v = np.asarray(m[name], np.float64)
                for j in range(n):
                    col = v[:, j][np.isfinite(v[:, j])]
                    if col.size == 0:
                        continue
                    step = first + j
                    w.add_scalar(f"{name}/mean", float(col.mean()), step, now)
                    w.add_scalar(f"{name}/min", float(col.min()), step, now)
                    w.add_scalar(f"{name}/max", float(col.max()), step, now)
            self._add_rate(w, cid, m, first, n, dt, now)
            w.flush()

    def _add_rate(self, w, cid: int, m, first: int, n: int, dt, now: float) -> None:
        # env steps/s of the config's seeds: the chunks' env steps over the wall time since the
        # previous add, shared evenly by its chunks (the first add has no previous time).
        if "env_steps" not in m or n == 0:
            return
        total = np.asarray(m["env_steps"], np.float64).sum(0)  # [n] cumulative, over seeds
        before = self._last_steps.get(cid)
        self._last_steps[cid] = float(total[-1])
        if dt is None or before is None or dt <= 0:
            return
        steps = np.diff(np.concatenate([[before], total]))
        for j in range(n):
            w.add_scalar("env_steps_per_s", float(steps[j] / (dt / n)), first + j, now)

    def close(self) -> None:
        """Flush and close every writer."""
        for w in self._writers.values():
            w.close()
        self._writers.clear()


# -- reading event files back (no TensorBoard needed) -----------------------------------------


def _records(path: Path) -> Iterator[bytes]:
    # TFRecord framing: uint64 length, uint32 crc of it, data, uint32 crc of the data.
    data = path.read_bytes()
    i = 0
    while i + 12 <= len(data):
        (n,) = struct.unpack_from("<Q", data, i)
        yield data[i + 12 : i + 12 + n]
        i += 12 + n + 4


def read_scalars(logdir: str | Path) -> dict[str, list[tuple[int, float]]]:
    """``{tag: [(step, value), ...]}`` of every scalar in the event files under ``logdir``
    (read with tensorboardX's protobuf classes)."""
    from tensorboardX.proto import event_pb2

    out: dict[str, list[tuple[int, float]]] = {}
    for path in sorted(Path(logdir).rglob("events.out.tfevents.*")):
        for rec in _records(path):
            ev = event_pb2.Event.FromString(rec)
            for v in ev.summary.value:
                if v.HasField("simple_value"):
                    out.setdefault(v.tag, []).append((int(ev.step), float(v.simple_value)))
    return out
