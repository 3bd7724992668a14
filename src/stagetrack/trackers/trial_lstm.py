"""A recurrent tracker trained on whole trials: it carries the count of repeated steps over the trial.

Not one of the paper's methods. The paper's task LSTM (:mod:`stagetrack.trackers.task_lstm`) learns
from 5 s windows, in which the first and the fourth leg of a Lack table look the same; this network
is trained by backpropagation through whole trials, so its hidden state learns to hold where in the
task the worker is. To keep whole trials short (a few hundred steps) it runs at a reduced input rate,
``rate_hz``: every block of ``round(fps / rate_hz)`` frames it is fed the mean of the block's one-hot
actions (or probability vectors), and its estimate is held until the next block ends (see
:mod:`stagetrack.nn.sequences`); that is causal, at most a block behind. With ``early_confidence``
it may move on within a block, when the network fed the block so far is confident enough.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterator, Sequence
from typing import Any, Callable, ClassVar

import numpy as np
import torch

from stagetrack.datasets.synthetic import calibrate, draw_trial
from stagetrack.durations import FittedTask
from stagetrack.errors import COUNT, COUNT_OR_ZERO, FRACTION, POSITIVE, PROBABILITY, Range, check_ranges
from stagetrack.metrics import macro_f1
from stagetrack.nn.networks import RecurrentNet
from stagetrack.nn.sequences import block_frames, block_means, block_targets, frame_estimates, padded_batch
from stagetrack.nn.training import Batch, Training, best_restart, fit, masked_cross_entropy, new_network
from stagetrack.observations import InputSource, RecognizerOutputs, SimulatedNoise, add_noise, simulated_input
from stagetrack.trackers.base import Observation
from stagetrack.trackers.evidence import VectorBank, fit_evidence, top_actions
from stagetrack.trackers.neural import PerTaskNetwork
from stagetrack.trial import Trial

#: Noise levels of the simulated input on which validation trials score a network (the benchmark's).
VALIDATION_NOISE = (0.0, 0.1, 0.2, 0.3, 0.5)
#: Restart k > 0 starts its network from seed ``random_state + k * RESTART_SEED_STEP``: a prime far
#: from the small seeds one passes as ``random_state``, so a restart does not repeat another seed's network.
RESTART_SEED_STEP = 7919


_RANGES = {
    **PerTaskNetwork.param_ranges,
    "rate_hz": POSITIVE, "noise_max": FRACTION, "recognizer_share": FRACTION, "max_epochs": COUNT, "batch_size": COUNT,
    "lr": POSITIVE, "eval_every": COUNT, "sampled_trials": COUNT_OR_ZERO, "restarts": COUNT,
    "early_confidence": Range(lambda v: v is None or PROBABILITY.holds(v), "null or a number in (0, 1]"),
}


class TrialLSTM(PerTaskNetwork):
    """One network per task over whole trials, at a reduced input rate, with early stopping on validation.

    Network: the paper's size (2 LSTM layers of ``hidden`` units, a ReLU layer of ``fc`` units,
    logits over the task's steps), fed one block mean per ``1 / rate_hz`` seconds.

    Training: every training trial of the task, whole, ``batch_size`` trials per Adam step,
    cross-entropy against the step at the last frame of every block, gradient norm clipped at 1,
    the learning rate annealed from ``lr`` to 0 along a half cosine over ``max_epochs`` epochs.
    Every epoch each trial's input is drawn afresh: its ideal actions (the action of its
    ground-truth step) with noise at a level drawn uniformly from ``[0, noise_max]``, or, when the
    input source is a recognizer that has outputs for the trial, with probability
    ``recognizer_share`` the recognizer's own outputs of that trial (one-hot top-1 or its
    probabilities, as the source gives them). ``sampled_trials`` more trials join every epoch,
    drawn afresh from a model of the training trials and of their input (:meth:`_trial_sampler`):
    ten real trials show few of the ways workers pace and skip steps, and few of a recognizer's
    mistakes; the model draws as many as wanted. The network is scored every ``eval_every`` epochs on
    the task's validation trials (macro F1 on the recognizer's outputs in a recognizer run, else on
    simulated input at the levels of :data:`VALIDATION_NOISE`); after ``max_epochs`` epochs the
    weights of the best evaluation are kept (early stopping). Without validation trials, the last.
    With ``restarts`` k > 1, k networks are trained so, each from its own seed (its weights and its
    draws of the training input), and the one with the best validation score is kept; without
    validation trials there is nothing to choose by, and only the first is trained.
    The defaults were chosen on validation trials; ``sampled_trials``, ``restarts``, ``eval_every``
    and ``early_confidence`` on held-out development folds of the trials in no test set (README,
    "Learned trackers").

    Online, the estimate is held from the end of one block to the end of the next, so it lags a
    step change by up to a block. With ``early_confidence`` p, at every frame inside a block the
    network is also fed the mean of the block's frames so far, from the state of the last complete
    block (which this does not change), and its most probable step becomes the estimate when its
    probability is at least p; otherwise the last block's estimate holds (``None``: always). It only
    changes how a trained network is run (an inference parameter, not in a saved network's key).

    :meth:`input_key`: one network serves every noise level; a recognizer run trains one network
    per recognizer and kind of output (top-1 or probabilities).
    """

    name = "trial-lstm"
    state_fields: ClassVar[tuple[str, ...]] = ("lstm_state", "block_sum", "block_count", "block_step")
    param_ranges = _RANGES
    inference_params: ClassVar[tuple[str, ...]] = ("early_confidence",)
    training_modules = (*PerTaskNetwork.training_modules, "stagetrack.datasets.synthetic", "stagetrack.trackers.evidence")

    def __init__(
        self,
        fitted: FittedTask,
        hidden: int = 50,
        layers: int = 2,
        fc: int = 50,
        rate_hz: float = 10.0,
        noise_max: float = 0.6,
        recognizer_share: float = 0.5,
        max_epochs: int = 200,
        batch_size: int = 2,
        lr: float = 3e-3,
        eval_every: int = 1,
        random_state: int = 0,
        sampled_trials: int = 10,
        restarts: int = 1,
        early_confidence: float | None = 0.8,
    ) -> None:
        super().__init__(fitted, hidden=hidden, layers=layers, fc=fc, random_state=random_state)
        self.rate_hz = rate_hz
        self.noise_max = noise_max
        self.recognizer_share = recognizer_share
        self.max_epochs = max_epochs
        self.batch_size = batch_size
        self.lr = lr
        self.eval_every = eval_every
        self.sampled_trials = sampled_trials
        self.restarts = restarts
        self.early_confidence = early_confidence
        check_ranges(self.name, vars(self), self.param_ranges)
        self.block = block_frames(fitted.task.fps, rate_hz)

    @classmethod
    def input_key(cls, source: InputSource) -> Hashable | None:
        """None for simulated noise (one network for every level); the recognizer and its kind of output otherwise."""
        return None if isinstance(source, SimulatedNoise) else source.key

    def unused_params(self, source: InputSource | None) -> frozenset[str]:
        """``sampled_trials`` at 0, ``restarts`` at 1: without them the training is as before either existed.

        So each enters the key of a model only where it changed the training, and every network
        trained without it keeps the key it had before the parameter existed.
        """
        unused = set() if self.sampled_trials > 0 else {"sampled_trials"}
        return frozenset(unused | ({"restarts"} if self.restarts == 1 else set()))

    # -- training -----------------------------------------------------------------------------------

    def _train(self, trials: list[Trial], validation: Sequence[Trial], source: InputSource | None) -> Training:
        # The training input and the scorer are prepared once and shared by every restart.
        batches = self._epoch_batches(trials, source)
        validate = self._scorer(validation, source) if validation else None
        restarts = self.restarts if validation else 1
        return best_restart([self._train_restart(k, batches, validate) for k in range(restarts)])

    def _train_restart(
        self, k: int, batches: Callable[[int, int], Iterator[Batch]], validate: Callable[[RecurrentNet], float] | None
    ) -> Training:
        """Restart ``k``'s network; restart 0 draws from ``random_state`` alone, as without restarts."""
        net = new_network(
            self.n_inputs, self.n_outputs, hidden=self.hidden, layers=self.layers, fc=self.fc,
            seed=self.random_state + k * RESTART_SEED_STEP,
        )
        return fit(
            net, lambda epoch: batches(epoch, k), masked_cross_entropy, lr=self.lr, epochs=self.max_epochs,
            max_epochs=self.max_epochs, clip=1.0, anneal=True, validate=validate, eval_every=self.eval_every,
        )

    def _epoch_batches(self, trials: list[Trial], source: InputSource | None) -> Callable[[int, int], Iterator[Batch]]:
        """The batches of an epoch of restart k, ``batches(epoch, k)``, each trial's input drawn afresh."""
        recognizer = source if isinstance(source, RecognizerOutputs) else None
        targets = [block_targets(t.steps, self.block) for t in trials]
        outputs_of = {i: recognizer.observations(t) for i, t in enumerate(trials)
                      if recognizer is not None and recognizer.covers(t)}
        recognized = {i: self._block_inputs(o) for i, o in outputs_of.items()}
        sample = self._trial_sampler(trials, outputs_of) if self.sampled_trials > 0 else None

        def batches(epoch: int, k: int) -> Iterator[Batch]:
            rng = np.random.default_rng([self.random_state, epoch, k] if k else [self.random_state, epoch])
            n = len(trials) + self.sampled_trials
            order = rng.permutation(n)
            for chunk in np.array_split(order, -(-n // self.batch_size)):
                inputs, outputs = [], []
                for i in chunk:
                    if i >= len(trials):
                        steps, actions = sample(rng)
                        inputs.append(self._block_inputs(actions))
                        outputs.append(block_targets(steps, self.block))
                        continue
                    if i in recognized and rng.random() < self.recognizer_share:
                        inputs.append(recognized[i])
                    else:
                        inputs.append(self._block_inputs(self._noisy_input(trials[i].ideal_actions, rng)))
                    outputs.append(targets[i])
                yield padded_batch(inputs, outputs)

        return batches

    def _trial_sampler(
        self, trials: list[Trial], outputs_of: dict[int, np.ndarray]
    ) -> Callable[[np.random.Generator], tuple[np.ndarray, np.ndarray]]:
        """Draws of a trial's steps and of its input from a model of the training trials.

        The steps of a trial are drawn from a profile calibrated on the training trials
        (durations, skips, pauses), its input as :meth:`_sampled_input` says.
        """
        profile = calibrate(self.task, trials)
        input_of = self._sampled_input(trials, outputs_of)

        def sample(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
            trial = draw_trial(self.task, profile, rng, "sampled")
            return trial.steps, input_of(trial, rng)

        return sample

    def _sampled_input(
        self, trials: list[Trial], outputs_of: dict[int, np.ndarray]
    ) -> Callable[[Trial, np.random.Generator], np.ndarray]:
        """How a sampled trial's input is drawn from its steps.

        Where the run's recognizer has outputs of training trials (``outputs_of[i]`` of trial i):
        its most probable actions from the recognizer's confusions and persistence counted on those
        outputs (the evidence model of ``hsmm``), and, in a run on probability vectors, the vectors
        from the recognizer's own (:class:`~stagetrack.trackers.evidence.VectorBank`); else, as for
        a real trial, its ideal actions with simulated noise at a level drawn from ``[0, noise_max]``.
        """
        if not outputs_of:
            return lambda trial, rng: self._noisy_input(trial.ideal_actions, rng)
        covered = [trials[i] for i in outputs_of]
        outputs = list(outputs_of.values())
        evidence = fit_evidence(self.task, covered, [top_actions(o) for o in outputs])
        bank = VectorBank.of(covered, outputs) if outputs[0].ndim == 2 else None

        def recognized(trial: Trial, rng: np.random.Generator) -> np.ndarray:
            drawn = evidence.sample(trial.steps, rng)
            return drawn if bank is None else bank.dress(drawn, trial.actions, rng)

        return recognized

    def _noisy_input(self, actions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """These ideal actions with simulated noise at a level drawn from ``[0, noise_max]``."""
        return add_noise(actions, self.n_inputs, rng.uniform(0.0, self.noise_max), rng)

    def _block_inputs(self, observations: np.ndarray) -> np.ndarray:
        """The block means of a whole trial's observations (action indices or probability vectors)."""
        if observations.ndim == 1:
            observations = np.eye(self.n_inputs, dtype=np.float32)[observations]
        return block_means(np.asarray(observations, dtype=np.float32), self.block)

    def _validation_cases(self, trials: Sequence[Trial], source: InputSource | None) -> tuple[str, list]:
        """What the validation trials are scored on, and ``(trial, observations)`` pairs of it.

        A recognizer's outputs where it has some for the validation trials; else simulated input at
        every level of :data:`VALIDATION_NOISE`.
        """
        if isinstance(source, RecognizerOutputs) and any(source.covers(t) for t in trials):
            return f"recognizer {source.label}", [(t, source.observations(t)) for t in trials if source.covers(t)]
        cases = [(t, simulated_input(t, level, self.random_state)) for t in trials for level in VALIDATION_NOISE]
        return "simulated noise at " + ", ".join(map(str, VALIDATION_NOISE)), cases

    def _scorer(self, trials: Sequence[Trial], source: InputSource | None) -> Callable[[RecurrentNet], float]:
        """Mean macro F1 (percent) of a network on the validation cases, run over whole trials at once."""
        _, cases = self._validation_cases(trials, source)
        blocks = [self._block_inputs(observations) for _, observations in cases]
        inputs = padded_batch(blocks, [np.zeros(len(b), np.int64) for b in blocks])[0]

        def score(net: RecurrentNet) -> float:
            steps = net(inputs).argmax(-1).numpy()
            return float(np.mean([
                macro_f1(t.steps, frame_estimates(steps[j, : len(blocks[j])], t.n_frames, self.block))
                for j, (t, _) in enumerate(cases)
            ]))

        return score

    def _validation(self, trials: Sequence[Trial], source: InputSource | None, training: Training) -> dict[str, Any]:
        """The early-stopping record: what was scored, the best epoch, and the score of every evaluation."""
        return {
            "criterion": "mean macro F1 (%)",
            "input": self._validation_cases(trials, source)[0],
            "n_trials": len(trials),
            "best_epoch": training.best_epoch,
            "best_score": training.best_score if training.scores else None,
            "scores": [[e, round(s, 3)] for e, s in training.scores],
        } | ({"restart_scores": [round(s, 3) for s in training.restart_scores]} if self.restarts > 1 else {})

    # -- online use ---------------------------------------------------------------------------------

    def reset(self) -> None:
        """Start a new trial: zero hidden state, empty block, the trial in step 0."""
        super().reset()
        self.block_sum = np.zeros(self.n_inputs)
        self.block_count = 0
        self.block_step = 0
        self.step_ = 0

    def update(self, observation: Observation) -> int:
        """Feed one frame; at the end of a block, run the network on the block's mean. Returns the current step."""
        self._started()
        observation = self._observation(observation)
        if type(observation) is int:
            self.block_sum[observation] += 1.0
        else:
            self.block_sum += observation
        self.block_count += 1
        if self.block_count == self.block:
            self.block_step = self._advance(self._features(self.block_sum))
            self.block_sum[:] = 0.0
            self.block_count = 0
        elif self.early_confidence is not None:
            self.step_ = self._early_step()
        return self.step_

    def _early_step(self) -> int:
        """The step of the block so far if the network is sure enough of it, else the last block's."""
        with torch.inference_mode():
            logits, _ = self._runner.step(self._features(self.block_sum, self.block_count), self._lstm_state)
            probabilities = torch.softmax(logits[0], 0)
            step = int(probabilities.argmax())
            return step if float(probabilities[step]) >= self.early_confidence else self.block_step

    def _features(self, block_sum: np.ndarray, frames: int | None = None) -> torch.Tensor:
        """The network's input: the mean of a block's ``frames`` (all of them by default) from their sum."""
        np.divide(block_sum, frames or self.block, out=self._x_view[0], casting="unsafe")
        return self._x

    def _step_from(self, logits: torch.Tensor) -> int:
        return int(logits.argmax())
