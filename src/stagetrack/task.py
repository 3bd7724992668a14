"""Tasks: an action vocabulary and a linear step sequence, built in or read from YAML/JSON.

A task's actions carry the dataset's own class ids (HA4M label ids, IKEA ASM class ids); inside
stagetrack an action is referred to by its *index* in the task's vocabulary (0 = null), so that
observations are small integers or probability vectors of length ``n_actions``.
"""

from __future__ import annotations

import json
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal, get_args

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictInt, ValidationError, ValidationInfo, field_validator

from stagetrack.errors import DataError
from stagetrack.yaml_files import read_text, read_yaml

NULL = 0
#: What :meth:`Task.action_probabilities` may do with a recognizer's classes outside the task: leave them out, or count them as null.
OutsideClasses = Literal["drop", "null"]
OUTSIDE_CLASSES = get_args(OutsideClasses)


class Task(BaseModel):
    """A named, linear assembly: actions (dataset id -> name, 0 = null) and the step sequence."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str = Field(pattern=r"^[a-z0-9_]+$")
    title: str = ""
    dataset: str = "custom"
    dataset_task: str = ""
    fps: float = Field(default=30.0, gt=0, allow_inf_nan=False)
    # Keys stay lax: a JSON task file writes them as strings.
    actions: dict[int, Annotated[str, Field(min_length=1)]]
    steps: list[StrictInt]

    @field_validator("actions")
    @classmethod
    def _null_action_first(cls, actions: dict[int, str]) -> dict[int, str]:
        if NULL not in actions:
            raise ValueError("must contain the null action with id 0")
        if min(actions) < 0:
            raise ValueError(f"action ids are class ids, 0 or more; got {min(actions)}")
        if len(set(actions.values())) != len(actions):
            raise ValueError("action names must be unique")
        return dict(sorted(actions.items()))

    @field_validator("steps")
    @classmethod
    def _steps_use_known_actions(cls, steps: list[int], info: ValidationInfo) -> list[int]:
        # ``actions`` is validated first; when it failed, its own error says so.
        unknown = sorted(set(steps) - set(info.data.get("actions", steps)))
        if unknown:
            raise ValueError(f"action ids {unknown} are not in 'actions'")
        if not steps or steps[0] != NULL or steps[-1] != NULL:
            raise ValueError(f"must begin and end with the null action 0 (got {steps})")
        if len(steps) < 3:
            raise ValueError(f"needs at least one step between the null steps at both ends (got {steps})")
        if NULL in steps[1:-1]:
            raise ValueError("only the first and last step may be null")
        return steps

    @cached_property
    def action_ids(self) -> tuple[int, ...]:
        """Dataset ids of the task's actions, null first; position = action index."""
        return tuple(self.actions)

    @cached_property
    def action_names(self) -> tuple[str, ...]:
        """Names of the task's actions by action index."""
        return tuple(self.actions.values())

    @property
    def n_actions(self) -> int:
        """Size of the action vocabulary, null included."""
        return len(self.actions)

    @property
    def n_steps(self) -> int:
        """Number of steps, the null steps before and after included."""
        return len(self.steps)

    @cached_property
    def step_actions(self) -> np.ndarray:
        """Action index of every step."""
        return np.array([self.id_to_index[a] for a in self.steps], dtype=np.int64)

    @cached_property
    def id_to_index(self) -> dict[int, int]:
        """Dataset class id -> action index, for the task's actions."""
        return {action_id: i for i, action_id in enumerate(self.action_ids)}

    def action_index(self, dataset_ids: int | np.ndarray) -> int | np.ndarray:
        """Map dataset class ids to the action indices that trackers take; ids outside the task become null (0).

        A recognizer labels frames with its dataset's class ids (IKEA ASM ``classes.txt``, HA4M
        label ids); :meth:`~stagetrack.trackers.base.Tracker.update` takes an index of the task's
        vocabulary. One id (an ``int``, as a recognizer emits per frame) gives an ``int``; an array
        of ids gives an array. A negative id, or one that is not an integer, is a :class:`DataError`.
        """
        if isinstance(dataset_ids, (int, np.integer)) and not isinstance(dataset_ids, (bool, np.bool_)):
            if dataset_ids < 0:
                raise DataError(f"task {self.name!r}: class id {dataset_ids} is negative; class ids are 0 or more")
            return self.id_to_index.get(int(dataset_ids), NULL)
        ids = np.asarray(dataset_ids)
        if ids.size and ids.dtype.kind not in "iu":
            raise DataError(f"task {self.name!r}: class ids must be integers, got {ids.dtype} values")
        if ids.size and ids.min() < 0:
            raise DataError(f"task {self.name!r}: class id {ids.min()} is negative; class ids are 0 or more")
        # action_ids ascend (the validator sorts them), so an id's index is where it would be inserted.
        known = np.asarray(self.action_ids)
        at = np.minimum(np.searchsorted(known, ids), len(known) - 1)
        return np.where(known[at] == ids, at, NULL).astype(np.int64)

    def action_probabilities(
        self, class_probs: np.ndarray, outside: OutsideClasses = "drop", where: str = "class probabilities"
    ) -> np.ndarray:
        """A recognizer's probabilities over its dataset's classes ``(frames, n_classes)`` as
        probabilities of the task's actions ``(frames, n_actions)``, rows summing to 1; one frame's
        vector ``(n_classes,)`` gives one vector ``(n_actions,)``, for :meth:`Tracker.update`.

        ``outside="drop"`` leaves the classes outside the task out: the vector is conditioned on the
        task's classes, so null is the recognizer's own null class, and a frame with all its mass
        outside the task becomes uniform (it says nothing about the task's actions). ``"null"``
        sums them into null, as :meth:`action_index` maps such an id. Left out, they scored higher
        on the development folds for every tracker that reads probabilities (README, "How a
        probability vector is read"): a recognizer spreads a little probability over every class
        it is unsure between, and summed over the 27 to 29 classes outside a Lack task that spread
        turned uncertainty into evidence for null. Bad input is a one-line :class:`DataError`
        beginning with ``where``.
        """
        if outside not in OUTSIDE_CLASSES:
            raise DataError(f"{where}: classes outside the task must be one of {', '.join(OUTSIDE_CLASSES)}, got {outside!r}")
        try:
            probs = np.asarray(class_probs, dtype=np.float64)
        except (TypeError, ValueError):
            raise DataError(f"{where}: expected an array of probabilities, got {type(class_probs).__name__}") from None
        if probs.ndim == 0 or probs.ndim > 2 or probs.shape[-1] <= max(self.action_ids):
            raise DataError(
                f"{where}: expected (n_classes,) or (frames, n_classes) probabilities with a column for class id "
                f"{max(self.action_ids)} of task {self.name!r}, got shape {probs.shape}"
            )
        if probs.ndim == 1:
            return self.action_probabilities(probs[None], outside, where)[0]
        if not np.isfinite(probs).all() or (probs < 0).any() or (probs.sum(axis=1) <= 0).any():
            raise DataError(f"{where}: expected finite, non-negative probabilities with a positive sum in every row")
        # Row c of the merge matrix is the one-hot action index of class c: null classes add up in column 0.
        merge = np.eye(self.n_actions)[self.action_index(np.arange(probs.shape[1]))]
        if outside == "drop":
            merge[np.isin(np.arange(probs.shape[1]), self.action_ids, invert=True)] = 0.0
        merged = probs @ merge
        merged[merged.sum(axis=1) <= 0] = 1.0
        return merged / merged.sum(axis=1, keepdims=True)

    def step_name(self, step: int) -> str:
        """Readable name of a step: its index and action."""
        return f"{step}: {self.action_names[self.step_actions[step]]}"


def builtin_task_names() -> list[str]:
    """Names of the tasks that ship with stagetrack."""
    folder = resources.files("stagetrack") / "builtin"
    return sorted(p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml"))


def load_task(name_or_path: str | Path) -> Task:
    """A built-in task by name, or a task from a YAML or JSON file."""
    path = Path(name_or_path)
    if path.suffix in {".yaml", ".yml", ".json"}:
        return _task_from_file(path)
    if str(name_or_path) in builtin_task_names():
        with resources.as_file(resources.files("stagetrack") / "builtin" / f"{name_or_path}.yaml") as p:
            return _task_from_file(p)
    raise DataError(
        f"unknown task {str(name_or_path)!r}: expected one of {', '.join(builtin_task_names())} "
        "or a path to a .yaml/.json task file"
    )


def builtin_tasks(dataset: str | None = None) -> list[Task]:
    """All built-in tasks, optionally only those of one dataset."""
    tasks = [load_task(name) for name in builtin_task_names()]
    return [t for t in tasks if dataset is None or t.dataset == dataset]


def _task_from_file(path: Path) -> Task:
    if path.suffix == ".json":
        try:
            raw = json.loads(read_text(path, "task file"))
        except json.JSONDecodeError as error:
            raise DataError(f"{path}: not valid JSON: {error}") from None
    else:
        raw = read_yaml(path, "task file")
    # The model's default frame rate serves tasks built in code; a file must say its videos' rate.
    problems = []
    try:
        task = Task.model_validate(raw)
    except ValidationError as error:
        problems.append(describe_validation_error(error))
    if isinstance(raw, dict) and "fps" not in raw:
        problems.append("fps: required, the frame rate of the task's videos (e.g. fps: 30)")
    if problems:
        raise DataError(f"{path}: invalid task: {'; '.join(problems)}")
    return task


def describe_validation_error(error: ValidationError) -> str:
    """One line per problem, each naming the field: 'steps.3: ...'."""
    return "; ".join(
        f"{'.'.join(str(p) for p in e['loc']) or '(top level)'}: {e['msg'].removeprefix('Value error, ')}"
        for e in error.errors()
    )
