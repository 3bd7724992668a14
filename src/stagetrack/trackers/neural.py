"""What the two neural trackers share: parameters, fitting, online inference, per-trial state, saving.

Inference is causal in both modes. ``inference="stream"`` runs the network one frame at a time and
carries its hidden state over the whole trial. ``inference="window"`` matches the training: at each
frame it runs the network from a zero state over the last ``window_s`` seconds of inputs (fewer at
the start of a trial) and takes the last output; it costs one pass over the window per frame.
"""

from __future__ import annotations

import inspect
import json
import os
from abc import abstractmethod
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

import stagetrack
from stagetrack.durations import FittedTask
from stagetrack.errors import DataError
from stagetrack.nn.networks import FrameRunner, RecurrentNet, state_from_lists, state_to_lists
from stagetrack.nn.store import sidecar_path
from stagetrack.nn.training import train_network
from stagetrack.nn.windows import Windows, window_frames
from stagetrack.observations import InputSource, simulated_input
from stagetrack.trackers.base import Observation, Tracker
from stagetrack.trial import Trial

INFERENCE_MODES = ("stream", "window")
CHECKPOINT_FORMAT = 1


class NeuralTracker(Tracker):
    """A tracker whose step estimate comes from a :class:`~stagetrack.nn.networks.RecurrentNet`.

    Subclasses say what the network sees and predicts: ``n_inputs``, ``n_outputs``, ``n_streams``
    (how many sequences run side by side at inference), :meth:`training_trials`, ``_train``,
    ``_features`` (one frame's network inputs) and ``_step_from`` (the step from its outputs).
    """

    state_fields: ClassVar[tuple[str, ...]] = ("lstm_state", "window")
    #: Parameters that change how a trained network is run but not the training.
    inference_params: ClassVar[tuple[str, ...]] = ("inference",)

    def __init__(
        self,
        fitted: FittedTask,
        hidden: int = 50,
        layers: int = 2,
        fc: int = 50,
        window_s: float = 5.0,
        stride_s: float = 1.0,
        noise: float = 0.2,
        epochs: int = 15,
        batch_size: int = 128,
        lr: float = 1e-3,
        inference: str = "stream",
        random_state: int = 0,
    ) -> None:
        """The defaults are the paper's settings for the task LSTM; subclasses may change them."""
        super().__init__(fitted)
        if inference not in INFERENCE_MODES:
            raise DataError(f"{self.name}: parameter 'inference' is {inference!r}, expected one of {INFERENCE_MODES}")
        self.hidden = hidden
        self.layers = layers
        self.fc = fc
        self.window_s = window_s
        self.stride_s = stride_s
        self.noise = noise
        self.epochs = epochs
        self.batch_size = batch_size
        self.lr = lr
        self.inference = inference
        self.random_state = random_state
        # One frame's network inputs, filled in place through a numpy view: no conversion per frame.
        self._x = torch.zeros(self.n_streams, self.n_inputs)
        self._x_view = self._x.numpy()

    def __getstate__(self) -> dict[str, Any]:
        # The view and the runner share memory with tensors; pickling would part them, so rebuild them.
        return {k: v for k, v in self.__dict__.items() if k not in ("_x_view", "_runner")}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._x_view = self._x.numpy()
        if hasattr(self, "model_"):
            self._runner = FrameRunner(self.model_)

    # -- parameters -------------------------------------------------------------------------------

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters, by name."""
        names = [p for p in inspect.signature(type(self).__init__).parameters if p not in ("self", "fitted")]
        return {name: getattr(self, name) for name in names}

    def training_params(self) -> dict[str, Any]:
        """The parameters that the trained network depends on."""
        return {k: v for k, v in self.get_params().items() if k not in self.inference_params}

    def inference_settings(self) -> dict[str, Any]:
        """The parameters that only change how the trained network is run."""
        return {k: getattr(self, k) for k in self.inference_params}

    @property
    def window_frames(self) -> int:
        """Frames in the inference window at the task's frame rate."""
        return window_frames(self.window_s, self.task.fps)

    # -- subclass hooks -----------------------------------------------------------------------------

    @property
    @abstractmethod
    def n_inputs(self) -> int:
        """Network inputs per stream and frame."""

    @property
    @abstractmethod
    def n_outputs(self) -> int:
        """Network outputs per stream and frame."""

    @property
    @abstractmethod
    def n_streams(self) -> int:
        """Sequences that the network runs side by side at inference."""

    @abstractmethod
    def training_trials(self, trials: Sequence[Trial]) -> list[Trial]:
        """The trials, among those given to :meth:`fit`, that the network learns from."""

    @abstractmethod
    def _train(self, trials: list[Trial]) -> tuple[RecurrentNet, list[float]]:
        """A network trained on the selected trials, and its loss per epoch."""

    def _train_on(self, windows: Windows, loss: Callable) -> tuple[RecurrentNet, list[float]]:
        """A network of this tracker's architecture, trained on ``windows`` with its training parameters."""
        return train_network(
            windows,
            loss,
            n_inputs=self.n_inputs,
            n_outputs=self.n_outputs,
            hidden=self.hidden,
            layers=self.layers,
            fc=self.fc,
            epochs=self.epochs,
            batch_size=self.batch_size,
            lr=self.lr,
            seed=self.random_state,
        )

    @abstractmethod
    def _features(self, observation: int | np.ndarray) -> torch.Tensor:
        """The network inputs ``(n_streams, n_inputs)`` of one frame's checked observation."""

    @abstractmethod
    def _step_from(self, logits: torch.Tensor) -> int:
        """The step from one frame's outputs ``(n_streams, n_outputs)``; may keep feedback for the next frame."""

    # -- fitting ------------------------------------------------------------------------------------

    def fit(
        self, trials: Sequence[Trial], validation: Sequence[Trial] = (), source: InputSource | None = None
    ) -> NeuralTracker:
        """Train the network; with ``validation`` trials, also measure its frame accuracy on them."""
        # A fixed order makes the training depend on the set of trials only.
        selected = sorted(self.training_trials(trials), key=lambda t: (t.task.name, t.name))
        if not selected:
            raise DataError(
                f"{self.name}: none of the {len(trials)} training trials is usable for task {self.task.name!r}"
            )
        net, history = self._train(selected)
        self._install(net, history, [t.name for t in selected], None)
        if validation:
            self.validation_ = self.validate(validation)
        return self

    def validate(self, trials: Sequence[Trial]) -> dict[str, Any] | None:
        """Mean frame accuracy on the trials of this task, fed simulated input at the training noise level."""
        own = [t for t in trials if t.task.name == self.task.name]
        if not own:
            return None
        accuracy = [np.mean(self.predict(simulated_input(t, self.noise, self.random_state)) == t.steps) for t in own]
        return {"frame_accuracy": float(np.mean(accuracy)), "n_trials": len(own), "noise": self.noise}

    def _install(
        self, net: RecurrentNet, history: list[float], train_names: list[str], validation: dict | None
    ) -> None:
        self.model_ = net.eval()
        self.history_ = history
        self.train_names_ = train_names
        self.validation_ = validation
        self._runner = FrameRunner(net)
        self.reset()

    # -- online use ---------------------------------------------------------------------------------

    def reset(self) -> None:
        """Start a new trial: zero hidden state, empty window."""
        if not hasattr(self, "model_"):
            raise DataError(f"{self.name}: the tracker has no network yet; call fit() or load() first")
        self._lstm_state = self._runner.zero_state(self.n_streams)
        self._window = torch.zeros(self.n_streams, self.window_frames, self.n_inputs)
        self._n_windowed = 0

    def update(self, observation: Observation) -> int:
        """Feed one frame; return the current step."""
        with torch.inference_mode():
            x = self._features(self._observation(observation))
            if self.inference == "stream":
                logits, self._lstm_state = self._runner.step(x, self._lstm_state)
            else:
                logits = self._runner.window(self._push(x))
            self.step_ = self._step_from(logits)
            return self.step_

    def _push(self, x: torch.Tensor) -> torch.Tensor:
        """Append one frame to the window, dropping the oldest once it is full; the frames held."""
        if self._n_windowed < self._window.shape[1]:
            self._window[:, self._n_windowed] = x
            self._n_windowed += 1
        else:
            self._window[:, :-1] = self._window[:, 1:].clone()
            self._window[:, -1] = x
        return self._window[:, : self._n_windowed]

    # Per-trial state as plain nested lists, for get_state/set_state.

    @property
    def lstm_state(self) -> list:
        """Hidden and cell state of every LSTM layer, ``[layer][h or c][stream][unit]``."""
        return state_to_lists(self._lstm_state)

    @lstm_state.setter
    def lstm_state(self, value: list) -> None:
        self._lstm_state = state_from_lists(value)

    @property
    def window(self) -> list:
        """The inputs of the frames in the window, ``[stream][frame][input]``."""
        return self._window[:, : self._n_windowed].tolist()

    @window.setter
    def window(self, value: list) -> None:
        frames = torch.tensor(value, dtype=torch.float32).reshape(self.n_streams, -1, self.n_inputs)
        self._window.zero_()
        self._n_windowed = frames.shape[1]
        self._window[:, : self._n_windowed] = frames

    # -- saving -------------------------------------------------------------------------------------

    def save(
        self,
        path: str | Path,
        *,
        data_dir: str | Path | None = None,
        split_seed: int | None = None,
        split: str | None = None,
    ) -> Path:
        """Write the checkpoint (``.pt``) and its JSON description next to it; returns the checkpoint path."""
        if not hasattr(self, "model_"):
            raise DataError(f"{self.name}: nothing to save; call fit() first")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        checkpoint = {
            "format": CHECKPOINT_FORMAT,
            "method": self.name,
            "task": self.task.name,
            "n_steps": self.task.n_steps,
            "n_actions": self.task.n_actions,
            "params": self.get_params(),
            "state_dict": self.model_.state_dict(),
            "history": self.history_,
            "train_names": self.train_names_,
            "validation": self.validation_,
        }
        shared = ("method", "task", "n_steps", "n_actions", "train_names", "params", "history")
        description = {key: checkpoint[key] for key in shared} | {
            "checkpoint": path.name,
            "data_dir": None if data_dir is None else str(data_dir),
            "split": split,
            "split_seed": split_seed,
            "random_state": self.random_state,
            "validation": self.validation_,
            "versions": {"stagetrack": stagetrack.__version__, "torch": torch.__version__, "numpy": np.__version__},
        }
        _write_atomically(path, lambda tmp: torch.save(checkpoint, tmp))
        _write_atomically(sidecar_path(path), lambda tmp: tmp.write_text(json.dumps(description, indent=2) + "\n"))
        return path

    @classmethod
    def load(cls, path: str | Path, fitted: FittedTask, **inference_settings: Any) -> NeuralTracker:
        """The tracker saved at ``path``, for ``fitted``; ``inference_settings`` may override e.g. ``inference``."""
        unknown = set(inference_settings) - set(cls.inference_params)
        if unknown:
            raise DataError(f"{path}: only {cls.inference_params} can be changed on loading, not {sorted(unknown)}")
        checkpoint = _read_checkpoint(Path(path))
        for field, expected in (("format", CHECKPOINT_FORMAT), ("method", cls.name)):
            if checkpoint.get(field) != expected:
                found = checkpoint.get(field)
                raise DataError(f"{path}: checkpoint field {field!r} is {found!r}, expected {expected!r}")
        cls._check_compatible(checkpoint, fitted, Path(path))
        tracker = cls(fitted, **(checkpoint["params"] | inference_settings))
        net = RecurrentNet(
            tracker.n_inputs, tracker.n_outputs, hidden=tracker.hidden, layers=tracker.layers, fc=tracker.fc
        )
        net.load_state_dict(checkpoint["state_dict"])
        tracker._install(net, checkpoint["history"], checkpoint["train_names"], checkpoint["validation"])
        return tracker

    @classmethod
    def _check_compatible(cls, checkpoint: dict, fitted: FittedTask, path: Path) -> None:
        """Raise a :class:`DataError` if the saved network cannot serve ``fitted``'s task."""


def _read_checkpoint(path: Path) -> dict:
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except OSError as error:
        raise DataError(f"{path}: cannot read checkpoint ({error.strerror or error})") from error
    except Exception as error:  # torch raises pickle and runtime errors of several kinds for bad files
        raise DataError(f"{path}: not a stagetrack checkpoint ({type(error).__name__}: {error})") from error
    if not isinstance(checkpoint, dict):
        raise DataError(f"{path}: not a stagetrack checkpoint (expected a dict, found {type(checkpoint).__name__})")
    return checkpoint


def _write_atomically(path: Path, write: Callable[[Path], Any]) -> None:
    # Parallel benchmark workers may save the same model; readers must never see half a file.
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    write(tmp)
    os.replace(tmp, path)
