"""Leave-one-trial-out evaluation of the recognizer, and training with saved checkpoints reused by key.

Each rotation trains a recognizer on every trial but one and predicts the held-out trial; the
held-out trials' predictions together are one recognizer output (out-of-fold: no trial is predicted
by a network that saw it), which the HAR benchmark then reads like any released output. With a
models folder a rerun is cheap: each rotation's checkpoint is found by its key and its held-out
predictions are kept beside it.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stagetrack.recognition.data import SkeletonTrial
from stagetrack.recognition.progress import EpochProgress
from stagetrack.recognition.recognizer import SkeletonRecognizer, fingerprint, frame_scores


def checkpoint_path(
    models_dir: Path, recognizer: SkeletonRecognizer, trials: Sequence[SkeletonTrial], validation: Sequence[SkeletonTrial] = ()
) -> Path:
    """Where the recognizer trained as ``recognizer`` on ``trials`` (stopped early on ``validation``) is saved."""
    return Path(models_dir) / f"stgcn__{recognizer.layout}__{recognizer.key(trials, validation)}.pt"


def load_or_fit(
    recognizer: SkeletonRecognizer,
    trials: Sequence[SkeletonTrial],
    classes: Mapping[int, str],
    models_dir: Path | None,
    validation: Sequence[SkeletonTrial] = (),
    data_dir: Path | None = None,
    progress: bool = True,
    notes: Mapping[str, Any] | None = None,
) -> tuple[SkeletonRecognizer, Path | None, bool]:
    """The saved recognizer trained as ``recognizer`` would be on ``trials``, or a newly trained and saved one.

    Returns the recognizer, its checkpoint path (None without ``models_dir``) and whether it was loaded.
    """
    if models_dir is None:
        return recognizer.fit(trials, classes, validation, progress), None, False
    path = checkpoint_path(models_dir, recognizer, trials, validation)
    if path.exists():
        return SkeletonRecognizer.load(path, recognizer.layout), path, True
    recognizer.fit(trials, classes, validation, progress)
    recognizer.save(path, data_dir=data_dir, trials=trials, notes=notes)
    return recognizer, path, False


@dataclass
class CrossValidation:
    """Out-of-fold probabilities by trial and one row of scores per rotation."""

    probabilities: dict[str, np.ndarray] = field(default_factory=dict)
    rotations: list[dict[str, Any]] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        """Mean accuracy and macro F1 over the rotations."""
        return {k: float(np.mean([r[k] for r in self.rotations])) for k in ("accuracy", "f1")}

    def scores(self) -> list[dict[str, Any]]:
        """One row per rotation, then their mean: the columns of :meth:`table` and of a run folder's ``results.csv``."""
        rows = [{
            "held-out trial": r["test"], "trained on": ", ".join(r["train"]), "frames": r["frames"],
            "epochs": r["epochs"], "optimiser steps": r["steps"], "frame accuracy (%)": r["accuracy"], "macro F1 (%)": r["f1"],
        } for r in self.rotations]
        mean = self.summary()
        return rows + [{"held-out trial": "mean", "frame accuracy (%)": mean["accuracy"], "macro F1 (%)": mean["f1"]}]

    def table(self) -> str:
        """The rotations and their mean as a Markdown table."""
        rows = self.scores()
        columns = list(rows[0])
        lines = [
            "| " + " | ".join(columns) + " |",
            "| " + " | ".join("---" if isinstance(rows[0][c], str) else "---:" for c in columns) + " |",
            *("| " + " | ".join(_cell(row.get(c)) for c in columns) + " |" for row in rows),
        ]
        return "\n".join(lines) + "\n"


def _cell(value: Any) -> str:
    """A score with one decimal, a count or a name as it is, nothing as an empty cell."""
    if value is None:
        return ""
    return f"{value:.1f}" if isinstance(value, float) else str(value)


def leave_one_trial_out(
    trials: Sequence[SkeletonTrial],
    classes: Mapping[int, str],
    params: Mapping[str, Any],
    models_dir: Path | None = None,
    data_dir: Path | None = None,
    progress: bool = True,
) -> CrossValidation:
    """Train on all trials but one, predict that one, for every trial in turn."""
    result = CrossValidation()
    report = EpochProgress(progress, what="leave-one-trial-out")
    for i, held_out in enumerate(trials, start=1):
        train = [t for t in trials if t is not held_out]
        report.line(f"rotation {i}/{len(trials)}: held out {held_out.name}, training on {', '.join(t.name for t in train)}")
        started = time.perf_counter()
        recognizer, path, loaded = load_or_fit(
            SkeletonRecognizer(**params), train, classes, models_dir, data_dir=data_dir, progress=progress
        )
        trained_s = time.perf_counter() - started
        started = time.perf_counter()
        probabilities = _held_out_probabilities(recognizer, path, held_out, progress)
        result.probabilities[held_out.name] = probabilities
        scores = frame_scores(held_out.labels, probabilities.argmax(axis=1))
        report.line(f"rotation {i}/{len(trials)}: frame accuracy {scores['accuracy']:.1f} %, macro F1 {scores['f1']:.1f} %")
        result.rotations.append({
            "test": held_out.name,
            "train": [t.name for t in train],
            "frames": held_out.n_frames,
            "epochs": len(recognizer.history_),
            "steps": recognizer.steps_,
            **scores,
            "checkpoint": None if path is None else str(path),
            "loaded": loaded,
            "train_seconds": round(trained_s, 1),
            "predict_seconds": round(time.perf_counter() - started, 1),
        })
    return result


def _held_out_probabilities(
    recognizer: SkeletonRecognizer, checkpoint: Path | None, held_out: SkeletonTrial, progress: bool
) -> np.ndarray:
    """The held-out trial's probabilities, kept beside the checkpoint so that a rerun does not predict again."""
    if checkpoint is None:
        return recognizer.predict_proba(held_out, progress=progress)
    digest = fingerprint(held_out).rpartition("#")[2]
    cache = checkpoint.with_name(f"{checkpoint.stem}.heldout-{digest}.npy")
    if cache.exists():
        return np.load(cache)
    probabilities = recognizer.predict_proba(held_out, progress=progress)
    np.save(cache, probabilities)
    return probabilities
