"""Where a tracker still errs: per task and condition, its weakest steps and its largest confusions.

Read off the confusion matrices pooled over a run's test trials (``errors.md`` for ``hsmm``): the
per-step F1, the share of frames the tracker is behind or ahead of the true step, and the
(true step -> reported step) cells that hold the largest share of their true step's frames.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from stagetrack.reports.tables import task_title
from stagetrack.task import Task


def error_table(
    confusions: Mapping[tuple[str, str, str], np.ndarray], tasks: Mapping[str, Task], method: str, n_shown: int = 3
) -> str | None:
    """Markdown: per task and condition of ``method``, its weakest steps and largest confusions; None if absent."""
    keys = [key for key in confusions if key[2] == method]
    if not keys:
        return None
    header = ["Task", "Condition", "Behind / ahead (% of frames)", "Weakest steps (F1)",
              "Largest confusions (true → reported: share of the true step's frames)"]
    lines = [header, ["---", "---", "---:", "---", "---"]]
    for task_name, condition, _ in sorted(keys, key=lambda k: (k[0], _condition_order(k[1]))):
        matrix, task = np.asarray(confusions[(task_name, condition, method)], dtype=float), tasks[task_name]
        total = matrix.sum()
        behind, ahead = np.tril(matrix, -1).sum() / total, np.triu(matrix, 1).sum() / total
        lines.append([
            task_title(task_name), condition, f"{100 * behind:.1f} / {100 * ahead:.1f}",
            ", ".join(f"{task.step_name(s)} ({f1:.0f})" for s, f1 in _weakest_steps(matrix, n_shown)),
            ", ".join(f"{t} → {p}: {share:.0f} %" for t, p, share in _confusions(matrix, n_shown)),
        ])
    return "\n".join("| " + " | ".join(line) + " |" for line in lines)


def _weakest_steps(matrix: np.ndarray, n: int) -> list[tuple[int, float]]:
    true, predicted = matrix.sum(axis=1), matrix.sum(axis=0)
    present = np.flatnonzero(true + predicted > 0)
    f1 = 100 * 2 * np.diag(matrix)[present] / (true + predicted)[present]
    order = np.argsort(f1, kind="stable")[:n]
    return [(int(present[i]), float(f1[i])) for i in order if f1[i] < 100]


def _confusions(matrix: np.ndarray, n: int) -> list[tuple[int, int, float]]:
    """The ``n`` off-diagonal cells with the largest share of their true step's frames, at least 0.5 %."""
    rows = matrix.sum(axis=1, keepdims=True)
    shares = 100 * np.divide(matrix, rows, out=np.zeros_like(matrix), where=rows > 0)
    np.fill_diagonal(shares, 0)
    cells = np.argsort(shares, axis=None, kind="stable")[::-1][:n]
    return [(int(t), int(p), shares[t, p]) for t, p in zip(*np.unravel_index(cells, shares.shape)) if shares[t, p] >= 0.5]


def _condition_order(condition: str) -> tuple[int, float | str]:
    try:
        return 0, float(condition)
    except ValueError:
        return 1, condition
