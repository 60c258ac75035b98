"""The exclusive lock of a run directory: one writer at a time.

A writer (``sweep``, ``train``, ``--resume``, an ``eval`` that writes into the run) holds
``RUN/.lock`` with ``flock`` from before it checks what the directory holds until it exits, so
two launches on one ``--out`` cannot both pass the check and write (the check and the writes
happen under the lock). The file holds the holder's pid and command, which the refusal names.
The operating system releases an ``flock`` when its process dies, however it dies, so a lock
left by a killed process is no lock: the next writer takes it over and says so (the pid in
the file is no live process). On release the file is deleted.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from homing_jax.errors import UserError

LOCK_NAME = ".lock"

try:
    import fcntl
except ImportError:  # no flock on this platform: the check-then-write window stays open
    fcntl = None


class RunLockedError(UserError):
    """Another live process holds the run directory's lock.

    Attributes:
        path: the lock file.
        pid: the holder's pid (None when its file could not be read).
    """

    def __init__(self, path: Path, pid: int | None, what: str):
        self.path, self.pid = path, pid
        who = f"process {pid}" if pid is not None else "another process"
        super().__init__(
            f"{path.parent} is in use by {who}{f' ({what})' if what else ''}: one writer at a "
            f"time; wait for it to end or stop it (lock file {path})"
        )


def _holder(path: Path) -> tuple[int | None, str]:
    try:
        first, _, what = path.read_text().partition("\n")
        return int(first.strip()), what.strip()
    except (OSError, ValueError):
        return None, ""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


class RunLock:
    """The lock of run directory ``root`` (:meth:`acquire`, :meth:`release`; a context
    manager)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.path = self.root / LOCK_NAME
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        """Whether this object holds the lock."""
        return self._fd is not None

    def acquire(self, quiet: bool = False) -> RunLock:
        """Take the lock (creating the directory); a stale lock is taken over, with one line
        on stderr naming the dead pid unless ``quiet``.

        Raises:
            RunLockedError: a live process holds it (its pid named).
        """
        if self._fd is not None or fcntl is None:
            return self
        self.root.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise RunLockedError(self.path, *_holder(self.path)) from None
            try:  # the holder before us may have deleted the file we opened: lock the new one
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        pid, _ = _holder(self.path)
        if pid is not None and pid != os.getpid() and not quiet:
            state = "no longer running" if not _alive(pid) else "its lock released"
            print(
                f"homing-jax: {self.path}: a lock of process {pid} ({state}) taken over",
                file=sys.stderr,
                flush=True,
            )
        what = " ".join([Path(sys.argv[0]).name, *sys.argv[1:4]]) if sys.argv else ""
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n{what}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        """Delete the lock file and release the lock (nothing if not held)."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            if os.fstat(fd).st_ino == os.stat(self.path).st_ino:
                os.unlink(self.path)
        except OSError:
            pass
        finally:
            os.close(fd)  # closing the last descriptor releases the flock

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
