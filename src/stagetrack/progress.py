"""Progress of the long phases of a run, in a terminal and in a log file alike.

:class:`Progress` shows rich progress bars when its console is a terminal; otherwise it writes a
plain line when a task starts and ends, and every ``interval_s`` seconds a line with the state
of every unfinished task, so that a run whose output goes to a file still says what it is doing.

Work done in other processes reports through a :class:`Relay`, a small picklable handle that puts
``(task, completed, total, status)`` messages on a queue that :meth:`Progress.relays` drains.
"""

from __future__ import annotations

import multiprocessing
import threading
import time
from collections.abc import Hashable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress as RichProgress, TextColumn, TimeElapsedColumn

#: Seconds between the status lines written when the output is not a terminal.
INTERVAL_S = 15.0
#: Seconds between two messages a :class:`Relay` sends for the same task (the last one always goes).
RELAY_INTERVAL_S = 0.5


@dataclass
class _Task:
    description: str
    total: int
    completed: int = 0
    status: str = ""
    started: float | None = None


class Progress:
    """Progress bars in a terminal, timed status lines elsewhere; a context manager.

    ``enabled=False`` shows nothing (tests, library use). Tasks are added with :meth:`add`,
    moved on with :meth:`update`, and end when they reach their total (or by :meth:`finish`).
    """

    def __init__(self, console: Console, enabled: bool = True, interval_s: float = INTERVAL_S) -> None:
        self.console = console
        self.enabled = enabled
        self.interval_s = interval_s
        self.live = enabled and console.is_terminal
        self._tasks: dict[int, _Task] = {}
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._bars = RichProgress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[status]}"), TimeElapsedColumn(),
            console=console, transient=True, disable=not self.live,
        )
        self._ticker = threading.Thread(target=self._tick, daemon=True)

    def __enter__(self) -> Progress:
        self._bars.start()
        if self.enabled and not self.live:
            self._ticker.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        self._bars.stop()

    def add(self, description: str, total: int, status: str = "", queued: bool = False) -> int:
        """A new task of ``total`` units; returns its id. A ``queued`` task starts at its first update."""
        with self._lock:
            task_id = self._bars.add_task(description, total=total, status=status, start=not queued)
            self._tasks[task_id] = _Task(description, total, status=status)
        if not queued:
            self._start(task_id)
        return task_id

    def _start(self, task_id: int) -> None:
        task = self._tasks[task_id]
        task.started = time.monotonic()
        self._bars.start_task(task_id)
        self._line(f"{task.description}: started")

    def update(self, task_id: int, completed: int | None = None, advance: int = 0,
               total: int | None = None, status: str | None = None) -> None:
        """Set or advance a task's count (and its total or status); a task that reaches its total ends."""
        with self._lock:
            task = self._tasks.get(task_id)
            if task is None:
                return
            task.total = task.total if total is None else total
            task.completed = (task.completed if completed is None else completed) + advance
            task.status = task.status if status is None else status
            if task.started is None:
                self._start(task_id)
            self._bars.update(task_id, completed=task.completed, total=task.total, status=task.status)
            done = task.completed >= task.total
        if done:
            self.finish(task_id)

    def finish(self, task_id: int, status: str = "done") -> None:
        """End a task: its bar goes, and a plain line says how long it took."""
        with self._lock:
            task = self._tasks.pop(task_id, None)
            if task is None:
                return
            self._bars.remove_task(task_id)
        self._line(f"{task.description}: {status} in {time.monotonic() - (task.started or time.monotonic()):.0f} s")

    @contextmanager
    def relays(self) -> Iterator[RelayHub]:
        """A hub whose relays, sent to worker processes, update this display; drained by a thread."""
        if not self.enabled:
            yield RelayHub(None)
            return
        # A fresh process (spawn, not fork): this one runs display threads that a fork would copy mid-step.
        with multiprocessing.get_context("spawn").Manager() as manager:
            queue = manager.Queue()
            hub = RelayHub(queue)
            drain = threading.Thread(target=self._drain, args=(queue, hub), daemon=True)
            drain.start()
            try:
                yield hub
            finally:
                queue.put(None)
                drain.join()

    def _drain(self, queue, hub: RelayHub) -> None:
        while (message := queue.get()) is not None:
            key, completed, total, status = message
            task_id = hub.task_ids.get(key)
            if task_id is None:
                hub.task_ids[key] = self.add(hub.descriptions.get(key, str(key)), total, status)
                task_id = hub.task_ids[key]
            self.update(task_id, completed=completed, total=total, status=status)

    def _line(self, text: str) -> None:
        if self.enabled and not self.live:
            self.console.print(f"[{time.strftime('%H:%M:%S')}] {text}", highlight=False, soft_wrap=True)

    def _tick(self) -> None:
        """Every interval, a line per started task (tasks still queued are left out)."""
        while not self._stop.wait(self.interval_s):
            with self._lock:
                running = [
                    f"{t.description}: {t.completed}/{t.total}" + (f" ({t.status})" if t.status else "")
                    for t in self._tasks.values() if t.started is not None
                ]
            for line in running:
                self._line(line)


class RelayHub:
    """Makes the :class:`Relay` of each task key; the parent's :class:`Progress` shows what they send."""

    def __init__(self, queue) -> None:
        self.queue = queue
        self.task_ids: dict[Hashable, int] = {}
        self.descriptions: dict[Hashable, str] = {}

    def relay(self, key: Hashable, description: str) -> Relay:
        """A picklable handle that reports on task ``key``, shown as ``description``."""
        self.descriptions[key] = description
        return Relay(self.queue, key)


@dataclass
class Relay:
    """Sends one task's progress from any process; does nothing without a queue."""

    queue: Any
    key: Hashable
    _last: float = field(default=0.0, repr=False)

    def __call__(self, completed: int, total: int, status: str = "") -> None:
        """Report ``completed`` of ``total`` units; sent at most every :data:`RELAY_INTERVAL_S`, and at the end."""
        now = time.monotonic()
        if self.queue is None or (completed < total and now - self._last < RELAY_INTERVAL_S):
            return
        self._last = now
        self.queue.put((self.key, completed, total, status))
