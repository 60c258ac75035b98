"""What the user sees while a program runs: compile notices, quiet imports, the compile cache.

Helpers for entry points (the CLI, the public API, benchmarks); importing this module has no
side effects and loads neither JAX nor MuJoCo.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

# mujoco.mjx prints these with print() when the optional MuJoCo Warp backend is absent
# (impl="jax", the one used here, needs neither): a notice for every process, not news.
_MJX_NOTICES = ("Failed to import warp:", "Failed to import mujoco_warp:")
NO_CACHE_ENV = "HOMING_JAX_NO_CACHE"
CACHE_DIR_ENV = "HOMING_JAX_CACHE_DIR"


class _DropLines(io.TextIOBase):
    """A text stream passing everything to ``target`` except lines starting with ``prefixes``."""

    def __init__(self, target: TextIO, prefixes: tuple[str, ...]):
        self.target, self.prefixes, self.buf = target, prefixes, ""

    def write(self, s: str) -> int:
        self.buf += s
        *lines, self.buf = self.buf.split("\n")
        for line in lines:
            if not line.startswith(self.prefixes):
                self.target.write(line + "\n")
        return len(s)

    def flush(self) -> None:
        if self.buf and not self.buf.startswith(self.prefixes):
            self.target.write(self.buf)
        self.buf = ""
        self.target.flush()


def import_mjx_quietly() -> None:
    """Import ``mujoco.mjx`` without its "Failed to import warp" notices (nothing else hidden).

    Call it before anything imports ``mujoco.mjx``; once imported, it is a no-op.
    """
    if "mujoco.mjx" in sys.modules:
        return
    stream = _DropLines(sys.stdout, _MJX_NOTICES)
    try:
        with contextlib.redirect_stdout(stream):
            from mujoco import mjx  # noqa: F401
    finally:
        stream.flush()


@contextlib.contextmanager
def compiling(
    what: str, quiet: bool = False, file: TextIO | None = None, and_run: bool = False
) -> Iterator[None]:
    """Say on stderr that ``what`` compiles, then how long it took.

    Wrap the first call of a jitted program (the one that compiles)::

        with compiling("rollout (64 envs x 60 steps)", quiet):
            out = jax.block_until_ready(fn(key, hyper, model))

    prints ``compiling rollout (64 envs x 60 steps) ...`` and then
    ``compiled rollout (64 envs x 60 steps) in 12.3 s``. With ``and_run`` (a block that also
    runs the program) the second line reads ``compiled and ran ... in``. Nothing is printed
    when the block raises.
    """
    out = file or sys.stderr
    t0 = time.perf_counter()
    if not quiet:
        print(f"compiling {what} ...", file=out, flush=True)
    yield
    if not quiet:
        done = "compiled and ran" if and_run else "compiled"
        print(f"{done} {what} in {time.perf_counter() - t0:.1f} s", file=out, flush=True)


def cache_dir() -> Path:
    """Where compiled programs are kept: ``$HOMING_JAX_CACHE_DIR``, else the user's cache folder
    (``$XDG_CACHE_HOME`` or ``~/.cache``) + ``homing_jax/jax``."""
    if os.environ.get(CACHE_DIR_ENV):
        return Path(os.environ[CACHE_DIR_ENV]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "homing_jax" / "jax"


def enable_compilation_cache() -> Path | None:
    """Turn on JAX's persistent compilation cache, so a rerun skips the compiles it has seen.

    Off when ``HOMING_JAX_NO_CACHE=1`` or when the user already chose a cache directory (JAX's
    ``jax_compilation_cache_dir`` / ``JAX_COMPILATION_CACHE_DIR``), and when the folder cannot be
    created. Every program is stored, also those compiling in under a second (JAX's default
    threshold is 1 s; ``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS`` set by the user is kept):
    a second start of a DQN homing run compiles many such small programs.

    Returns:
        The cache folder in use, or None when this call left the cache off.
    """
    if os.environ.get(NO_CACHE_ENV, "") not in ("", "0"):
        return None
    import jax

    if jax.config.jax_compilation_cache_dir:
        return Path(jax.config.jax_compilation_cache_dir)
    path = cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None  # read-only home, say: run without the cache rather than fail
    if not os.access(path, os.W_OK):
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return path


__all__ = [
    "CACHE_DIR_ENV",
    "NO_CACHE_ENV",
    "cache_dir",
    "compiling",
    "enable_compilation_cache",
    "import_mjx_quietly",
]
