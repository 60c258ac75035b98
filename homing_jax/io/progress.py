"""The sweep's progress bar on stderr (``rich``): chunks, iterations/s, env steps/s, ETA.

Training advances one compiled chunk at a time, so the bar is updated between chunks from the
host (the sweep's metrics worker thread). On a terminal ``rich`` redraws the bar in place; into a
file or pipe (CI logs, ``nohup``) the same columns are printed as one plain line (no colour or
cursor codes) at most every ``log_every_s`` seconds and at the end, so logs stay short.

The first chunk of a program includes its compile, so the ETA and the windowed rates start at
the second update: they are measured from the first update on, never from the bar's start.
"""

from __future__ import annotations

import io
import sys
import time
from typing import TextIO

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, Task, TextColumn
from rich.table import Column
from rich.text import Text

# Wide enough that a plain log line never wraps (rich wraps at 80 columns off a terminal).
_LOG_WIDTH = 240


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


def _steps_per_s(task: Task) -> float | None:
    """Chunk steps/s since the first update (rich's samples), else since the start."""
    if task.speed is not None:
        return task.speed
    new, elapsed = task.completed - task.fields["initial"], task.elapsed or 0.0
    return new / elapsed if new > 0 and elapsed > 0 else None


class _RatesColumn(ProgressColumn):
    """``12.3k it/s  4.56M env-steps/s`` (env steps only when the trainer reports them)."""

    def render(self, task: Task) -> Text:
        speed = _steps_per_s(task)
        if speed is None:
            return Text("")
        parts = [f"{_fmt_rate(speed * task.fields['iterations_per_step'])} it/s"]
        new = task.completed - task.fields["initial"]
        if task.fields["env_steps"] > 0 and new > 0:
            parts.append(f"{_fmt_rate(speed * task.fields['env_steps'] / new)} env-steps/s")
        return Text("  ".join(parts))


class _EtaColumn(ProgressColumn):
    """``ETA 01:23`` from the second update on (the first one includes the compile)."""

    def render(self, task: Task) -> Text:
        eta = task.time_remaining
        return Text("" if eta is None else f"ETA {_fmt_time(eta)}")


class _ElapsedColumn(ProgressColumn):
    """``elapsed 01:23`` (the same clock format as the ETA)."""

    def render(self, task: Task) -> Text:
        return Text(f"elapsed {_fmt_time(task.elapsed or 0.0)}")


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
        self._last_print = -float("inf")
        console = Console(file=self.stream) if self.tty else Console(file=io.StringIO())
        self._progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(bar_width=20),
            MofNCompleteColumn(),
            _RatesColumn(table_column=Column(no_wrap=True)),  # crop, never wrap, a narrow tty
            _EtaColumn(table_column=Column(no_wrap=True)),
            _ElapsedColumn(table_column=Column(no_wrap=True)),
            console=console,
            auto_refresh=False,  # redrawn on each update: chunks, not a timer, move it
            speed_estimate_period=float("inf"),  # rates over every chunk since the first
            get_time=time.perf_counter,
            disable=quiet or not self.tty,
        )
        self._task = self._progress.add_task(
            desc,
            total=total,
            completed=initial,
            initial=initial,
            iterations_per_step=iterations_per_step,
            env_steps=0.0,
        )
        self._progress.start()

    def update(self, steps: int = 1, env_steps: float = 0.0) -> None:
        """Record ``steps`` finished chunk steps and the env steps they simulated (all runs)."""
        self.done += steps
        self.env_steps += env_steps
        self._progress.update(self._task, advance=steps, env_steps=self.env_steps)
        self._draw(final=self.done >= self.total)

    def line(self) -> str:
        """The current status as one plain line (what a log gets; also used by tests)."""
        out = io.StringIO()
        Console(file=out, width=_LOG_WIDTH, no_color=True).print(
            self._progress.make_tasks_table([self._progress.tasks[0]]), crop=False
        )
        return " ".join(out.getvalue().split())

    def _draw(self, final: bool = False) -> None:
        if self.quiet:
            return
        if self.tty:
            self._progress.refresh()
            if final:
                self._progress.stop()
            return
        now = time.perf_counter()
        if final or now - self._last_print >= self.log_every_s:
            self.stream.write(self.line() + "\n")
            self.stream.flush()
            self._last_print = now

    def close(self) -> None:
        """Stop the bar (ends its line on a terminal when it stopped short: interrupt, budget)."""
        self._progress.stop()
