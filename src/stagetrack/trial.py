"""Trials: one recording of one person doing one task, with its per-frame ground truth."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stagetrack.errors import DataError
from stagetrack.task import Task


@dataclass(frozen=True, eq=False)
class Trial:
    """Per-frame action indices of the task's vocabulary and the derived step labels.

    ``actions`` are what the annotators labelled; ``steps`` the step ground truth derived from
    them (:func:`stagetrack.steps.label_steps`). ``source`` names the file the trial came from,
    so that later errors can point at it; ``subset`` is the dataset's own split, when it has one.
    """

    name: str
    task: Task
    actions: np.ndarray
    steps: np.ndarray
    fps: float
    source: str = ""
    subset: str | None = None
    skeleton: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        where = self.source or self.name
        if len(self.actions) == 0:
            raise DataError(f"{where}: trial {self.name!r} has no frames")
        if len(self.steps) != len(self.actions):
            raise DataError(
                f"{where}: trial {self.name!r} has {len(self.actions)} action labels "
                f"but {len(self.steps)} step labels"
            )
        if self.skeleton is not None and len(self.skeleton) != len(self.actions):
            raise DataError(
                f"{where}: trial {self.name!r} has {len(self.actions)} labelled frames "
                f"but {len(self.skeleton)} skeleton frames"
            )

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return len(self.actions)

    @property
    def ideal_actions(self) -> np.ndarray:
        """The action of the ground-truth step at every frame: the paper's noise-free input."""
        return self.task.step_actions[self.steps]


def make_trial(task: Task, name: str, actions: np.ndarray, fps: float, **kwargs) -> Trial:
    """A trial whose step labels are derived from its action labels."""
    from stagetrack.steps import label_steps

    actions = np.asarray(actions, dtype=np.int64)
    if len(actions) == 0:
        raise DataError(f"{kwargs.get('source') or name}: trial {name!r} has no frames")
    return Trial(name=name, task=task, actions=actions, steps=label_steps(task, actions), fps=fps, **kwargs)
