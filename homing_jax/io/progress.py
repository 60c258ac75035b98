"""A small progress bar on stderr (no tqdm dependency): chunks, iterations/s, env steps/s, ETA.

Training advances one compiled chunk at a time, so the bar is updated between chunks from the
host. On a terminal it redraws one line with ``\\r``; into a file or pipe (CI logs, ``nohup``)
it prints a full line at most every ``log_every_s`` seconds and at the end, so logs stay short.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _fmt_rate(x: float) -> str:
    for div, unit in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if x >= div:
            return f"{x / div:.2f}{unit}"
    return f"{x:.1f}"


def _fmt_time(s: float) -> str:
    s = max(int(s), 0)
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m:02d}:{sec:02d}"


class ProgressBar:
    """Progress of one program (a static group) over its chunks.

    Args:
        total: number of chunk steps to run (chunks x batches).
        desc: label printed before the bar.
        iterations_per_step: training iterations each step advances every run by.
        quiet: print nothing.
        stream: where to write (stderr by default).
        log_every_s: minimum seconds between lines when ``stream`` is not a terminal.
        initial: steps already done (a resumed sweep).
    """

    def __init__(
        self,
        total: int,
        desc: str = "",
        iterations_per_step: int = 1,
        quiet: bool = False,
        stream: TextIO | None = None,
        log_every_s: float = 10.0,
        initial: int = 0,
    ):
        self.total, self.desc, self.quiet = total, desc, quiet
        self.iterations_per_step = iterations_per_step
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.log_every_s = log_every_s
        self.done = self.initial = initial
        self.env_steps = 0.0
        self.t0 = time.perf_counter()
        self._last_print = -float("inf")

    def update(self, steps: int = 1, env_steps: float = 0.0) -> None:
        """Record ``steps`` finished chunk steps and the env steps they simulated (all runs)."""
        self.done += steps
        self.env_steps += env_steps
        self._draw(final=self.done >= self.total)

    def line(self) -> str:
        """The current status line (also used by tests)."""
        elapsed = time.perf_counter() - self.t0
        new = self.done - self.initial
        width = 20
        filled = int(width * self.done / max(self.total, 1))
        parts = [
            f"{self.desc} [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total}",
        ]
        if new > 0 and elapsed > 0:
            parts.append(f"{_fmt_rate(new * self.iterations_per_step / elapsed)} it/s")
            if self.env_steps > 0:
                parts.append(f"{_fmt_rate(self.env_steps / elapsed)} env-steps/s")
            eta = elapsed / new * (self.total - self.done)
            parts.append(f"ETA {_fmt_time(eta)}")
        parts.append(f"elapsed {_fmt_time(elapsed)}")
        return "  ".join(parts)

    def _draw(self, final: bool = False) -> None:
        if self.quiet:
            return
        now = time.perf_counter()
        if self.tty:
            self.stream.write("\r" + self.line() + ("\n" if final else ""))
        elif final or now - self._last_print >= self.log_every_s:
            self.stream.write(self.line() + "\n")
        else:
            return
        self._last_print = now
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line on a terminal when it stopped short (interrupt, max_chunks)."""
        if not self.quiet and self.tty and self.done < self.total:
            self.stream.write("\n")
            self.stream.flush()
