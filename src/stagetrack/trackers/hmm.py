"""The paper's HMM: a left-to-right CategoricalHMM with fixed, untrained parameters.

Hidden states are the task's steps, symbols its actions. The model starts in the first step; each
frame it stays with probability ``p_stay``, moves to the next step with ``p_next`` or skips one with
``p_skip`` (mass that would leave the chain goes to the last step, which absorbs). A step emits its
own action with probability ``p_match`` and every other action with an equal share of the rest.

:class:`HMMFilter` decodes causally (forward filter, the online tracker); :class:`HMMViterbi` is the
offline reference that decodes a whole trial at once.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from hmmlearn.hmm import CategoricalHMM

from stagetrack.durations import FittedTask
from stagetrack.errors import FRACTION, DataError, Range, check_ranges
from stagetrack.observations import check_observations
from stagetrack.task import Task
from stagetrack.trackers.base import Estimate, Estimates, Observation, Tracker
from stagetrack.trial import Trial

if TYPE_CHECKING:
    from stagetrack.observations import InputSource


def transition_matrix(n_steps: int, jumps: tuple[float, ...]) -> np.ndarray:
    """Left-to-right transitions: from each step, ``jumps[j]`` is the probability of moving j steps on.

    Jumps past the end land on the last step, so every row sums to one and the last step absorbs.
    """
    transitions = np.zeros((n_steps, n_steps))
    for step in range(n_steps):
        for jump, probability in enumerate(jumps):
            transitions[step, min(step + jump, n_steps - 1)] += probability
    return transitions


def emission_matrix(step_actions: np.ndarray, n_actions: int, p_match: float) -> np.ndarray:
    """Each step emits its own action with ``p_match``, each other action with an equal share of the rest."""
    emissions = np.full((len(step_actions), n_actions), (1.0 - p_match) / (n_actions - 1))
    emissions[np.arange(len(step_actions)), step_actions] = p_match
    return emissions


def left_to_right_hmm(task: Task, p_stay: float, p_next: float, p_skip: float, p_match: float) -> CategoricalHMM:
    """The paper's fixed CategoricalHMM of a task; hmmlearn is told to neither initialise nor fit it."""
    model = CategoricalHMM(n_components=task.n_steps, n_features=task.n_actions, init_params="", params="")
    model.startprob_ = np.eye(task.n_steps)[0]
    model.transmat_ = transition_matrix(task.n_steps, (p_stay, p_next, p_skip))
    model.emissionprob_ = emission_matrix(task.step_actions, task.n_actions, p_match)
    return model


class _FixedHMM(Tracker):
    """A tracker around the paper's fixed HMM (``model_``), built from the constructor parameters."""

    param_ranges = {"p_stay": FRACTION, "p_next": FRACTION, "p_skip": FRACTION,
                    "p_match": Range(lambda v: FRACTION.holds(v) and 0 < v < 1, "a number in (0, 1)")}

    def __init__(
        self,
        fitted: FittedTask,
        p_stay: float = 0.7,
        p_next: float = 0.225,
        p_skip: float = 0.075,
        p_match: float = 0.7,
    ) -> None:
        super().__init__(fitted)
        check_ranges(self.name, {"p_stay": p_stay, "p_next": p_next, "p_skip": p_skip, "p_match": p_match}, self.param_ranges)
        if not np.isclose(p_stay + p_next + p_skip, 1.0):
            raise DataError(f"{self.name}: parameters p_stay, p_next, p_skip must sum to 1, got {p_stay}, {p_next}, {p_skip}")
        self.p_stay, self.p_next, self.p_skip, self.p_match = p_stay, p_next, p_skip, p_match
        self.model_ = left_to_right_hmm(self.task, p_stay, p_next, p_skip, p_match)
        self.reset()


class HMMFilter(_FixedHMM):
    """Online HMM: the forward filter, p(step_t | observations up to t), and its most probable step.

    ``posterior_`` holds the filtered distribution over steps after the latest frame (the start
    distribution before the first). A soft observation q weighs the emission likelihoods, B @ w.
    A recognizer's vector is its posterior over the action, not a likelihood: fitted under a soft
    input source, the tracker measures the recognizer's class prior ``class_prior_`` (its mean
    output on the task's training trials) and divides it out, ``w = (q / prior) / sum(q / prior)``,
    so that the classes the recognizer favours overall (null above all, and more so when the classes
    outside the task are summed into it, ``--outside-classes null``) stop dominating. Without that
    fit (or for hard input) ``w = q``.
    """

    name = "hmm"
    state_fields = ("posterior_", "n_frames_")

    @classmethod
    def input_key(cls, source: InputSource | None) -> Hashable | None:
        """Soft input: the recognizer, whose class prior the fit measures; hard input: nothing."""
        return source.key if source is not None and source.soft else None

    def fit(self, trials: Sequence[Trial], validation: Sequence[Trial] = (), source: InputSource | None = None) -> HMMFilter:
        """Under a soft input source, measure the recognizer's class prior on the task's training trials."""
        self.class_prior_ = None
        own = [t for t in trials if t.task.name == self.task.name and source is not None and source.covers(t)]
        if source is not None and source.soft and own:
            outputs = np.concatenate([source.observations(t) for t in own])
            self.class_prior_ = (outputs.sum(axis=0) + 1.0) / (len(outputs) + self.task.n_actions)
        return self

    def reset(self) -> None:
        """Start a new trial from the model's start distribution (re-reading the model's parameters)."""
        self._start = self.model_.startprob_
        self._transitions = self.model_.transmat_
        self._emissions = self.model_.emissionprob_
        self._likelihood_of_action = np.ascontiguousarray(self._emissions.T)
        self.posterior_ = self._start.copy()
        self.n_frames_ = 0

    def update(self, observation: Observation) -> int:
        """Fold one frame's observation into the filtered posterior; return its most probable step."""
        # A NaN in a soft observation makes the total NaN, which is rejected below.
        observation = self._observation(observation, nan_check=False)
        if isinstance(observation, np.ndarray):
            prior = getattr(self, "class_prior_", None)
            if prior is not None:
                observation = observation / prior
                observation /= observation.sum()
            likelihood = self._emissions @ observation
        else:
            likelihood = self._likelihood_of_action[observation]
        prior = self.posterior_ @ self._transitions if self.n_frames_ else self._start
        joint = prior * likelihood
        total = joint.sum()
        # NaN fails both tests; an infinity makes the total infinite (or NaN) once every step has some mass.
        if not 0.0 < total < math.inf:
            raise DataError(
                f"{self.name}: soft observation holds NaN, infinite or negative values, or no mass over the task's "
                f"actions, so no step has a probability: {np.asarray(observation).tolist()}"
            )
        self.posterior_ = joint / total
        self.n_frames_ += 1
        self.step_ = int(self.posterior_.argmax())
        return self.step_

    def estimate(self) -> Estimate:
        """The most probable step and its filtered probability."""
        step = int(self.posterior_.argmax())
        return Estimate(step, confidence=float(self.posterior_[step]))


class HMMViterbi(_FixedHMM):
    """Offline reference: the single most probable step path of a whole trial (hmmlearn's Viterbi).

    It looks at every frame, future ones included, so it is not a tracker that could run live;
    soft observations are reduced to their most probable action.
    """

    name = "hmm-viterbi"
    online = False

    def reset(self) -> None:
        """Nothing to reset: each call to :meth:`predict` decodes a trial from scratch."""

    def update(self, observation: Observation) -> int:
        """Not available: Viterbi needs the whole trial."""
        raise TypeError(
            f"{self.name} is an offline reference decoder that needs the whole trial: "
            "call predict(observations) instead of update()"
        )

    def predict_estimates(self, observations: np.ndarray) -> Estimates:
        """Not available: an offline decoder has no per-frame estimate; :meth:`predict` gives its steps."""
        raise TypeError(f"{self.name} is an offline reference decoder: call predict(observations) for its steps")

    def predict(self, observations: np.ndarray) -> np.ndarray:
        """The Viterbi step path of a whole trial's observations, (T,) actions or (T, n_actions) probabilities."""
        observations = check_observations(self.task, observations)
        actions = observations.argmax(axis=1) if observations.ndim == 2 else observations
        if len(actions) == 0:
            return np.zeros(0, np.int64)
        _, steps = self.model_.decode(actions.astype(np.int64).reshape(-1, 1), algorithm="viterbi")
        return steps.astype(np.int64)
