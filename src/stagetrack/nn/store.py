"""Saved neural trackers: a key for the training that made a model, and load-or-train by that key.

A model's key hashes what its training depended on (method, task, training trials — by name and
by a digest of their labels, so that a change of ground truth is a change of data — the training
hyper-parameters, and a digest of the code the training runs, :func:`code_digest`), so a benchmark
rerun on the same split reuses the saved model and any change of data, parameters or training code
trains a new one. Models are also looked up, read-only, in
:data:`SHIPPED_MODELS`: the networks of the synthetic default, shipped with the package so that the
out-of-the-box demo does not spend minutes training what every fresh clone would train alike.
This module does not import torch.
"""

from __future__ import annotations

import hashlib
import importlib.util
import io
import json
import tokenize
from collections.abc import Iterable, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

from stagetrack.trial import Trial

#: Networks shipped with the package (those of ``stagetrack reproduce`` on the synthetic default).
SHIPPED_MODELS = Path(__file__).resolve().parents[1] / "builtin" / "models"


def model_key(method: str, task_name: str, train_names: Sequence[str], params: dict[str, Any]) -> str:
    """A short hash of what a training depends on; the order of the trial names does not matter."""
    payload = {"method": method, "task": task_name, "train": sorted(train_names), "params": params}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def code_digest(modules: Iterable[str]) -> str:
    """A short hash of the code of these modules (by import name), blind to their comments and blank lines.

    Part of a model's key: a network saved by other training code is never loaded as if this code
    had trained it (saved networks once outlived the code that trained them, and reruns reported them).
    """
    return _digest(tuple(sorted(set(modules))))


@lru_cache(maxsize=None)
def _digest(modules: tuple[str, ...]) -> str:
    digest = hashlib.sha256()
    for name in modules:
        digest.update(name.encode() + b"\0" + _code_tokens(Path(importlib.util.find_spec(name).origin).read_text()).encode())
    return digest.hexdigest()[:16]


def _code_tokens(source: str) -> str:
    """The source's tokens but comments and line breaks inside statements, one per line."""
    skipped = (tokenize.COMMENT, tokenize.NL)
    return "\n".join(t.string for t in tokenize.generate_tokens(io.StringIO(source).readline) if t.type not in skipped)


def trial_fingerprint(trial: Trial) -> str:
    """The trial's name with a digest of its action and step labels."""
    digest = hashlib.sha256(trial.actions.tobytes() + trial.steps.tobytes()).hexdigest()[:12]
    return f"{trial.name}#{digest}"


def model_path(models_dir: str | Path, method: str, task_name: str, key: str) -> Path:
    """Where the model with this key is saved."""
    return Path(models_dir) / f"{method}__{task_name}__{key}.pt"


def sidecar_path(checkpoint: str | Path) -> Path:
    """The JSON description saved next to a checkpoint."""
    return Path(checkpoint).with_suffix(".json")


def load_or_fit(
    tracker: Any,
    trials: Sequence[Trial],
    models_dir: str | Path,
    *,
    validation: Sequence[Trial] = (),
    source: Any = None,
    data_dir: str | Path | None = None,
    split_seed: int | None = None,
    split: str | None = None,
) -> Any:
    """The saved model trained as ``tracker`` would be on ``trials``, or ``tracker`` trained and saved.

    ``tracker`` is a neural tracker (:class:`stagetrack.trackers.neural.NeuralTracker`); the returned one
    keeps its inference settings. ``source`` is the input source the tracker is fitted under
    (:meth:`~stagetrack.trackers.base.Tracker.fit`); its :meth:`input_key`, when not None, is part
    of the model's key. ``data_dir``, ``split_seed`` and ``split`` only go into a newly saved model's
    description. A model found in :data:`SHIPPED_MODELS` is loaded from there. The returned tracker's
    ``checkpoint_`` is the file it was loaded from or saved to, ``checkpoint_loaded_`` which of the two.
    """
    path, input_key = model_file(tracker, trials, models_dir, source)
    saved = saved_model(path)
    if saved is not None:
        tracker = type(tracker).load(saved, tracker.fitted, **tracker.inference_settings())
    else:
        tracker.fit(trials, validation=validation, source=source)
        tracker.save(path, data_dir=data_dir, split_seed=split_seed, split=split, input_key=input_key)
    tracker.checkpoint_, tracker.checkpoint_loaded_ = saved or path, saved is not None
    return tracker


def saved_model(path: Path) -> Path | None:
    """Where the model to be saved as ``path`` is found: there, else among the shipped ones; None if in neither."""
    return next((saved for saved in (path, SHIPPED_MODELS / path.name) if saved.exists()), None)


def model_file(tracker: Any, trials: Sequence[Trial], models_dir: str | Path, source: Any = None) -> tuple[Path, Any]:
    """Where ``tracker`` trained on ``trials`` under ``source`` is saved in ``models_dir``, and the source's input key."""
    fingerprints = [trial_fingerprint(t) for t in tracker.training_trials(trials)]
    params = tracker.training_params(source) | {"code": tracker.training_code()}
    input_key = type(tracker).input_key(source) if source is not None else None
    if input_key is not None:
        params = params | {"input": repr(input_key)}
    key = model_key(tracker.name, tracker.task.name, fingerprints, params)
    return model_path(models_dir, tracker.name, tracker.task.name, key), input_key
