"""Progress of a training run: a bar per epoch on a terminal, a line at least every 30 s elsewhere."""

from __future__ import annotations

import time
from contextlib import AbstractContextManager

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

#: Longest silence, in seconds, when the output is not a terminal (a log file, CI).
LINE_EVERY_S = 30.0


class EpochProgress(AbstractContextManager):
    """Reports batches done in each epoch; call :meth:`epoch` at an epoch's start and :meth:`advance` per batch."""

    def __init__(self, enabled: bool = True, console: Console | None = None, what: str = "training") -> None:
        self.console = console or Console(stderr=True)
        self.enabled = enabled
        self.what = what
        self._bar = Progress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[info]}"),
            TimeRemainingColumn(), console=self.console, transient=False,
        ) if enabled and self.console.is_terminal else None
        self._task = None
        self._last_line = time.monotonic()
        self._label = ""
        self._done = self._total = 0

    def __enter__(self) -> EpochProgress:
        if self._bar is not None:
            self._bar.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.stop()

    def epoch(self, label: str, total: int) -> None:
        """A new epoch of ``total`` batches."""
        self._label, self._done, self._total = label, 0, total
        if self._bar is not None:
            self._task = self._bar.add_task(f"{self.what} {label}", total=total, info="")

    def advance(self, info: str = "") -> None:
        """One batch done; ``info`` (e.g. the running loss) is shown beside the bar."""
        self._done += 1
        if self._bar is not None:
            self._bar.update(self._task, advance=1, info=info)
        elif self.enabled and time.monotonic() - self._last_line >= LINE_EVERY_S:
            self.line(f"{self._label}: batch {self._done}/{self._total} {info}")

    def line(self, text: str) -> None:
        """Print a line of its own (e.g. an epoch's summary)."""
        if self.enabled:
            self.console.print(f"{self.what} {text}", highlight=False)
            self._last_line = time.monotonic()
