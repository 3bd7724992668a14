"""Step ground truth: align a trial's action runs to the task's step sequence, then label frames.

The semantics (docs/design.md): the current step is the step whose action was last started; the
null gap after an action belongs to that action's step; the final null step begins when the last
action ends. Runs of non-null actions are aligned to the core steps (all but the two null ones)
by a monotone, edit-distance-style alignment: a run may match a block of one or more consecutive
steps of its own action (a single run covering HA4M's ``2,2,2`` is split equally), a step may be
skipped, and a run may be extra, in which case the current step does not change. Skips and extra
runs cost one each; matches are free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stagetrack.task import NULL, Task

EXTRA_COST = 1.0
# A hair dearer than an extra run: when the two explain a trial equally well, assume the worker
# did something extra rather than leaving a step out.
SKIP_COST = 1.0 + 1e-6
# Among equally good alignments, earlier deviations cost a trifle more: a step begins with the
# first run of its action (the worker who picks a leg up twice started at the first), and a step
# left out is taken to be a late one (three legs are legs one to three, not two to four), which
# is also what an observer following the trial as it happens would assume.
EARLIER_DEVIATION_COST = 1e-9


@dataclass(frozen=True)
class Run:
    """A maximal run of one non-null action: frames ``start`` (inclusive) to ``end`` (exclusive)."""

    action: int
    start: int
    end: int


@dataclass(frozen=True)
class Alignment:
    """Which steps each run matched (empty: an extra run) and which core steps were skipped."""

    runs: tuple[Run, ...]
    matched: tuple[tuple[int, ...], ...]
    skipped: tuple[int, ...]

    @property
    def follows_script(self) -> bool:
        """True when every run matched a step and no step was skipped."""
        return not self.skipped and all(self.matched)

    @property
    def extra_runs(self) -> tuple[Run, ...]:
        """Runs that matched no step."""
        return tuple(run for run, steps in zip(self.runs, self.matched) if not steps)


def action_runs(actions: np.ndarray) -> list[Run]:
    """Maximal runs of equal non-null actions, in time order."""
    actions = np.asarray(actions)
    if len(actions) == 0:
        return []
    change = np.flatnonzero(np.diff(actions)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(actions)]])
    return [Run(int(actions[s]), int(s), int(e)) for s, e in zip(starts, ends) if actions[s] != NULL]


def align(task: Task, actions: np.ndarray) -> Alignment:
    """The cheapest monotone alignment of the trial's runs to the task's core steps."""
    runs = action_runs(actions)
    core = task.step_actions[1:-1]
    n_runs, n_core = len(runs), len(core)
    cost = np.full((n_runs + 1, n_core + 1), np.inf)
    parent: dict[tuple[int, int], tuple[int, int, str]] = {}
    cost[0, 0] = 0.0
    for r in range(n_runs + 1):
        for j in range(n_core + 1):
            here = cost[r, j]
            if not np.isfinite(here):
                continue
            if j < n_core:
                skip = SKIP_COST + EARLIER_DEVIATION_COST * (n_core - j)
                _relax(cost, parent, (r, j + 1), here + skip, (r, j, "skip"))
            if r < n_runs:
                extra = EXTRA_COST + EARLIER_DEVIATION_COST * (n_runs - r)
                _relax(cost, parent, (r + 1, j), here + extra, (r, j, "extra"))
                k = j
                # A run can cover no more equal steps than it has frames, so each gets at least one.
                longest = j + runs[r].end - runs[r].start
                while k < min(n_core, longest) and core[k] == runs[r].action:
                    k += 1
                    _relax(cost, parent, (r + 1, k), here, (r, j, "match"))
    return _backtrack(runs, parent, n_runs, n_core)


def _relax(cost: np.ndarray, parent: dict, cell: tuple[int, int], value: float, origin: tuple) -> None:
    if value < cost[cell]:
        cost[cell] = value
        parent[cell] = origin


def _backtrack(runs: list[Run], parent: dict, n_runs: int, n_core: int) -> Alignment:
    matched: list[tuple[int, ...]] = []
    skipped: list[int] = []
    cell = (n_runs, n_core)
    while cell != (0, 0):
        r, j, move = parent[cell]
        if move == "skip":
            skipped.append(j + 1)
        else:
            # Core step k is task step k + 1: step 0 is the leading null step.
            matched.append(tuple(range(j + 1, cell[1] + 1)) if move == "match" else ())
        cell = (r, j)
    return Alignment(tuple(runs), tuple(reversed(matched)), tuple(sorted(skipped)))


def label_steps(task: Task, actions: np.ndarray) -> np.ndarray:
    """Per-frame step ground truth of a trial's per-frame action indices."""
    alignment = align(task, actions)
    labels = np.zeros(len(actions), dtype=np.int64)
    for run, steps in zip(alignment.runs, alignment.matched):
        if not steps:
            continue
        # Equal split of a run that covers several consecutive equal steps; each part holds
        # from its start on, so the null gap after the run belongs to the last of them.
        bounds = np.linspace(run.start, run.end, len(steps) + 1).round().astype(int)
        for step, start in zip(steps, bounds[:-1]):
            labels[start:] = step
    if alignment.runs:
        labels[alignment.runs[-1].end :] = task.n_steps - 1
    return labels
