"""Train / validation / test splits per task: the paper's seeded 70:10:20, or the dataset's own."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from stagetrack.errors import DataError
from stagetrack.trial import Trial

SplitKind = Literal["random", "file"]
RATIOS = (0.7, 0.1, 0.2)
FILE_SUBSETS = {"training": "train", "train": "train", "validation": "validation", "testing": "test", "test": "test"}


@dataclass(frozen=True)
class Split:
    """The trials of one task, divided."""

    train: list[Trial]
    validation: list[Trial]
    test: list[Trial]


def trials_by_task(trials: Sequence[Trial]) -> dict[str, list[Trial]]:
    """Trials grouped by task name, in first-seen order."""
    groups: dict[str, list[Trial]] = {}
    for trial in trials:
        groups.setdefault(trial.task.name, []).append(trial)
    return groups


def random_split(trials: Sequence[Trial], seed: int) -> Split:
    """Shuffle by trial and cut 70:10:20; at least one test and one training trial."""
    n = len(trials)
    if n < 2:
        raise DataError(f"task {trials[0].task.name if trials else '?'}: {n} trial(s); a split needs at least 2")
    order = np.random.default_rng(seed).permutation(n)
    n_test = min(max(1, round(RATIOS[2] * n)), n - 1)
    n_val = min(round(RATIOS[1] * n), n - n_test - 1)
    shuffled = [trials[i] for i in order]
    return Split(
        train=shuffled[n_test + n_val :], validation=shuffled[n_test : n_test + n_val], test=shuffled[:n_test]
    )


def file_split(trials: Sequence[Trial]) -> Split:
    """The split the dataset's own files give (IKEA ASM ``subset``, HA4M bundles)."""
    parts: dict[str, list[Trial]] = {"train": [], "validation": [], "test": []}
    for trial in trials:
        if trial.subset in FILE_SUBSETS:
            parts[FILE_SUBSETS[trial.subset]].append(trial)
    task = trials[0].task.name if trials else "?"
    for needed in ("train", "test"):
        if not parts[needed]:
            found = sorted({str(t.subset) for t in trials})
            raise DataError(
                f"task {task}: the dataset's own split has no {needed} trials here "
                f"(subsets found: {', '.join(found)}); use --split random on this folder"
            )
    return Split(**parts)


def split_tasks(trials: Sequence[Trial], kind: SplitKind, seed: int) -> dict[str, Split]:
    """One split per task."""
    makers = {"random": lambda ts: random_split(ts, seed), "file": file_split}
    if kind not in makers:
        raise DataError(f"split kind {kind!r}: expected one of {', '.join(makers)}")
    make = makers[kind]
    return {name: make(group) for name, group in trials_by_task(trials).items()}
