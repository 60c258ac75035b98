"""One process of a multi-process sweep, for tests/test_multihost.py (not collected by pytest).

Usage: ``python multihost_worker.py SPEC_TOML OUT [--resume] [--die-after-chunk K]
[--heartbeat-s S]``. The coordinator, process count and id come from
``JAX_COORDINATOR_ADDRESS``, ``JAX_NUM_PROCESSES`` and ``JAX_PROCESS_ID`` (as on a cluster);
``XLA_FLAGS`` gives each process its fake CPU devices. The sweep goes through the CLI's
``--distributed`` path. ``--die-after-chunk K`` makes this process send itself ``--signal``
right after the checkpoint of chunk ``K``: SIGKILL (no clean-up, as a crashed host) or SIGSTOP
(alive but silent, as a hung or unreachable host).
"""

from __future__ import annotations

import argparse
import atexit
import functools
import json
import os
import signal
import sys
from pathlib import Path


def _audit_writes(root: Path, report: Path) -> None:
    # Every file this process opens for writing, renames, removes or creates under `root`
    # (Python's audit events cover open(), os.open, numpy's and msgpack's writers alike),
    # written to `report` at exit.
    seen: list[str] = []
    write_flags = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC

    def under(path) -> bool:
        try:
            return Path(os.fsdecode(path)).resolve().is_relative_to(root)
        except (TypeError, ValueError, OSError):
            return False

    def hook(event: str, args: tuple) -> None:
        if event == "open" and isinstance(args[0], (str, bytes, os.PathLike)):
            mode, flags = args[1] or "", args[2] or 0
            if (any(c in mode for c in "wax+") or flags & write_flags) and under(args[0]):
                seen.append(f"open {args[0]} {mode or flags}")
        elif event in ("os.rename", "os.remove", "os.mkdir", "os.rmdir", "os.truncate"):
            if any(under(x) for x in args[:2] if isinstance(x, (str, bytes, os.PathLike))):
                seen.append(f"{event} {args[0]}")

    sys.addaudithook(hook)
    atexit.register(lambda: report.write_text(json.dumps({"writes": seen})))


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("spec")
    p.add_argument("out")
    p.add_argument("--resume", action="store_true")
    p.add_argument("--die-after-chunk", type=int, default=None)
    p.add_argument("--signal", default="SIGKILL", help="SIGKILL: a crash; SIGSTOP: a hang")
    p.add_argument("--heartbeat-s", type=int, default=None)
    p.add_argument("--gather-bytes", type=int, default=None, help="launcher's gather piece")
    p.add_argument("--audit", default=None, help="JSON file: this process's writes into OUT")
    a = p.parse_args()
    if a.audit:
        _audit_writes(Path(a.out).resolve(), Path(a.audit))

    import jax

    if a.heartbeat_s is not None:  # the test's short heartbeat (the CLI keeps JAX's default)
        jax.distributed.initialize = functools.partial(
            jax.distributed.initialize, heartbeat_timeout_seconds=a.heartbeat_s
        )
    from homing_jax import cli
    from homing_jax.launch import sweep

    if a.gather_bytes is not None:  # many small gather programs instead of one
        sweep._GATHER_BYTES = a.gather_bytes
    if a.die_after_chunk is not None:
        save = sweep.save_unit  # the launcher's checkpoint unit (launch/carry_store.py)

        def checkpoint_then_die(store, g, b, chunk, *args, **kw):
            save(store, g, b, chunk, *args, **kw)
            if chunk == a.die_after_chunk:
                print(f"process {jax.process_index()}: {a.signal} after chunk {chunk}", flush=True)
                os.kill(os.getpid(), getattr(signal, a.signal))

        sweep.save_unit = checkpoint_then_die
    argv = ["--distributed", "--platform", "cpu", "sweep", a.spec, "--out", a.out, "--quiet"]
    return cli.main(argv + (["--resume"] if a.resume else []))


if __name__ == "__main__":
    sys.exit(main())
