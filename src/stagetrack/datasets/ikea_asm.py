"""IKEA ASM readers: class list, ground-truth segments and the released recognizers' outputs.

An IKEA ASM folder holds ``gt_segments.json`` (the official ActivityNet v1.3 style ground truth),
optionally ``classes.txt`` (else the 33 built-in classes are used) and ``predictions/`` with the
official results JSON (``<model>.json``) and averaged class probabilities (``<model>.probs.npz``).
Frames are the time unit of every segment; segments are contiguous and end exclusive.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

import numpy as np

from stagetrack.datasets._io import load_array, read_text
from stagetrack.errors import DataError
from stagetrack.observations import check_frames
from stagetrack.task import Task
from stagetrack.trial import Trial, make_trial

GT_FILE = "gt_segments.json"
CLASSES_FILE = "classes.txt"
PREDICTIONS_DIR = "predictions"
HARD_SUFFIX = ".json"
SOFT_SUFFIX = ".probs.npz"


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
    database = _load_json_section(gt_path, "database")
    name_to_id = {name: class_id for class_id, name in classes.items()}
    trials = []
    for task in tasks:
        for key, video in database.items():
            if _furniture(key, gt_path) != task.dataset_task:
                continue
            where = f"{gt_path}: video {key!r}"
            if not isinstance(video, dict) or not isinstance(video.get("subset"), str):
                raise DataError(f"{where}: expected an object with a 'subset' string and an 'annotation' list")
            class_ids = _segment_class_ids(video.get("annotation"), name_to_id, where, "annotation")
            actions = task.action_index(class_ids)
            trials.append(
                make_trial(task, name=key, actions=actions, fps=task.fps, source=str(gt_path), subset=video["subset"])
            )
    return trials


def untracked_furniture(gt_path: Path, tasks: Sequence[Task]) -> dict[str, int]:
    """Furniture folder -> number of its videos in ``gt_segments.json`` that no task covers."""
    covered = {task.dataset_task for task in tasks}
    furniture = (_furniture(key, gt_path) for key in _load_json_section(gt_path, "database"))
    return dict(sorted(Counter(f for f in furniture if f not in covered).items()))


def read_predictions(
    path: Path, trials: Sequence[Trial], classes: dict[int, str] | None = None
) -> dict[str, np.ndarray]:
    """Trial name -> per-frame action indices of the task, from an official results JSON."""
    results = _load_json_section(path, "results")
    name_to_id = {name: class_id for class_id, name in (classes or builtin_classes()).items()}
    predictions = {}
    for trial in trials:
        if trial.name not in results:
            raise DataError(f"{path}: no results for scan {trial.name!r} (expected a key 'results.{trial.name}')")
        class_ids = _segment_class_ids(results[trial.name], name_to_id, f"{path}: scan {trial.name!r}", "results")
        predictions[trial.name] = check_frames(trial, trial.task.action_index(class_ids), str(path))
    return predictions


def read_probabilities(
    path: Path, trials: Sequence[Trial], classes: dict[int, str] | None = None
) -> dict[str, np.ndarray]:
    """Trial name -> (frames, n_actions) probabilities of the task's actions, from a ``.probs.npz``.

    Column 0 holds the summed probability of every class that maps to null. Rows are renormalised
    to sum to 1, which also removes the rounding of the file's float16 storage.
    """
    n_classes = len(classes or builtin_classes())
    archive = load_array(path, "class probabilities (.probs.npz)")
    probabilities = {}
    for trial in trials:
        key = trial.name.replace("/", "__")
        if key not in archive.files:
            raise DataError(f"{path}: no probabilities for scan {trial.name!r} (expected an array named {key!r})")
        probs = np.asarray(archive[key], dtype=np.float64)
        if probs.ndim != 2 or probs.shape[1] != n_classes:
            raise DataError(f"{path}: array {key!r} has shape {probs.shape}, expected (frames, {n_classes})")
        check_frames(trial, probs, str(path))
        probabilities[trial.name] = _task_probabilities(probs, trial.task, f"{path}: array {key!r}")
    return probabilities


def available_recognizers(data_dir: Path, soft: bool = False) -> list[str]:
    """Names of the recognizers with outputs in the IKEA folder (with probabilities, if ``soft``)."""
    suffix = SOFT_SUFFIX if soft else HARD_SUFFIX
    folder = _require_ikea_folder(data_dir) / PREDICTIONS_DIR
    return sorted(p.name.removesuffix(suffix) for p in folder.glob(f"*{suffix}"))


def load_recognizer(data_dir: Path, name: str, trials: Sequence[Trial], soft: bool = False) -> dict[str, np.ndarray]:
    """Trial name -> a recognizer's outputs: action indices, or probabilities if ``soft``."""
    folder = _require_ikea_folder(data_dir)
    available = available_recognizers(folder, soft)
    if name not in available:
        kind = "class probabilities" if soft else "predictions"
        raise DataError(
            f"{folder / PREDICTIONS_DIR}: no {kind} of recognizer {name!r}; "
            f"available: {', '.join(available) or 'none'}"
        )
    path = folder / PREDICTIONS_DIR / f"{name}{SOFT_SUFFIX if soft else HARD_SUFFIX}"
    reader = read_probabilities if soft else read_predictions
    return reader(path, trials, folder_classes(folder))


def _require_ikea_folder(data_dir: Path) -> Path:
    folder = find_ikea_folder(data_dir)
    if folder is None:
        raise DataError(f"{data_dir}: no IKEA ASM folder (expected {GT_FILE} here or in ikea_asm/)")
    return folder


def _load_json_section(path: Path, section: str) -> dict:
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


def _segment_class_ids(segments: object, name_to_id: dict[str, int], where: str, field: str) -> np.ndarray:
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


def _task_probabilities(probs: np.ndarray, task: Task, where: str) -> np.ndarray:
    n_classes = probs.shape[1]
    if max(task.action_ids) >= n_classes:
        raise DataError(
            f"{where}: task {task.name!r} uses class id {max(task.action_ids)}, beyond the {n_classes} columns"
        )
    # Row c of the merge matrix is the one-hot action index of class c, so null classes add up in column 0.
    merge = np.eye(task.n_actions)[task.action_index(np.arange(n_classes))]
    merged = probs @ merge
    totals = merged.sum(axis=1, keepdims=True)
    if not np.isfinite(probs).all() or (probs < 0).any() or (totals <= 0).any():
        raise DataError(f"{where}: expected finite, non-negative probabilities with a positive sum in every row")
    return merged / totals
