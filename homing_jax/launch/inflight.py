"""The sweep launcher's metrics hand-over: chunks whose metrics are still on the device.

See :class:`InFlight`; the launcher (``launch/sweep.py``) pushes each dispatched chunk's
metrics and collects them before every checkpoint.
"""

from __future__ import annotations

import concurrent.futures
import time

import jax
import numpy as np

from homing_jax.io.live import LiveMetrics
from homing_jax.launch.distributed import _get


class InFlight:
    """Chunks whose metrics are still on the device, and the batch's host metrics.

    ``push`` stashes a dispatched chunk's metrics (still on the device); ``before_dispatch``
    (called just before the next chunk is dispatched) hands the stashed chunks to one worker
    thread, at most every ``interval_s`` seconds. The worker waits for them, copies them to
    the host, appends them to ``metrics``, advances the progress bar and records in
    ``timing.json`` per chunk its share of the period (time since the previous hand-over's
    metrics arrived, split evenly over the chunks handed over), the worker's host time in it
    (the period minus its wait for the device), the time the chunk's dispatch took
    (``dispatch_s``) and its share of the copy to the host once ready (``get_s``).
    ``collect`` hands over and waits until every pushed chunk is recorded (before every
    checkpoint, so nothing recorded is lost).

    On a GPU a dispatch may return only when the device is (nearly) done with a chunk, so
    host work between two dispatches can lie on the device's critical path, and each fetch of
    metrics costs a fixed few milliseconds there. Fetching every ``interval_s`` (several short
    chunks at once) makes that a small share of the period; chunks longer than ``interval_s``
    are still fetched one by one. Handing over just before a dispatch lets the worker's
    Python work run while the main thread waits inside that dispatch, without the GIL.
    Multi-host runs collect on the main thread (their all-gathers must keep one order on
    every host).
    """

    def __init__(
        self,
        group: int,
        batch: int,
        size: int,
        n_real: int,
        metrics,
        store,
        bar,
        interval_s: float = 0.25,
    ):
        self.group, self.batch, self.size, self.n_real = group, batch, size, n_real
        self.metrics, self.store, self.bar = metrics, store, bar
        self.interval_s = interval_s
        self.last = self.handed = time.perf_counter()
        self.pending: list[concurrent.futures.Future | list] = []
        self.stashed: list[tuple] = []
        self.pool = (
            concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="sweep-metrics")
            if jax.process_count() == 1
            else None
        )
        self.live = LiveMetrics.for_flight(self)  # None unless the sweep asked for TensorBoard

    def push(self, k: int, m: dict, dispatch_s: float = 0.0) -> None:
        if self.pool is None:
            self.collect()
            self.pending.append([(k, m, dispatch_s)])
            return
        # nothing per leaf here (no copy_to_host_async): on the main thread every call is
        # per-chunk cost, which counts on chunks of a few ms; the worker fetches when handed over
        self.stashed.append((k, m, dispatch_s))

    def before_dispatch(self, force: bool = False) -> None:
        """Hand the stashed chunks to the worker if due; drop (and check) recorded ones."""
        now = time.perf_counter()
        if self.stashed and (force or now - self.handed >= self.interval_s):
            self.pending.append(self.pool.submit(self._record, self.stashed))
            self.stashed, self.handed = [], now
        while self.pending and isinstance(self.pending[0], concurrent.futures.Future):
            if not self.pending[0].done():
                break
            self.pending.pop(0).result()  # a worker's exception is raised here

    def collect(self) -> None:
        if self.pool is not None:
            self.before_dispatch(force=True)
        pending, self.pending = self.pending, []
        for job in pending:  # in push order; a worker's exception is raised here
            job.result() if isinstance(job, concurrent.futures.Future) else self._record(job)

    def close(self) -> None:
        """Record what is pending (if it can) and stop the worker."""
        try:
            self.collect()
        finally:
            if self.pool is not None:
                self.pool.shutdown(wait=True)
            if self.live is not None:
                self.live.close()

    def _record(self, items: list[tuple[int, dict, float]]) -> None:
        t0 = time.perf_counter()
        jax.block_until_ready([m for _, m, _ in items])
        wait_s = time.perf_counter() - t0
        got = [
            {name: np.asarray(v) for name, v in g.items()} for g in _get([m for _, m, _ in items])
        ]  # one call: the copies overlap
        get_s = time.perf_counter() - t0 - wait_s
        new = {n: np.concatenate([g[n] for g in got], 1) for n in got[0]}
        env_steps = _env_steps_delta(new, self.metrics, self.n_real)
        old = self.metrics
        self.metrics = {
            n: np.concatenate([old[n], v], 1) if n in old else v for n, v in new.items()
        }
        now = time.perf_counter()
        dt, self.last = (now - self.last) / len(items), now
        host_s = max(0.0, dt - wait_s / len(items))
        for k, _, dispatch_s in items:
            self.store.timings.append(
                {
                    "group": self.group,
                    "batch": self.batch,
                    "chunk": k,
                    "runs": self.size,
                    "seconds": dt,
                    "host_s": host_s,
                    "dispatch_s": dispatch_s,
                    "get_s": get_s / len(items),
                }
            )
        self.bar.update(len(items), env_steps)
        if self.live is not None:
            self.live.add(items[0][0], self.live.by_config(new), len(items))


def _env_steps_delta(m: dict, previous: dict, n_real: int) -> float:
    # 'env_steps' is cumulative per evaluation point: the chunk's share is last minus previous.
    if "env_steps" not in m:
        return 0.0
    now = m["env_steps"][:n_real, -1].astype(np.float64)
    before = previous["env_steps"][:n_real, -1].astype(np.float64) if previous else 0.0
    return float(np.sum(now - before))
