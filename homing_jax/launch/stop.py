"""A graceful stop of a sweep on SIGTERM, as on Ctrl-C.

SIGTERM is what a scheduler (SLURM, Kubernetes) or a cloud preemption sends before it kills.
While :func:`graceful_stop` is active (``run_sweep`` on the main thread), the first SIGTERM
only sets a flag: the chunk loop stops at its next chunk boundary (chunks since the last
checkpoint are abandoned; every committed one stays), the timing is written, the run
directory's lock released, and :class:`Terminated` (a ``KeyboardInterrupt``) is raised; the
command line says that ``--resume`` continues and exits with 143 (128 + SIGTERM). A second
SIGTERM stops at once, as a second Ctrl-C would (the committed units are whole either way).
"""

from __future__ import annotations

import contextlib
import errno
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

from homing_jax.errors import UserError


class Terminated(KeyboardInterrupt):
    """The sweep stopped on a signal; every committed chunk is saved (``--resume``).

    Attributes:
        signum: the signal's number.
    """

    def __init__(self, signum: int = signal.SIGTERM, message: str = ""):
        self.signum = signum
        name = signal.Signals(signum).name
        super().__init__(message or f"stopped by {name}; every finished chunk is saved")


_STOP: list[int] = []  # the signals received while active


def requested() -> int | None:
    """The signal number of a requested stop (None: none)."""
    return _STOP[0] if _STOP else None


def _handler(signum, frame) -> None:
    if _STOP:  # the second one: now
        raise Terminated(signum)
    _STOP.append(signum)
    name = signal.Signals(signum).name
    print(
        f"homing-jax: {name}: stopping after the current chunk (again: at once)",
        file=sys.stderr,
        flush=True,
    )


@contextlib.contextmanager
def graceful_stop() -> Iterator[None]:
    """Handle SIGTERM as a request to stop at the next chunk boundary (see the module
    docstring); outside the main thread, or where SIGTERM is not handled by default, nothing
    changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGTERM)
    if previous not in (signal.SIG_DFL, None):  # someone else's handler: theirs stays
        yield
        return
    _STOP.clear()
    signal.signal(signal.SIGTERM, _handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
        _STOP.clear()


DISK_FULL = {errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)}


def disk_full(e: OSError, root: Path) -> UserError:
    """The one-line error of a full disk at a write of run ``root``: resumable or not."""
    # Every write is atomic and a unit commits last: a write cut short leaves the previous
    # unit in force, so the run is resumable (or, before its spec was written, restartable).
    where = e.filename or root
    again = (
        f"every finished chunk is saved in {root}: free space, then rerun with --resume"
        if (root / "spec.toml").is_file()
        else f"nothing of the run was kept in {root}: free space, then rerun the command"
    )
    return UserError(f"{where}: {e.strerror or 'no space left on the device'}; {again}")
