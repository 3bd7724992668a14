"""Readers of the real datasets, with layout detection: a folder in, trials of the built-in tasks out.

Recognised layouts: an IKEA ASM folder (holding ``gt_segments.json``), an HA4M folder (ground truth
of either release somewhere below it), or a parent holding ``ikea_asm/`` and/or ``ha4m/``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from stagetrack.datasets.ha4m import holds_ha4m, read_ha4m
from stagetrack.datasets.ikea_asm import (
    GT_FILE,
    available_recognizers,
    find_ikea_folder,
    folder_classes,
    load_recognizer,
    read_ground_truth,
    untracked_furniture,
)
from stagetrack.errors import DataError
from stagetrack.task import Task, builtin_tasks
from stagetrack.trial import Trial

__all__ = [
    "available_recognizers",
    "find_ikea_folder",
    "load_dataset",
    "load_recognizer",
    "untracked_videos",
]

LOOKED_FOR = (
    f"an IKEA ASM folder ({GT_FILE} here or in ikea_asm/), HA4M ground truth below it "
    "(GroundTruth/*.txt or IDU*/Labels.txt) or in ha4m/"
)


def load_dataset(
    path: Path,
    tasks: Sequence[str] | None = None,
    ha4m_split: str | None = "split1",
    with_skeleton: bool = False,
) -> list[Trial]:
    """The trials of the built-in tasks (or only those named in ``tasks``) found at ``path``."""
    path = Path(path)
    selected = _select_tasks(tasks)
    ikea, ha4m = _dataset_folders(path)
    if ikea is None and ha4m is None:
        raise DataError(f"{path}: no dataset found; looked for {LOOKED_FOR}")
    trials: list[Trial] = []
    ikea_tasks = [task for task in selected if task.dataset == "ikea_asm"]
    if ikea is not None and ikea_tasks:
        trials += read_ground_truth(ikea / GT_FILE, folder_classes(ikea), ikea_tasks)
    if ha4m is not None:
        for task in (task for task in selected if task.dataset == "ha4m"):
            trials += read_ha4m(ha4m, task, ha4m_split, with_skeleton)
    found = {trial.task.name for trial in trials}
    missing = [task.name for task in selected if task.name not in found]
    if tasks is not None and missing:
        raise DataError(f"{path}: no trials of task(s) {', '.join(missing)}; looked for {LOOKED_FOR}")
    return trials


def untracked_videos(path: Path) -> dict[str, int]:
    """Furniture folder -> IKEA ASM videos at ``path`` that no built-in task covers (e.g. Kallax)."""
    ikea = find_ikea_folder(Path(path))
    return {} if ikea is None else untracked_furniture(ikea / GT_FILE, builtin_tasks("ikea_asm"))


def _select_tasks(names: Sequence[str] | None) -> list[Task]:
    tasks = builtin_tasks()
    if names is None:
        return tasks
    known = {task.name: task for task in tasks}
    unknown = [name for name in names if name not in known]
    if unknown:
        raise DataError(f"unknown task(s) {', '.join(unknown)}: expected built-in tasks {', '.join(known)}")
    return [known[name] for name in dict.fromkeys(names)]


def _dataset_folders(path: Path) -> tuple[Path | None, Path | None]:
    """The IKEA ASM and HA4M folders at ``path``, each None when absent."""
    ikea = find_ikea_folder(path)
    if ikea == path:
        return ikea, None
    if ikea is not None or (path / "ha4m").is_dir():
        ha4m = path / "ha4m"
        return ikea, ha4m if ha4m.is_dir() and holds_ha4m(ha4m) else None
    return None, path if path.is_dir() and holds_ha4m(path) else None
