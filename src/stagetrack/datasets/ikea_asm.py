"""IKEA ASM readers: class list and ground-truth segments.

An IKEA ASM folder holds ``gt_segments.json`` (the official ActivityNet v1.3 style ground truth),
optionally ``classes.txt`` (else the 33 built-in classes are used) and ``predictions/`` with the
official results JSON (``<model>.json``) and averaged class probabilities (``<model>.probs.npz``),
read by :mod:`stagetrack.datasets.recognizers`. Frames are the time unit of every segment;
segments are contiguous and end exclusive.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

import numpy as np

from stagetrack.datasets._io import read_text
from stagetrack.errors import DataError
from stagetrack.task import Task
from stagetrack.trial import Trial, make_trial

GT_FILE = "gt_segments.json"
CLASSES_FILE = "classes.txt"


def read_classes(path: Path) -> dict[int, str]:
    """Class id -> name from a ``classes.txt`` of ``id<TAB>name`` lines."""
    classes: dict[int, str] = {}
    for number, line in enumerate(read_text(path, "IKEA ASM class list").splitlines(), start=1):
        if not line.strip():
            continue
        class_id, _, name = line.partition("\t")
        if not class_id.strip().isdigit() or not name.strip():
            raise DataError(f"{path}: line {number}: expected 'id<TAB>name', got {line!r}")
        if int(class_id) in classes or name.strip() in classes.values():
            raise DataError(f"{path}: line {number}: class id or name repeated in {line!r}")
        classes[int(class_id)] = name.strip()
    if 0 not in classes:
        raise DataError(f"{path}: no class with id 0 (expected the unlabelled class 'NA')")
    return dict(sorted(classes.items()))


def builtin_classes() -> dict[int, str]:
    """The 33 IKEA ASM classes of the official loader, shipped with stagetrack."""
    with resources.as_file(resources.files("stagetrack") / "builtin" / "ikea_asm_classes.txt") as path:
        return read_classes(path)


def folder_classes(folder: Path) -> dict[int, str]:
    """The classes of an IKEA ASM folder: its ``classes.txt`` or, if it has none, the built-in ones."""
    path = Path(folder) / CLASSES_FILE
    return read_classes(path) if path.is_file() else builtin_classes()


def find_ikea_folder(path: Path) -> Path | None:
    """The IKEA ASM folder at ``path`` or at ``path/ikea_asm`` (the one holding gt_segments.json)."""
    for candidate in (Path(path), Path(path) / "ikea_asm"):
        if (candidate / GT_FILE).is_file():
            return candidate
    return None


def read_ground_truth(gt_path: Path, classes: dict[int, str], tasks: Sequence[Task]) -> list[Trial]:
    """One trial per video of ``gt_segments.json`` whose furniture folder is a task's ``dataset_task``.

    Videos of furniture that no task covers are left out (see :func:`untracked_furniture`).
    """
    database = load_json_section(gt_path, "database")
    name_to_id = {name: class_id for class_id, name in classes.items()}
    trials = []
    for task in tasks:
        for key, video in database.items():
            if _furniture(key, gt_path) != task.dataset_task:
                continue
            where = f"{gt_path}: video {key!r}"
            if not isinstance(video, dict) or not isinstance(video.get("subset"), str):
                raise DataError(f"{where}: expected an object with a 'subset' string and an 'annotation' list")
            class_ids = segment_class_ids(video.get("annotation"), name_to_id, where, "annotation")
            actions = task.action_index(class_ids)
            trials.append(
                make_trial(task, name=key, actions=actions, fps=task.fps, source=str(gt_path), subset=video["subset"])
            )
    return trials


def untracked_furniture(gt_path: Path, tasks: Sequence[Task]) -> dict[str, int]:
    """Furniture folder -> number of its videos in ``gt_segments.json`` that no task covers."""
    covered = {task.dataset_task for task in tasks}
    furniture = (_furniture(key, gt_path) for key in load_json_section(gt_path, "database"))
    return dict(sorted(Counter(f for f in furniture if f not in covered).items()))


def load_json_section(path: Path, section: str) -> dict:
    """The top-level object ``section`` of an IKEA ASM style JSON file (ground truth or results)."""
    try:
        document = json.loads(read_text(path, "IKEA ASM JSON file"))
    except json.JSONDecodeError as error:
        raise DataError(f"{path}: not valid JSON: {error}") from error
    if not isinstance(document, dict) or not isinstance(document.get(section), dict):
        raise DataError(f"{path}: expected a JSON object with a {section!r} object at the top level")
    return document[section]


def _furniture(key: str, path: Path) -> str:
    furniture, slash, scan = key.partition("/")
    if not slash or not furniture or not scan:
        raise DataError(f"{path}: video key {key!r} is not of the form '<Furniture>/<scan>'")
    return furniture


def segment_class_ids(segments: object, name_to_id: dict[str, int], where: str, field: str) -> np.ndarray:
    """Per-frame class ids of labelled ``[start, end)`` segments that tile the frames from 0."""
    if not isinstance(segments, list) or not segments:
        raise DataError(f"{where}: {field!r} must be a non-empty list of segments")
    labels, bounds = [], []
    for i, segment in enumerate(segments):
        item = f"{field}[{i}]"
        if not isinstance(segment, dict) or "label" not in segment or "segment" not in segment:
            raise DataError(f"{where}: {item} must be an object with 'label' and 'segment'")
        if segment["label"] not in name_to_id:
            label = segment["label"]
            raise DataError(f"{where}: {item}.label {label!r} is not one of the {len(name_to_id)} class names")
        labels.append(name_to_id[segment["label"]])
        bounds.append(_frame_bounds(segment["segment"], where, f"{item}.segment"))
    starts, ends = np.array(bounds, dtype=np.int64).T
    expected = np.concatenate([[0], ends[:-1]])
    wrong = np.flatnonzero(starts != expected)
    if wrong.size:
        i = wrong[0]
        problem = "overlaps the previous one" if starts[i] < expected[i] else "leaves a gap"
        raise DataError(
            f"{where}: {field}[{i}].segment starts at frame {starts[i]} and {problem}; expected frame "
            f"{expected[i]} (segments must be contiguous from frame 0, end exclusive)"
        )
    return np.repeat(np.array(labels, dtype=np.int64), ends - starts)


def _frame_bounds(value: object, where: str, field: str) -> tuple[int, int]:
    numeric = isinstance(value, list) and len(value) == 2 and all(isinstance(v, (int, float)) for v in value)
    if not numeric or not all(float(v).is_integer() for v in value):
        raise DataError(f"{where}: {field} is {value!r}, expected [start, end] in whole frames")
    start, end = int(value[0]), int(value[1])
    if start < 0 or end <= start:
        raise DataError(f"{where}: {field} is {value!r}, expected 0 <= start < end")
    return start, end
