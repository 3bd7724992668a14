"""The skeleton action recognizer: an ST-GCN over windows of normalised skeletons, trained on labelled trials.

At every frame ``t`` of a recording it classifies the window of ``window_s`` seconds that ends at
``t`` (``causal=True``, online: nothing after ``t`` is read) or is centred on ``t`` (``causal=False``,
an offline reference), sampled at the network's own frame rate ``fps``; the window's class
probabilities are the recognizer's output at ``t``. Training draws windows at random frames of
the training trials, one per ``stride_s`` seconds of recording per epoch, each labelled with the
class of its anchor frame ``t``: uniformly, or (``balance=True``) with probability inversely
proportional to the frequency of its class, so rare actions are seen as often as common ones.
SGD with Nesterov momentum, weight decay and a step decay of the learning rate (the reference
implementation's recipe), or Adam. Augmentation (on by default): a random rotation, scale and
shift per window and a random speed (temporal jitter). With validation trials, training stops
early when their frame macro F1 has not improved for ``patience`` epochs, and the best epoch's
weights are kept.
"""

from __future__ import annotations

import copy
import hashlib
import inspect
import json
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
import torch.nn.functional as F
from sklearn.metrics import f1_score

import stagetrack
from stagetrack.errors import BELOW_ONE, COUNT, COUNT_OR_ZERO, FRACTION, NON_NEGATIVE, POSITIVE, DataError, Range, check_ranges
from stagetrack.nn.stgcn import STGCN, scaled_blocks
from stagetrack.nn.store import code_digest, model_key, sidecar_path
from stagetrack.nn.training import one_thread
from stagetrack.recognition.data import SkeletonTrial
from stagetrack.recognition.progress import EpochProgress
from stagetrack.recognition.windows import WindowSource, augment, frame_offsets
from stagetrack.skeletons import Layout, get_layout, normalised_features, spatial_adjacency
from stagetrack.trackers.neural import _read_checkpoint, _write_atomically

KIND = "stgcn-recognizer"
CHECKPOINT_FORMAT = 1
OPTIMIZERS = ("sgd", "adam")
PREDICT_BATCH = 32
#: Modules whose code the training runs; their digest is part of a saved network's key
#: (:func:`~stagetrack.nn.store.code_digest`), so no saved network outlives the code that trained it.
TRAINING_MODULES = (
    "stagetrack.nn.stgcn",
    "stagetrack.nn.training",
    "stagetrack.recognition.recognizer",
    "stagetrack.recognition.windows",
    "stagetrack.skeletons.graph",
    "stagetrack.skeletons.layouts",
    "stagetrack.skeletons.sequence",
)


_RANGES = {
    "window_s": POSITIVE, "fps": POSITIVE, "stride_s": POSITIVE, "width": POSITIVE, "lr": POSITIVE,
    "dropout": BELOW_ONE, "momentum": BELOW_ONE, "weight_decay": NON_NEGATIVE,
    "lr_steps": Range(lambda v: isinstance(v, (list, tuple)) and all(POSITIVE.holds(f) and f < 1 for f in v),
                      "a list of fractions of the epochs, each in (0, 1)"),
    "epochs": COUNT, "batch_size": COUNT, "patience": COUNT,
    "rotation_deg": NON_NEGATIVE, "scale": BELOW_ONE, "shift": NON_NEGATIVE, "speed": BELOW_ONE,
    "random_state": COUNT_OR_ZERO,
    "min_confidence": Range(lambda v: v is None or FRACTION.holds(v), "null or a number in [0, 1]"),
}


class SkeletonRecognizer:
    """ST-GCN recognizer of per-frame action classes from skeletons of one layout.

    The defaults are the paper's (§IV-B: 3 s windows, batch 64, base learning rate 0.1, 50 epochs)
    and the reference implementation's (SGD, momentum 0.9, Nesterov, weight decay 1e-4, learning
    rate x 0.1 at 60 % and 80 % of the epochs here; dropout 0.5; rotation within 10°, scale and
    shift within 10 %, as its ``random_move``). ``fps`` is the network's frame rate (15: every
    second frame of a 30 fps camera); ``width`` scales every block's channels (1 = the paper's
    64-128-256).
    """

    #: What each numeric parameter must satisfy (checked by the constructor, listed by ``har params``).
    param_ranges: ClassVar[Mapping[str, Range]] = _RANGES

    def __init__(
        self,
        layout: str = "ha4m-upskel",
        window_s: float = 3.0,
        fps: float = 15.0,
        causal: bool = True,
        width: float = 1.0,
        dropout: float = 0.5,
        edge_importance: bool = True,
        optimizer: str = "sgd",
        lr: float = 0.1,
        momentum: float = 0.9,
        weight_decay: float = 1e-4,
        lr_steps: tuple[float, ...] = (0.6, 0.8),
        epochs: int = 50,
        batch_size: int = 64,
        stride_s: float = 0.5,
        balance: bool = True,
        augment: bool = True,
        rotation_deg: float = 10.0,
        scale: float = 0.1,
        shift: float = 0.1,
        speed: float = 0.2,
        patience: int = 10,
        min_confidence: float | None = None,
        random_state: int = 0,
    ) -> None:
        if optimizer not in OPTIMIZERS:
            raise DataError(f"recognizer: optimizer {optimizer!r}, expected one of {', '.join(OPTIMIZERS)}")
        self.layout = layout
        self.window_s = window_s
        self.fps = fps
        self.causal = causal
        self.width = width
        self.dropout = dropout
        self.edge_importance = edge_importance
        self.optimizer = optimizer
        self.lr = lr
        self.momentum = momentum
        self.weight_decay = weight_decay
        self.lr_steps = tuple(lr_steps) if isinstance(lr_steps, (list, tuple)) else lr_steps
        self.epochs = epochs
        self.batch_size = batch_size
        self.stride_s = stride_s
        self.balance = balance
        self.augment = augment
        self.rotation_deg = rotation_deg
        self.scale = scale
        self.shift = shift
        self.speed = speed
        self.patience = patience
        self.min_confidence = min_confidence
        self.random_state = random_state
        check_ranges("recognizer", vars(self), self.param_ranges)
        self.skeleton_layout: Layout = get_layout(layout)

    # -- parameters -------------------------------------------------------------------------------

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters, by name (JSON values)."""
        names = [p for p in inspect.signature(type(self).__init__).parameters if p != "self"]
        return {name: (list(v) if isinstance(v := getattr(self, name), tuple) else v) for name in names}

    @property
    def window_frames(self) -> int:
        """Frames in a window at the network's frame rate."""
        return max(1, round(self.window_s * self.fps))

    def offsets(self, trial_fps: float) -> np.ndarray:
        """Offsets of a window's frames from its anchor, in frames of a recording at ``trial_fps``."""
        return frame_offsets(self.window_frames, trial_fps / self.fps, self.causal)

    def key(self, trials: Sequence[SkeletonTrial], validation: Sequence[SkeletonTrial] = ()) -> str:
        """A short hash of the training and validation trials (names and contents), the parameters and the training code."""
        params = self.get_params() | {"code": code_digest(TRAINING_MODULES)}
        if validation:
            # Early stopping makes the network depend on the validation trials too.
            params = params | {"validation": sorted(fingerprint(t) for t in validation)}
        return model_key(KIND, self.layout, [fingerprint(t) for t in trials], params)

    # -- fitting ------------------------------------------------------------------------------------

    def fit(
        self,
        trials: Sequence[SkeletonTrial],
        classes: Mapping[int, str],
        validation: Sequence[SkeletonTrial] = (),
        progress: bool = True,
    ) -> SkeletonRecognizer:
        """Train a new network on the labelled ``trials``; ``classes`` maps class id (0..n-1) to name."""
        ids = sorted(classes)
        if not trials or ids != list(range(len(ids))):
            raise DataError(f"recognizer: needs training trials and class ids 0..n-1 (got {len(trials)} trials, ids {ids})")
        for trial in [*trials, *validation]:
            _check_labels(trial, len(ids))
        self.classes_ = {int(i): classes[i] for i in ids}
        self.train_names_ = [t.name for t in trials]
        with torch.random.fork_rng(devices=[]), one_thread():
            torch.manual_seed(self.random_state)
            self.model_ = self._new_network()
            self.history_, self.steps_, self.validation_ = self._train(trials, validation, progress)
        self.model_.eval()
        return self

    def _new_network(self) -> STGCN:
        return STGCN(
            self.skeleton_layout.n_channels,
            len(self.classes_),
            spatial_adjacency(self.skeleton_layout),
            blocks=scaled_blocks(self.width),
            dropout=self.dropout,
            edge_importance=self.edge_importance,
        )

    def _train(
        self, trials: Sequence[SkeletonTrial], validation: Sequence[SkeletonTrial], progress: bool
    ) -> tuple[list[dict], int, dict | None]:
        rng = np.random.default_rng(self.random_state)
        source = WindowSource.stack([self._features(t) for t in trials])
        trial_of = np.repeat(np.arange(len(trials)), source.lengths)
        frame_of = np.concatenate([np.arange(n) for n in source.lengths])
        labels = np.concatenate([t.labels for t in trials])
        weights = _sampling_weights(labels, len(self.classes_), self.balance)
        per_epoch = max(1, round(sum(t.n_frames / (self.stride_s * t.fps) for t in trials)))
        batches = math.ceil(per_epoch / self.batch_size)
        net = self.model_
        optimiser, schedule = self._optimiser(net)
        history, steps, best = [], 0, None
        with EpochProgress(progress, what="st-gcn") as bar:
            for epoch in range(1, self.epochs + 1):
                started = time.perf_counter()
                net.train()
                drawn = rng.choice(len(labels), size=per_epoch, p=weights)
                bar.epoch(f"epoch {epoch}/{self.epochs}", batches)
                total = 0.0
                for batch in np.array_split(drawn, batches):
                    x = self._training_windows(source, trials, trial_of[batch], frame_of[batch], rng)
                    loss = _step(net, optimiser, x, torch.from_numpy(labels[batch]))
                    total += loss * len(batch)
                    steps += 1
                    bar.advance(f"loss {loss:.3f}")
                schedule.step()
                record = {"epoch": epoch, "steps": steps, "loss": total / per_epoch, "lr": optimiser.param_groups[0]["lr"]}
                if validation:
                    record |= self._validate(validation)
                record["seconds"] = round(time.perf_counter() - started, 2)
                history.append(record)
                bar.line(_epoch_summary(record, per_epoch))
                if validation and (best is None or record["val_f1"] > best[0]["val_f1"]):
                    best = (record, copy.deepcopy(net.state_dict()))
                if validation and epoch - best[0]["epoch"] >= self.patience:
                    bar.line(f"early stop: no better validation F1 for {self.patience} epochs")
                    break
        if best is None:
            return history, steps, None
        net.load_state_dict(best[1])
        chosen = {k: best[0][k] for k in ("epoch", "steps", "val_accuracy", "val_f1")}
        return history, steps, chosen | {"n_trials": len(validation), "trials": [t.name for t in validation]}

    def _optimiser(self, net: STGCN) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LRScheduler]:
        if self.optimizer == "sgd":
            optimiser = torch.optim.SGD(
                net.parameters(), lr=self.lr, momentum=self.momentum, nesterov=self.momentum > 0,
                weight_decay=self.weight_decay,
            )
        else:
            optimiser = torch.optim.Adam(net.parameters(), lr=self.lr, weight_decay=self.weight_decay)
        milestones = sorted({max(1, round(f * self.epochs)) for f in self.lr_steps})
        return optimiser, torch.optim.lr_scheduler.MultiStepLR(optimiser, milestones, gamma=0.1)

    def _training_windows(
        self, source: WindowSource, trials: Sequence[SkeletonTrial], trial: np.ndarray, frame: np.ndarray,
        rng: np.random.Generator,
    ) -> torch.Tensor:
        fps = np.array([trials[i].fps for i in trial])
        # Offsets in network frames, stretched per window to the trial's frames (and by the jitter).
        speed = fps / self.fps
        if self.augment:
            speed = speed * rng.uniform(1 - self.speed, 1 + self.speed, len(trial))
        x = source.gather(trial, frame, frame_offsets(self.window_frames, 1.0, self.causal), speed)
        if self.augment:
            x = augment(x, self.skeleton_layout.dims, rng, self.rotation_deg, self.scale, self.shift)
        return x

    def _validate(self, trials: Sequence[SkeletonTrial]) -> dict[str, float]:
        """Frame accuracy and macro F1 on the validation trials, at one frame per ``stride_s``."""
        truth, predicted = [], []
        for trial in trials:
            frames = np.arange(0, trial.n_frames, max(1, round(self.stride_s * trial.fps)))
            truth.append(trial.labels[frames])
            predicted.append(self.predict_proba(trial, frames=frames).argmax(axis=1))
        scores = frame_scores(np.concatenate(truth), np.concatenate(predicted))
        return {"val_accuracy": scores["accuracy"], "val_f1": scores["f1"]}

    def _features(self, trial: SkeletonTrial) -> np.ndarray:
        return normalised_features(trial.skeleton, self.skeleton_layout, self.min_confidence)

    # -- prediction ---------------------------------------------------------------------------------

    def predict_proba(
        self, trial: SkeletonTrial, frames: np.ndarray | None = None, progress: bool = False
    ) -> np.ndarray:
        """Class probabilities ``(frames, n_classes)`` at every frame of ``trial`` (or at ``frames``)."""
        self._check_fitted()
        source = WindowSource.stack([self._features(trial)])
        anchors = np.arange(trial.n_frames) if frames is None else np.asarray(frames)
        offsets = self.offsets(trial.fps)
        batches = np.array_split(anchors, max(1, math.ceil(len(anchors) / PREDICT_BATCH)))
        self.model_.eval()
        out = []
        with torch.inference_mode(), one_thread(), EpochProgress(progress, what="st-gcn") as bar:
            bar.epoch(f"predicting {trial.name}", len(batches))
            for batch in batches:
                x = source.gather(np.zeros(len(batch), np.int64), batch, offsets)
                out.append(torch.softmax(self.model_(x), dim=1).numpy())
                bar.advance()
        return np.concatenate(out).astype(np.float64)

    def _check_fitted(self) -> None:
        if not hasattr(self, "model_"):
            raise DataError("recognizer: no network yet; call fit() or load() first")

    # -- saving -------------------------------------------------------------------------------------

    def save(
        self,
        path: str | Path,
        data_dir: str | Path | None = None,
        trials: Sequence[SkeletonTrial] = (),
        notes: Mapping[str, Any] | None = None,
    ) -> Path:
        """Write the checkpoint (``.pt``) and its JSON description beside it; returns the checkpoint path.

        ``trials`` (the training trials) add a digest of each to the description; ``notes`` (JSON
        values, e.g. the split) are added to it as they are.
        """
        self._check_fitted()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        checkpoint = {
            "format": CHECKPOINT_FORMAT,
            "kind": KIND,
            "layout": self.layout,
            "joints": list(self.skeleton_layout.joints),
            "classes": {str(k): v for k, v in self.classes_.items()},
            "params": self.get_params(),
            "train_names": self.train_names_,
            "history": self.history_,
            "steps": self.steps_,
            "validation": self.validation_,
            "state_dict": self.model_.state_dict(),
        }
        description = {k: v for k, v in checkpoint.items() if k != "state_dict"} | {
            "checkpoint": path.name,
            "data_dir": None if data_dir is None else str(data_dir),
            "trained_on": [fingerprint(t) for t in trials] or self.train_names_,
            "epochs_run": len(self.history_),
            "code": code_digest(TRAINING_MODULES),
            "versions": {"stagetrack": stagetrack.__version__, "torch": torch.__version__, "numpy": np.__version__},
        } | dict(notes or {})
        _write_atomically(path, lambda tmp: torch.save(checkpoint, tmp))
        _write_atomically(sidecar_path(path), lambda tmp: tmp.write_text(json.dumps(description, indent=2) + "\n"))
        return path

    @classmethod
    def load(cls, path: str | Path, layout: str | None = None) -> SkeletonRecognizer:
        """The recognizer saved at ``path``; with ``layout``, a clear error if it was trained on another."""
        path = Path(path)
        checkpoint = _read_checkpoint(path)
        for field, expected in (("format", CHECKPOINT_FORMAT), ("kind", KIND)):
            if checkpoint.get(field) != expected:
                raise DataError(f"{path}: checkpoint field {field!r} is {checkpoint.get(field)!r}, expected {expected!r}")
        saved = get_layout(checkpoint["layout"])
        if layout is not None and layout != saved.name:
            wanted = get_layout(layout)
            raise DataError(
                f"{path}: the recognizer was trained on layout {saved.name!r} ({saved.n_joints} joints), "
                f"not {wanted.name!r} ({wanted.n_joints} joints)"
            )
        if list(saved.joints) != checkpoint["joints"]:
            raise DataError(f"{path}: layout {saved.name!r} has changed since this checkpoint was saved")
        params = checkpoint["params"] | {"lr_steps": tuple(checkpoint["params"]["lr_steps"])}
        recognizer = cls(**params)
        recognizer.classes_ = {int(k): v for k, v in checkpoint["classes"].items()}
        recognizer.model_ = recognizer._new_network()
        recognizer.model_.load_state_dict(checkpoint["state_dict"])
        recognizer.model_.eval()
        recognizer.train_names_ = checkpoint["train_names"]
        recognizer.history_ = checkpoint["history"]
        recognizer.steps_ = checkpoint["steps"]
        recognizer.validation_ = checkpoint["validation"]
        return recognizer


def _step(net: STGCN, optimiser: torch.optim.Optimizer, x: torch.Tensor, y: torch.Tensor) -> float:
    """One optimiser step on a batch; its mean cross-entropy."""
    loss = F.cross_entropy(net(x), y)
    optimiser.zero_grad()
    loss.backward()
    optimiser.step()
    return loss.item()


def frame_scores(truth: np.ndarray, predicted: np.ndarray) -> dict[str, float]:
    """Frame accuracy and macro F1 (percent) over the classes present in the truth or the prediction."""
    return {
        "accuracy": 100.0 * float(np.mean(truth == predicted)),
        "f1": 100.0 * float(f1_score(truth, predicted, average="macro", zero_division=0)),
    }


def _sampling_weights(labels: np.ndarray, n_classes: int, balance: bool) -> np.ndarray:
    """Probability of drawing each frame as a window's anchor: uniform, or equal per class present."""
    if not balance:
        return np.full(len(labels), 1.0 / len(labels))
    counts = np.bincount(labels, minlength=n_classes)
    weights = 1.0 / counts[labels]
    return weights / weights.sum()


def _check_labels(trial: SkeletonTrial, n_classes: int) -> None:
    if trial.labels is None or len(trial.labels) != trial.n_frames:
        raise DataError(f"{trial.skeleton.source or trial.name}: trial {trial.name!r} needs one class label per frame")
    if trial.labels.min() < 0 or trial.labels.max() >= n_classes:
        raise DataError(f"{trial.name}: class ids {trial.labels.min()}..{trial.labels.max()}, expected 0..{n_classes - 1}")


def fingerprint(trial: SkeletonTrial) -> str:
    """The trial's name with a digest of its labels and skeleton."""
    digest = hashlib.sha256(np.ascontiguousarray(trial.skeleton.positions).tobytes())
    if trial.labels is not None:
        digest.update(np.ascontiguousarray(trial.labels).tobytes())
    return f"{trial.name}#{digest.hexdigest()[:12]}"


def _epoch_summary(record: dict, windows: int) -> str:
    text = f"epoch {record['epoch']}: {windows} windows, {record['steps']} steps so far, loss {record['loss']:.3f}"
    if "val_f1" in record:
        text += f", validation accuracy {record['val_accuracy']:.1f} % F1 {record['val_f1']:.1f} %"
    return text + f" ({record['seconds']:.0f} s)"
