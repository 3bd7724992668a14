"""What the neural trackers share: parameters, fitting, online inference, per-trial state, saving.

:class:`NeuralTracker` runs a :class:`~stagetrack.nn.networks.RecurrentNet` causally, one step at
a time, with the hidden state carried over the whole trial. :class:`WindowedTracker` adds what the
paper's two networks share: training on fixed-length windows, and a second causal inference mode,
``inference="window"``, which at each frame runs the network from a zero state over the last
``window_s`` seconds of inputs (fewer at the start of a trial) and takes the last output; it costs
one pass over the window per frame.
"""

from __future__ import annotations

import inspect
import json
import os
from abc import abstractmethod
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

import stagetrack
from stagetrack.durations import FittedTask
from stagetrack.errors import COUNT, COUNT_OR_ZERO, FRACTION, POSITIVE, DataError, Range, check_ranges
from stagetrack.nn.networks import FrameRunner, RecurrentNet, state_from_lists, state_to_lists
from stagetrack.nn.store import code_digest, sidecar_path
from stagetrack.nn.sequences import carried_batches
from stagetrack.nn.training import Batch, Loss, Training, fit, new_network, window_batches
from stagetrack.nn.windows import Series, Windows, window_frames
from stagetrack.observations import InputSource, simulated_input
from stagetrack.trackers.base import Observation, Tracker
from stagetrack.trial import Trial

INFERENCE_MODES = ("stream", "window")
WINDOW_STATES = ("stream", "zero")
CHECKPOINT_FORMAT = 2


class NeuralTracker(Tracker):
    """A tracker whose step estimate comes from a :class:`~stagetrack.nn.networks.RecurrentNet`.

    Subclasses say what the network sees and predicts: ``n_inputs``, ``n_outputs``, ``n_streams``
    (how many sequences run side by side at inference), :meth:`training_trials`, ``_train``,
    ``_features`` (one step's network inputs) and ``_step_from`` (the step from its outputs).

    Learned attributes: ``model_`` (the network), ``history_`` (training loss per epoch),
    ``steps_`` (optimiser steps), ``best_epoch_`` (the epoch kept by early stopping, else None),
    ``train_seconds_`` (wall time of the training, one thread),
    ``train_names_``, ``validation_`` (what the validation trials said, if any were given).
    """

    state_fields: ClassVar[tuple[str, ...]] = ("lstm_state",)
    param_ranges: ClassVar[Mapping[str, Range]] = {"hidden": COUNT, "layers": COUNT, "fc": COUNT, "random_state": COUNT_OR_ZERO}
    #: Modules besides those of the tracker's own classes whose code its training runs; their digest
    #: is part of a saved network's key (:func:`~stagetrack.nn.store.code_digest`).
    training_modules: ClassVar[tuple[str, ...]] = (
        "stagetrack.metrics",
        "stagetrack.nn.networks",
        "stagetrack.nn.sequences",
        "stagetrack.nn.training",
        "stagetrack.nn.windows",
        "stagetrack.observations",
    )

    def __init__(self, fitted: FittedTask, hidden: int = 50, layers: int = 2, fc: int = 50, random_state: int = 0) -> None:
        """The network's size (the paper's: 2 LSTM layers of 50 units, FC 50) and the training seed."""
        super().__init__(fitted)
        self.hidden = hidden
        self.layers = layers
        self.fc = fc
        self.random_state = random_state
        check_ranges(self.name, vars(self), self.param_ranges)
        # One step's network inputs, filled in place through a numpy view: no conversion per frame.
        self._x = torch.zeros(self.n_streams, self.n_inputs)
        self._x_view = self._x.numpy()
        # No trial has started until fit() or load() gives the tracker a network (see _started).
        self._lstm_state = None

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

    def training_params(self, source: InputSource | None = None) -> dict[str, Any]:
        """The parameters that the network trained under ``source`` depends on (its model's key)."""
        unused = self.unused_params(source)
        return {k: v for k, v in self.get_params().items() if k not in self.inference_params and k not in unused}

    def unused_params(self, source: InputSource | None) -> frozenset[str]:
        """Parameters that play no part in a training under ``source``, so not in its model's key: none."""
        return frozenset()

    def training_code(self) -> str:
        """A digest of the code that trains the network: the modules of the tracker's classes and ``training_modules``."""
        own = {c.__module__ for c in type(self).__mro__ if issubclass(c, NeuralTracker)}
        return code_digest(own | set(self.training_modules))

    def inference_settings(self) -> dict[str, Any]:
        """The parameters that only change how the trained network is run."""
        return {k: getattr(self, k) for k in self.inference_params}

    # -- subclass hooks -----------------------------------------------------------------------------

    @property
    @abstractmethod
    def n_inputs(self) -> int:
        """Network inputs per stream and step."""

    @property
    @abstractmethod
    def n_outputs(self) -> int:
        """Network outputs per stream and step."""

    @property
    @abstractmethod
    def n_streams(self) -> int:
        """Sequences that the network runs side by side at inference."""

    @abstractmethod
    def training_trials(self, trials: Sequence[Trial]) -> list[Trial]:
        """The trials, among those given to :meth:`fit`, that the network learns from."""

    @abstractmethod
    def _train(self, trials: list[Trial], validation: Sequence[Trial], source: InputSource | None) -> Training:
        """A network trained on the selected trials (validation and source as given to :meth:`fit`)."""

    @abstractmethod
    def _features(self, observation: int | np.ndarray) -> torch.Tensor:
        """The network inputs ``(n_streams, n_inputs)`` of one frame's checked observation."""

    @abstractmethod
    def _step_from(self, logits: torch.Tensor) -> int:
        """The step from one step's outputs ``(n_streams, n_outputs)``; may keep feedback for the next one."""

    def _validation(self, trials: Sequence[Trial], source: InputSource | None, training: Training) -> dict[str, Any] | None:
        """What to record about the validation trials of this task once trained (None: nothing)."""
        return None

    # -- fitting ------------------------------------------------------------------------------------

    def fit(
        self, trials: Sequence[Trial], validation: Sequence[Trial] = (), source: InputSource | None = None
    ) -> NeuralTracker:
        """Train the network on the training trials it uses; ``validation`` and ``source`` as the subclass says."""
        # A fixed order makes the training depend on the set of trials only.
        selected = sorted(self.training_trials(trials), key=lambda t: (t.task.name, t.name))
        if not selected:
            raise DataError(
                f"{self.name}: none of the {len(trials)} training trials is usable for task {self.task.name!r}"
            )
        own_validation = [t for t in validation if t.task.name == self.task.name]
        training = self._train(selected, own_validation, source)
        record = {"history": training.history, "steps": training.steps, "best_epoch": training.best_epoch,
                  "seconds": training.seconds}
        self._install(training.net, record, [t.name for t in selected], None)
        self.validation_ = self._validation(own_validation, source, training) if own_validation else None
        return self

    def _install(self, net: RecurrentNet, record: dict, train_names: list[str], validation: dict | None) -> None:
        self._use(net.eval())
        self.history_ = list(record["history"])
        self.steps_ = int(record["steps"])
        self.best_epoch_ = record["best_epoch"]
        self.train_seconds_ = record.get("seconds")
        self.train_names_ = train_names
        self.validation_ = validation

    def _use(self, net: RecurrentNet) -> None:
        """Run ``net`` from now on (its weights as they are now), from a reset."""
        self.model_ = net
        self._runner = FrameRunner(net)
        self.reset()

    # -- online use ---------------------------------------------------------------------------------

    def reset(self) -> None:
        """Start a new trial: zero hidden state."""
        if not hasattr(self, "model_"):
            raise DataError(f"{self.name}: the tracker has no network yet; call fit() or load() first")
        self._lstm_state = self._runner.zero_state(self.n_streams)

    def _started(self) -> None:
        """Make sure a trial has started: before any network, reset() says in one line what is missing."""
        if self._lstm_state is None:
            self.reset()

    def update(self, observation: Observation) -> int:
        """Feed one frame; return the current step."""
        self._started()
        return self._advance(self._features(self._observation(observation)))

    def _advance(self, x: torch.Tensor) -> int:
        """Run the network one step on the inputs ``x``, carrying its state; set and return the step."""
        with torch.inference_mode():
            logits, self._lstm_state = self._runner.step(x, self._lstm_state)
            self.step_ = self._step_from(logits)
        return self.step_

    @property
    def lstm_state(self) -> list:
        """Hidden and cell state of every LSTM layer, ``[layer][h or c][stream][unit]``."""
        self._started()
        return state_to_lists(self._lstm_state)

    @lstm_state.setter
    def lstm_state(self, value: list) -> None:
        self._lstm_state = state_from_lists(value)

    # -- saving -------------------------------------------------------------------------------------

    def save(
        self,
        path: str | Path,
        *,
        data_dir: str | Path | None = None,
        split_seed: int | None = None,
        split: str | None = None,
        input_key: Any = None,
    ) -> Path:
        """Write the checkpoint (``.pt``) and its JSON description next to it; returns the checkpoint path.

        ``data_dir``, ``split_seed``, ``split`` and ``input_key`` (what of the input source the
        training read) only go into the description.
        """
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
            "steps": self.steps_,
            "best_epoch": self.best_epoch_,
            "seconds": self.train_seconds_,
            "train_names": self.train_names_,
            "validation": self.validation_,
        }
        shared = ("method", "task", "n_steps", "n_actions", "train_names", "params", "steps", "best_epoch", "seconds", "history")
        description = {key: checkpoint[key] for key in shared} | {
            "epochs": len(self.history_),
            "checkpoint": path.name,
            "data_dir": None if data_dir is None else str(data_dir),
            "split": split,
            "split_seed": split_seed,
            "input": None if input_key is None else repr(input_key),
            "random_state": self.random_state,
            "code": self.training_code(),
            "validation": self.validation_,
            "versions": {"stagetrack": stagetrack.__version__, "torch": torch.__version__, "numpy": np.__version__},
        }
        _write_atomically(path, lambda tmp: torch.save(checkpoint, tmp))
        _write_atomically(sidecar_path(path), lambda tmp: tmp.write_text(json.dumps(description, indent=2) + "\n"))
        return path

    @classmethod
    def load(cls, path: str | Path, fitted: FittedTask, **inference_settings: Any) -> NeuralTracker:
        """The tracker saved at ``path``, for ``fitted``; ``inference_settings`` may override e.g. ``inference``."""
        cls.check_inference_settings(path, inference_settings)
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
        tracker._install(net, checkpoint, checkpoint["train_names"], checkpoint["validation"])
        return tracker

    @classmethod
    def _check_compatible(cls, checkpoint: dict, fitted: FittedTask, path: Path) -> None:
        """Raise a :class:`DataError` if the saved network cannot serve ``fitted``'s task."""


class PerTaskNetwork(NeuralTracker):
    """A network for one task: one input per action, one logit per step, trained on that task's trials."""

    @property
    def n_inputs(self) -> int:
        """One input per action of the task."""
        return self.task.n_actions

    @property
    def n_outputs(self) -> int:
        """One logit per step of the task."""
        return self.task.n_steps

    @property
    def n_streams(self) -> int:
        """One sequence: the trial."""
        return 1

    def training_trials(self, trials: Sequence[Trial]) -> list[Trial]:
        """The trials of this tracker's task."""
        return [t for t in trials if t.task.name == self.task.name]

    @classmethod
    def _check_compatible(cls, checkpoint: dict, fitted: FittedTask, path: Path) -> None:
        task = fitted.task
        for field, expected in (("task", task.name), ("n_steps", task.n_steps), ("n_actions", task.n_actions)):
            if checkpoint.get(field) != expected:
                raise DataError(
                    f"{path}: checkpoint field {field!r} is {checkpoint.get(field)!r}, "
                    f"expected {expected!r}: a {cls.name} network serves only the task it was trained on"
                )


class WindowedTracker(NeuralTracker):
    """A network trained on ``window_s`` sequences of the training trials (the paper's two networks).

    ``window_state`` says how a training sequence begins. ``"zero"``: the paper's windows every
    ``stride_s``, each from a zero state (then stream inference equals window inference, and
    nothing longer than a window can be learned). ``"stream"``: every trial is cut into consecutive
    ``window_s`` chunks, trained in time order, each starting from the state in which the network
    left the previous chunk (:func:`~stagetrack.nn.sequences.carried_chunks`): training sees the
    state that stream inference carries over the whole trial. The simulated noise of the
    training input (a fraction ``noise`` of frames replaced by another action) is drawn afresh every
    epoch. The budget is ``epochs`` epochs and at least ``min_steps`` optimiser steps, so that a
    small data set (few batches per epoch) is not under-trained. With validation trials, :meth:`fit`
    records the frame accuracy on them at the training noise level (for information; nothing is
    chosen on it).
    """

    state_fields: ClassVar[tuple[str, ...]] = ("lstm_state", "window")
    param_ranges: ClassVar[Mapping[str, Range]] = {
        **NeuralTracker.param_ranges, "window_s": POSITIVE, "stride_s": POSITIVE, "noise": FRACTION, "epochs": COUNT,
        "min_steps": COUNT_OR_ZERO, "batch_size": COUNT, "lr": POSITIVE,
    }
    inference_params: ClassVar[tuple[str, ...]] = ("inference",)
    #: The training loss of the network's outputs.
    loss: ClassVar[Loss]

    def __init__(
        self,
        fitted: FittedTask,
        hidden: int = 50,
        layers: int = 2,
        fc: int = 50,
        window_s: float = 5.0,
        stride_s: float = 1.0,
        window_state: str = "zero",
        noise: float = 0.2,
        epochs: int = 15,
        min_steps: int = 1000,
        batch_size: int = 128,
        lr: float = 1e-3,
        inference: str = "stream",
        random_state: int = 0,
    ) -> None:
        """The defaults are the paper's settings for the task LSTM; subclasses may change them.

        ``min_steps=1000`` is about the paper's own budget: 15 epochs of 5 s windows every 1 s of its
        66 IKEA ASM training trials per task, 128 a batch, are ~960 optimiser steps (HA4M: ~1,450).
        """
        for parameter, value, allowed in (("inference", inference, INFERENCE_MODES), ("window_state", window_state, WINDOW_STATES)):
            if value not in allowed:
                raise DataError(f"{self.name}: parameter {parameter!r} is {value!r}, expected one of {allowed}")
        super().__init__(fitted, hidden=hidden, layers=layers, fc=fc, random_state=random_state)
        self.window_s = window_s
        self.stride_s = stride_s
        self.window_state = window_state
        self.noise = noise
        self.epochs = epochs
        self.min_steps = min_steps
        self.batch_size = batch_size
        self.lr = lr
        self.inference = inference
        check_ranges(self.name, vars(self), self.param_ranges)

    @abstractmethod
    def _epoch_series(self, trials: list[Trial], rng: np.random.Generator) -> list[Series]:
        """One epoch's training sequences (inputs with noise from ``rng``, targets, window and stride)."""

    def _train(self, trials: list[Trial], validation: Sequence[Trial], source: InputSource | None) -> Training:
        net = new_network(
            self.n_inputs, self.n_outputs, hidden=self.hidden, layers=self.layers, fc=self.fc, seed=self.random_state
        )
        if self.window_state == "zero":
            windows = lambda epoch, _: Windows.cut(self._epoch_series(trials, self._noise_rng(epoch)))  # noqa: E731
            batches = window_batches(windows, net, self.batch_size, self.random_state)
        else:
            def batches(epoch: int) -> Iterator[Batch]:
                rng = self._noise_rng(epoch)
                return carried_batches(net, self._epoch_series(trials, rng), self.batch_size, rng)
        return fit(net, batches, type(self).loss, lr=self.lr, epochs=self.epochs, min_steps=self.min_steps)

    @property
    def window_frames(self) -> int:
        """Frames in the inference window at the task's frame rate."""
        return window_frames(self.window_s, self.task.fps)

    def _window_frames(self, trial: Trial) -> tuple[int, int]:
        """The training windows' length and stride in frames of ``trial``."""
        return window_frames(self.window_s, trial.fps), window_frames(self.stride_s, trial.fps)

    def _noise_rng(self, epoch: int) -> np.random.Generator:
        """The generator of the simulated noise of one epoch's training input."""
        return np.random.default_rng([self.random_state, epoch])

    def _validation(self, trials: Sequence[Trial], source: InputSource | None, training: Training) -> dict[str, Any]:
        """Mean frame accuracy on the validation trials, fed simulated input at the training noise level."""
        accuracy = [np.mean(self.predict(simulated_input(t, self.noise, self.random_state)) == t.steps) for t in trials]
        return {"frame_accuracy": float(np.mean(accuracy)), "n_trials": len(trials), "noise": self.noise}

    # -- online use ---------------------------------------------------------------------------------

    def reset(self) -> None:
        """Start a new trial: zero hidden state, empty window."""
        super().reset()
        self._window = torch.zeros(self.n_streams, self.window_frames, self.n_inputs)
        self._n_windowed = 0

    def update(self, observation: Observation) -> int:
        """Feed one frame; return the current step."""
        if self.inference == "stream":
            return super().update(observation)
        self._started()
        with torch.inference_mode():
            logits = self._runner.window(self._push(self._features(self._observation(observation))))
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
