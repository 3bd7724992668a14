"""Recognizer output files: the official IKEA ASM results JSON and per-frame class probabilities.

Any recognizer's per-frame outputs are stored in the layout of IKEA ASM's released ones, for
every dataset: ``<name>.json`` (results format, per-frame top-1 merged into runs:
``{"version", "results": {"<trial>": [{"label", "score", "segment": [start, end]}]},
"external_data"}``) and ``<name>.probs.npz`` (one float array ``(frames, n_classes)`` per trial,
key = trial name with ``/`` replaced by ``__``). Columns and labels are the dataset's classes
(IKEA ASM's 33, HA4M's 13 label ids), mapped to a task's actions on reading.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from stagetrack.datasets._io import load_array
from stagetrack.datasets.ikea_asm import load_json_section, segment_class_ids
from stagetrack.errors import DataError
from stagetrack.observations import check_frames
from stagetrack.trial import Trial

HARD_SUFFIX = ".json"
SOFT_SUFFIX = ".probs.npz"


def npz_key(trial_name: str) -> str:
    """The array name of a trial in a ``.probs.npz`` file."""
    return trial_name.replace("/", "__")


def read_results(path: Path, trials: Sequence[Trial], classes: Mapping[int, str]) -> dict[str, np.ndarray]:
    """Trial name -> per-frame action indices of its task, from a results JSON."""
    results = load_json_section(path, "results")
    name_to_id = {name: class_id for class_id, name in classes.items()}
    predictions = {}
    for trial in trials:
        if trial.name not in results:
            raise DataError(f"{path}: no results for trial {trial.name!r} (expected a key 'results.{trial.name}')")
        class_ids = segment_class_ids(results[trial.name], name_to_id, f"{path}: trial {trial.name!r}", "results")
        predictions[trial.name] = check_frames(trial, trial.task.action_index(class_ids), str(path))
    return predictions


def read_probabilities(
    path: Path, trials: Sequence[Trial], n_classes: int, outside: str = "drop"
) -> dict[str, np.ndarray]:
    """Trial name -> (frames, n_actions) probabilities of its task's actions, from a ``.probs.npz``.

    ``outside`` says what becomes of the classes outside the task (:meth:`~stagetrack.task.Task.action_probabilities`).
    Rows are renormalised to sum to 1, which also removes the rounding of float16 storage.
    """
    archive = load_array(path, "class probabilities (.probs.npz)")
    probabilities = {}
    for trial in trials:
        key = npz_key(trial.name)
        if key not in archive.files:
            raise DataError(f"{path}: no probabilities for trial {trial.name!r} (expected an array named {key!r})")
        try:
            probs = np.asarray(archive[key], dtype=np.float64)
        except ValueError as error:  # strings, or an object array that would need pickle
            raise DataError(f"{path}: array {key!r} is not numbers ({error})") from None
        if probs.ndim != 2 or probs.shape[1] != n_classes:
            raise DataError(f"{path}: array {key!r} has shape {probs.shape}, expected (frames, {n_classes})")
        check_frames(trial, probs, str(path))
        probabilities[trial.name] = trial.task.action_probabilities(probs, outside, f"{path}: array {key!r}")
    return probabilities


def trials_in_file(path: Path) -> set[str]:
    """Names of the trials a results JSON or ``.probs.npz`` file holds outputs for."""
    if str(path).endswith(SOFT_SUFFIX):
        return {key.replace("__", "/") for key in load_array(path, "class probabilities (.probs.npz)").files}
    return set(load_json_section(path, "results"))


def write_outputs(
    folder: Path, name: str, probabilities: Mapping[str, np.ndarray], classes: Mapping[int, str], details: str = ""
) -> tuple[Path, Path]:
    """Write per-frame class probabilities as ``<name>.probs.npz`` and their top-1 as ``<name>.json``.

    ``probabilities`` maps a trial name to a ``(frames, n_classes)`` array whose column ``c`` is
    class id ``c`` of ``classes``. Returns the two paths.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ids = sorted(classes)
    if ids != list(range(len(ids))):
        raise DataError(f"{name}: class ids must be 0..{len(ids) - 1} to index probability columns, got {ids}")
    results = {}
    for trial, probs in probabilities.items():
        if probs.ndim != 2 or probs.shape[1] != len(ids):
            raise DataError(f"{name}: trial {trial!r} has probabilities of shape {probs.shape}, expected (frames, {len(ids)})")
        results[trial] = _top1_runs(probs, classes)
    soft = folder / f"{name}{SOFT_SUFFIX}"
    np.savez_compressed(soft, **{npz_key(t): p.astype(np.float16) for t, p in probabilities.items()})
    hard = folder / f"{name}{HARD_SUFFIX}"
    document = {"version": "VERSION 1.3", "results": results, "external_data": {"details": details}}
    hard.write_text(json.dumps(document) + "\n")
    return hard, soft


def _top1_runs(probs: np.ndarray, classes: Mapping[int, str]) -> list[dict]:
    """The results-format runs of equal top-1 classes, each scored by its mean top-1 probability."""
    top = probs.argmax(axis=1)
    change = np.flatnonzero(np.diff(top)) + 1
    starts, ends = np.r_[0, change], np.r_[change, len(top)]
    best = probs[np.arange(len(top)), top]
    return [
        {"label": classes[int(top[s])], "score": round(float(best[s:e].mean()), 4), "segment": [int(s), int(e)]}
        for s, e in zip(starts, ends)
    ]
