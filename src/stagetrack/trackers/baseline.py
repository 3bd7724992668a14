"""The paper's two logic trackers: the baseline (Algorithm 1) and its probabilistic enhancement (Algorithm 2).

Both walk the step sequence forward only. They move on when the last three observations all show
the next step's action; the baseline also moves on through a run of equal steps when the current
step's expected time is used up, the probabilistic baseline whenever the normal CDF of the time
spent in the step reaches a threshold. Soft observations are reduced to their most probable action.
"""

from __future__ import annotations

from operator import index

import numpy as np
from scipy.stats import norm

from stagetrack.durations import FittedTask
from stagetrack.errors import PROBABILITY, check_ranges
from stagetrack.trackers.base import Observation, Tracker
from stagetrack.trackers.soft_action import COMPILED_DTYPES, most_probable_action

# The rules only ask whether the last three observations agree, so a run is counted up to three.
CONFIRMING_FRAMES = 3
# Stands for the action of the step after the last one: no observation equals it, so neither
# tracker can move past the last step.
NO_ACTION = -1
# A module constant: one lookup fewer per soft frame than np.ndarray.
NDARRAY = np.ndarray


class _RuleTracker(Tracker):
    """What both logic trackers share: the step actions and the run of equal recent observations.

    The paper keeps the last three observations; the action of the latest one and how many frames
    in a row it has been seen (capped at three) say the same thing in two plain ints.
    """

    def __init__(self, fitted: FittedTask) -> None:
        super().__init__(fitted)
        self._actions = [int(a) for a in self.task.step_actions] + [NO_ACTION]
        self._last_step = self.task.n_steps - 1

    def reset(self) -> None:
        """Start a new trial at the first step, with no observations seen."""
        self.step_ = 0
        self.last_action_ = NO_ACTION
        self.run_length_ = 0

    def _observe(self, observation: Observation) -> int:
        """Check the observation, reduce it to an action index and count its run of equal frames.

        A soft observation counts as its most probable action. The common cases are checked
        inline, for speed (a soft update is about a microsecond, so every call counts): an index's
        range here, an ndarray's size and values in the compiled ``most_probable_action``; anything
        else goes through the full check, which raises or converts it.
        """
        if type(observation) is int and 0 <= observation < self._n_actions:
            action = observation
        elif type(observation) is NDARRAY:
            try:
                action = most_probable_action(observation, self._n_actions)
            except ValueError:  # a wrong size, a NaN or an infinity
                action = _action_of(self._checked(observation))
            except Exception:  # noqa: BLE001 - a dtype numba cannot compile for (float16, big-endian, object)
                # numba would try again on every frame: from now on this tracker converts such vectors first.
                self._observe = self._observe_converting
                action = _action_of(self._checked(observation))
        else:  # a list, a numpy int, ...: never passed to numba, which would compile for it
            action = _action_of(self._checked(observation))
        if action == self.last_action_:
            self.run_length_ = min(self.run_length_ + 1, CONFIRMING_FRAMES)
        else:
            self.last_action_ = action
            self.run_length_ = 1
        return action

    def _observe_converting(self, observation: Observation) -> int:
        """``_observe`` once a dtype numba cannot compile for was seen: such a vector is checked into float64 first.

        Only a tracker fed such a dtype pays the test of every vector's dtype (about 30 ns a frame).
        """
        if type(observation) is NDARRAY and observation.dtype not in COMPILED_DTYPES:
            observation = self._checked(observation)
        return type(self)._observe(self, observation)

    def _confirmed(self, action: int) -> bool:
        """True when the last three observations all equal ``action``."""
        return self.run_length_ == CONFIRMING_FRAMES and self.last_action_ == action


class Baseline(_RuleTracker):
    """Algorithm 1: time left per step, counted down on frames that show the step's action.

    Every step starts with its mean training duration as time left. A frame advances the step
    when the next step has the same action and the current step's time is used up, or when the
    frame does not show the current action and the last three frames all show the next step's
    (the next step is then credited with the two earlier of those frames).
    """

    name = "baseline"
    state_fields = ("time_left_", "last_action_", "run_length_")
    nonnegative_fields = ("time_left_",)

    def __init__(self, fitted: FittedTask) -> None:
        super().__init__(fitted)
        self.reset()

    def reset(self) -> None:
        """Start a new trial: first step, every step's time left at its mean duration."""
        super().reset()
        self.time_left_ = np.array(self.fitted.mean_s, dtype=float)

    def update(self, observation: Observation) -> int:
        """Take one frame's observation and return the current step index."""
        action = self._observe(observation)
        step, actions, time_left, dt = self.step_, self._actions, self.time_left_, self.dt
        current, following = actions[step], actions[step + 1]
        advance = current == following and time_left[step] <= 0.0
        if action != current and self._confirmed(following):
            advance = True
            time_left[step + 1] = max(time_left[step + 1] - 2.0 * dt, 0.0)
        if advance:
            step += 1
            self.step_ = step
        if action == actions[step]:
            time_left[step] = max(time_left[step] - dt, 0.0)
        return step


class BaselineProb(_RuleTracker):
    """Algorithm 2: move on when the time spent in the step makes its completion likely enough.

    The paper calls T_i the "time in current state" but writes it as decremented; this implements
    the stated meaning: ``time_in_step_`` counts *up* by dt per frame once the step has started
    (the first step starts at the first frame that shows its action), is 3 dt on entering a step
    through three frames of its action, and restarts at 0 after a time-based advance. A step is
    complete when ``normal_cdf(time_in_step_; mean_i, std_i) >= threshold``; since the CDF is
    monotone, that is ``time_in_step_ >= mean_i + std_i * norm.ppf(threshold)``, precomputed per
    step so that a frame costs one comparison.
    """

    name = "baseline-prob"
    param_ranges = {"threshold": PROBABILITY}
    state_fields = ("time_in_step_", "started_", "last_action_", "run_length_")
    nonnegative_fields = ("time_in_step_",)

    def __init__(self, fitted: FittedTask, threshold: float = 0.9) -> None:
        super().__init__(fitted)
        check_ranges(self.name, {"threshold": threshold}, self.param_ranges)
        self.threshold = threshold
        self._completion_time = completion_times(fitted, threshold).tolist()
        self.reset()

    def reset(self) -> None:
        """Start a new trial: first step, not yet started, no time spent."""
        super().reset()
        self.time_in_step_ = 0.0
        self.started_ = False

    def update(self, observation: Observation) -> int:
        """Take one frame's observation and return the current step index."""
        action = self._observe(observation)
        step, dt = self.step_, self.dt
        if action == self._actions[step]:
            self.time_in_step_ += dt
            self.started_ = True
        elif self._confirmed(self._actions[step + 1]):
            step += 1
            self.time_in_step_ = CONFIRMING_FRAMES * dt
            self.started_ = True
        elif self.started_:
            self.time_in_step_ += dt
        if self.started_ and step < self._last_step and self.time_in_step_ >= self._completion_time[step]:
            step += 1
            self.time_in_step_ = 0.0
        self.step_ = step
        return step


def _action_of(observation: int | np.ndarray) -> int:
    """The action of a checked observation: the index itself, or a vector's most probable action."""
    return observation if type(observation) is int else index(observation.argmax())


def completion_times(fitted: FittedTask, threshold: float) -> np.ndarray:
    """Per step, the time in the step at which the normal CDF of its duration reaches ``threshold``."""
    return np.asarray(fitted.mean_s) + np.asarray(fitted.std_s) * norm.ppf(threshold)
