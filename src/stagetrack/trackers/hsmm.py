"""``hsmm``: a duration-aware online tracker with learned evidence that also says how long is left.

An explicit-duration (semi-Markov) model of the task's steps, filtered causally one frame at a
time. Durations are negative binomials on an expanded-state chain (:mod:`.phase_chain`) fitted
to the training trials' step durations, with a long right tail for steps that overrun and skip
transitions fitted to how often the training trials left each step out. The evidence
(:mod:`.evidence`) is learned from the training trials under the run's own input source, with a
persistence model so that a recognizer's run of errors is not counted frame by frame, and an
exponent to flatten it further if wanted.

After every frame the tracker knows the posterior probability of its step, the expected time
left in the step and in the task, and the expected start of every later step (:meth:`HSMM.estimate`).
With ``lag_s > 0`` it reports the step of the frame ``lag_s`` seconds back, smoothed with the frames
since (fixed-lag smoothing): more accurate, that much later.

:class:`StreamBank` runs many independent streams of one fitted model at once, vectorised: the
same maths, one array row per stream.
"""

from __future__ import annotations

import json
import math
from collections.abc import Hashable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stagetrack.durations import FittedTask, step_durations
from stagetrack.errors import BELOW_ONE, FRACTION, NON_NEGATIVE, PROBABILITY, DataError, Range, check_ranges
from stagetrack.observations import RecognizerOutputs, check_observations
from stagetrack.trackers.base import Estimate, Estimates, Observation, Tracker
from stagetrack.trackers.evidence import Evidence, fit_evidence, fixed_evidence, repeated, top_actions
from stagetrack.trackers.phase_chain import MAX_PHASES, PhaseChain
from stagetrack.trial import Trial

if TYPE_CHECKING:
    from stagetrack.observations import InputSource

FORMAT = "stagetrack-hsmm/1"
#: How many trials' worth of the task's pooled coefficient of variation a step's own duration
#: spread is shrunk towards: ten training trials measure a step's spread poorly, and a fitted
#: spread that is too small makes a step that ends early impossible.
SPREAD_PRIOR_TRIALS = 5.0
#: Pooled squared coefficient of variation when no step was seen twice.
FALLBACK_CV2 = 0.3**2
#: Default probability that a step overruns its fitted duration, by a geometric extra whose mean
#: is OVERTIME_SCALE times the step's mean.
OVERTIME = 0.1
OVERTIME_SCALE = 1.0
#: How many trials' worth of the task's pooled skip rate a step's own skip rate is shrunk towards.
SKIP_PRIOR_TRIALS = 5.0
#: Default of ``skip_shrinkage``: how many trials' worth of evidence that a step is *not* skipped
#: is added to the counted rate. The chain only moves forward, so a skip taken on weak evidence
#: puts the tracker ahead with no way back, while a skip missed is caught up on at the next change
#: of action: rates shrunk this far scored better than the counted rates, and than no skips, on
#: the development folds (README, "How its settings were chosen").
SKIP_SHRINKAGE = 60.0
#: ``short_step_bias`` of ``"auto"`` for a recognizer's outputs: the reported step is the most
#: probable after weighting each step by its mean duration to this power (negated). A recognizer
#: sees short steps poorly ("pick up leg": 13-34 % of its frames), so their posterior stays low and
#: the macro F1, which counts a 3 s step as much as a 30 s one, loses them; chosen on the
#: development folds, where it raised every recognizer input and lowered every noisy simulated
#: one (README, "How its settings were chosen"). Simulated noise gets 0: the most probable step.
RECOGNIZER_SHORT_STEP_BIAS = 0.5
#: Default ``top_weight``: soft evidence is the geometric pool of the vector read as a posterior
#: and of its most probable action counted as for hard input, half each; chosen on the development
#: folds, where it scored above either alone on the mean of the three recognizers (README, "How a
#: probability vector is read").
TOP_WEIGHT = 0.5
#: The fixed evidence of the ablation: the paper's HMM emission.
FIXED_MATCH = 0.7
#: Frames filtered per block in :meth:`HSMM.predict_estimates` (bounds its memory on long trials).
BLOCK_FRAMES = 4096
DURATIONS = ("fitted", "geometric")
EVIDENCE = ("learned", "fixed")
EMISSIONS = ("per-action", "per-step")
_RANGES = {
    "lag_s": Range(NON_NEGATIVE.holds, "a number of seconds >= 0"),
    "top_weight": FRACTION,
    "temper": PROBABILITY,
    "overtime": BELOW_ONE,
    "skip_shrinkage": Range(NON_NEGATIVE.holds, "a number of trials >= 0"),
    "short_step_bias": Range(lambda v: v == "auto" or NON_NEGATIVE.holds(v), "'auto' or a number >= 0"),
}


class HSMM(Tracker):
    """Explicit-duration model of the task's steps, filtered online, with the time left.

    Parameters (each an ablation of the full model, so that variants run side by side):

    - ``durations``: ``"fitted"`` (negative-binomial phases with an overtime tail) or
      ``"geometric"`` (one state per step, stay probability from the mean: no duration model);
    - ``evidence``: ``"learned"`` (counted under the run's input, with persistence) or
      ``"fixed"`` (the paper's 0.7 emission, no persistence);
    - ``emissions``: ``"per-action"`` (steps with the same action share one learned row) or
      ``"per-step"`` (a row per step, shrunk towards its action's);
    - ``skips``: whether a step may be left out (fitted skip rates) or the chain must visit every step;
    - ``lag_s``: report the step of the frame this many seconds back, smoothed with the frames since;
    - ``top1``: reduce probability vectors to their most probable action (hard evidence), for
      comparing hard with soft input in one run;
    - ``top_weight``: soft input's likelihood is the vector's to the power ``1 - top_weight``
      times that of its most probable action (counted as for hard input) to ``top_weight``
      (0: the vector alone);
    - ``temper``: raise the evidence to this power (1: as learned; below 1: flatter);
    - ``overtime``: the probability that a step overruns its fitted duration (the long right tail);
    - ``skip_shrinkage``: how many trials' worth of "not skipped" a step's counted skip rate is
      shrunk towards zero by (0: the rates as counted, shrunk towards the task's pooled rate only);
    - ``short_step_bias``: the reported step maximises P(step) times the step's mean duration to
      the power ``-short_step_bias`` (0: the most probable step); ``"auto"`` is
      ``RECOGNIZER_SHORT_STEP_BIAS`` when fitted on a recognizer's outputs and 0 otherwise.

    Fitted attributes: ``chain_`` (:class:`~stagetrack.trackers.phase_chain.PhaseChain`),
    ``evidence_`` (:class:`~stagetrack.trackers.evidence.Evidence`), ``durations_`` (what the chain
    was built from: step durations in frames and skip probabilities), ``short_step_bias_`` (the
    bias in use), ``trained_on_``.
    """

    name = "hsmm"
    param_ranges = _RANGES
    state_fields = ("posterior_", "previous_", "n_frames_", "confidence_", "window_posteriors_", "window_likelihoods_")
    nonnegative_fields = ("posterior_", "confidence_", "window_posteriors_", "window_likelihoods_")

    def __init__(
        self,
        fitted: FittedTask,
        durations: str = "fitted",
        evidence: str = "learned",
        emissions: str = "per-action",
        skips: bool = True,
        lag_s: float = 0.0,
        top1: bool = False,
        top_weight: float = TOP_WEIGHT,
        temper: float = 1.0,
        overtime: float = OVERTIME,
        skip_shrinkage: float = SKIP_SHRINKAGE,
        short_step_bias: float | str = "auto",
    ) -> None:
        super().__init__(fitted)
        _check_choice("durations", durations, DURATIONS)
        _check_choice("evidence", evidence, EVIDENCE)
        _check_choice("emissions", emissions, EMISSIONS)
        for flag, value in (("skips", skips), ("top1", top1)):
            if not isinstance(value, (bool, np.bool_)):
                raise DataError(f"hsmm: parameter {flag!r} must be true or false, got {value!r}")
        check_ranges("hsmm", {
            "lag_s": lag_s, "top_weight": top_weight, "temper": temper, "overtime": overtime,
            "skip_shrinkage": skip_shrinkage, "short_step_bias": short_step_bias,
        }, self.param_ranges)
        self.durations, self.evidence, self.skips, self.top1 = durations, evidence, bool(skips), bool(top1)
        self.emissions = emissions
        self.lag_s, self.temper, self.overtime = float(lag_s), float(temper), float(overtime)
        self.top_weight = float(top_weight)
        self.skip_shrinkage = float(skip_shrinkage)
        self.short_step_bias = short_step_bias if short_step_bias == "auto" else float(short_step_bias)
        self.lag_frames = int(round(self.lag_s * self.task.fps))
        # A lagged tracker looks ahead of the frame it reports: tables treat it like the offline references.
        self.online = self.lag_frames == 0
        self.posterior_ = None

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters."""
        return {"durations": self.durations, "evidence": self.evidence, "emissions": self.emissions, "skips": self.skips,
                "lag_s": self.lag_s, "top1": self.top1, "top_weight": self.top_weight, "temper": self.temper,
                "overtime": self.overtime,
                "skip_shrinkage": self.skip_shrinkage, "short_step_bias": self.short_step_bias}

    @classmethod
    def input_key(cls, source: InputSource | None) -> Hashable | None:
        """The evidence is learned under the input source: one fit per noise level or recognizer."""
        return None if source is None else source.key

    # -- fitting -----------------------------------------------------------------------------------

    def fit(self, trials: Sequence[Trial], validation: Sequence[Trial] = (), source: InputSource | None = None) -> HSMM:
        """Durations, skips and evidence from the task's training trials (``validation`` is not used).

        Observations come from ``source`` (its outputs on the training trials it covers); without
        a source, or if it covers none of them, from the trials' action labels (a perfect
        recognizer). Every setting is fitted here, by counting or maximum likelihood, or is a
        documented constant: choosing the evidence temper on the one or two validation trials of
        a task was tried and made the development scores worse.
        """
        own = [t for t in trials if t.task.name == self.task.name]
        if not own:
            raise DataError(f"hsmm: no training trials of task {self.task.name!r} among the {len(trials)} given")
        self.durations_ = self._duration_model(own)
        # A recognizer may have no outputs for some trials (a dataset it was not run on): the
        # evidence learns from those it covers, or, if none, from the action labels.
        observed = [t for t in own if source is not None and source.covers(t)]
        recognized = bool(observed) and isinstance(source, RecognizerOutputs)
        if self.evidence == "fixed":
            evidence = fixed_evidence(self.task, FIXED_MATCH)
        else:
            source = source if observed else None
            observed = observed or own
            observations = [self._source_observations(source, t) for t in observed]
            evidence = fit_evidence(
                self.task, observed, observations, per_step=self.emissions == "per-step", top_weight=self.top_weight
            )
        self.trained_on_ = [t.name for t in own]
        self._install(self.durations_, evidence.with_temper(self.temper), self._resolved_bias(recognized))
        return self

    def _resolved_bias(self, recognized: bool) -> float:
        """The short-step bias to use: ``"auto"`` resolved by whether the evidence came from a recognizer."""
        if self.short_step_bias == "auto":
            return RECOGNIZER_SHORT_STEP_BIAS if recognized else 0.0
        return self.short_step_bias

    def _duration_model(self, trials: list[Trial]) -> dict[str, list[float]]:
        """Step durations (frames, spread shrunk towards the task's pooled one) and skip rates (shrunk towards zero)."""
        fps = self.task.fps
        seen = np.stack([step_durations(t) for t in trials]) > 0
        mean = np.asarray(self.fitted.mean_s) * fps
        cv2 = (np.asarray(self.fitted.std_s) * fps / mean) ** 2
        dof = np.maximum(seen.sum(axis=0) - 1, 0)
        core = slice(1, self.task.n_steps - 1)
        pooled = float(np.sum(dof[core] * cv2[core]) / dof[core].sum()) if dof[core].sum() else FALLBACK_CV2
        shrunk = (dof * cv2 + SPREAD_PRIOR_TRIALS * pooled) / (dof + SPREAD_PRIOR_TRIALS)
        skipped = (~seen).sum(axis=0)
        # Step 0 "skipped": the trial starts with an action; the last step is never skipped.
        rate = skipped[core].sum() / (len(trials) * max(self.task.n_steps - 2, 1))
        skip = (skipped + SKIP_PRIOR_TRIALS * rate) / (len(trials) + SKIP_PRIOR_TRIALS + self.skip_shrinkage)
        skip[-1] = 0.0
        if not self.skips:
            skip[:] = 0.0
        return {"mean_frames": mean.tolist(), "std_frames": (mean * np.sqrt(shrunk)).tolist(), "skip": skip.tolist()}

    def _install(self, durations: dict[str, list[float]], evidence: Evidence, short_step_bias: float) -> None:
        self.chain_ = PhaseChain(
            durations["mean_frames"], durations["std_frames"], durations["skip"],
            overtime=self.overtime, overtime_scale=OVERTIME_SCALE, max_phases=MAX_PHASES,
            geometric=self.durations == "geometric",
        )
        self._set_evidence(evidence)
        self.short_step_bias_ = short_step_bias
        mean = np.asarray(durations["mean_frames"], dtype=float)
        self._step_weights = None if short_step_bias == 0.0 else (mean / mean.min()) ** -short_step_bias
        self.reset()

    def _reported(self, probabilities: np.ndarray) -> np.ndarray:
        """The step to report for each row (or the one vector) of step probabilities."""
        weighted = probabilities if self._step_weights is None else probabilities * self._step_weights
        return weighted.argmax(axis=-1)

    def _set_evidence(self, evidence: Evidence) -> None:
        self.evidence_ = evidence
        self._table = np.ascontiguousarray(evidence.hard_table()[..., self.chain_.step_of_state])
        last = self.chain_.step_of_state == self.task.n_steps - 1
        # Expected frames to the step's end, and to the last step's start; 0 inside the last step.
        self._to_step_end = np.where(last, 0.0, self.chain_.frames_to_step_end)
        self._to_last_step = self.chain_.frames_to_last_step

    def _source_observations(self, source: InputSource | None, trial: Trial) -> np.ndarray:
        observations = trial.actions if source is None else check_observations(
            self.task, source.observations(trial), f"input {source.label!r} of trial {trial.name!r}"
        )
        return top_actions(observations) if self.top1 else observations

    # -- one frame at a time -----------------------------------------------------------------------

    def reset(self) -> None:
        """Start a new trial: the chain's start distribution, no frame seen."""
        if not hasattr(self, "chain_"):
            raise DataError("hsmm: the tracker is not fitted yet; call fit() or HSMM.load() first")
        self.posterior_ = self.chain_.start.copy()
        self.previous_ = -1
        self.n_frames_ = 0
        self.window_posteriors_ = np.empty((0, self.chain_.n_states))
        self.window_likelihoods_ = np.empty((0, self.task.n_steps))
        self.step_ = 0
        self.confidence_ = 1.0

    def _started(self) -> None:
        """Make sure a trial has started: before fit, reset() says in one line what is missing."""
        if self.posterior_ is None:
            self.reset()

    def get_state(self) -> dict[str, Any]:
        """The per-trial state as JSON-serialisable values; before any frame, a new trial's."""
        self._started()
        return super().get_state()

    def update(self, observation: Observation) -> int:
        """Fold one frame's observation into the filtered posterior; return the step (``lag_s`` back, if lagged)."""
        self._started()
        observation = self._observation(observation)
        if type(observation) is not int:
            if observation.min() < 0.0:
                raise DataError(f"hsmm: soft observation holds negative values: {observation.tolist()}")
            if self.top1:
                observation = int(observation.argmax())
        top = observation if type(observation) is int else int(observation.argmax())
        repeat = top == self.previous_
        if type(observation) is int and not self.lag_frames:
            likelihood = self._table[int(repeat), observation]
            step_likelihood = None
        else:
            step_likelihood = self._step_likelihoods(np.asarray(observation)[None], np.array([repeat]))[0]
            likelihood = step_likelihood[self.chain_.step_of_state]
        posterior, total = self.chain_.filter_step(self.posterior_ if self.n_frames_ else None, likelihood)
        if not total[0] > 0.0:
            raise DataError(f"hsmm: observation {np.asarray(observation).tolist()} has no probability under any step")
        self.posterior_, self.previous_ = posterior, top
        self.n_frames_ += 1
        if self.lag_frames:
            self._smooth_window(step_likelihood)
        else:
            probabilities = self.chain_.step_probabilities(posterior)
            self.step_ = int(self._reported(probabilities))
            self.confidence_ = float(probabilities[self.step_])
        return self.step_

    def _smooth_window(self, step_likelihood: np.ndarray) -> None:
        """Keep the last lag+1 frames; report the oldest, smoothed with the frames after it."""
        keep = self.lag_frames + 1
        self.window_posteriors_ = np.vstack([self.window_posteriors_, self.posterior_])[-keep:]
        self.window_likelihoods_ = np.vstack([self.window_likelihoods_, step_likelihood])[-keep:]
        message = self.chain_.lag_messages(self.window_likelihoods_, self.lag_frames, stop=1)
        probabilities = self.chain_.step_probabilities(_normalised(self.window_posteriors_[:1] * message))[0]
        self.step_ = int(self._reported(probabilities))
        self.confidence_ = float(probabilities[self.step_])

    def estimate(self) -> Estimate:
        """The step, its probability and (unlagged) the expected seconds left in it, in the task, to every later step."""
        self._started()
        if self.lag_frames:
            return Estimate(self.step_, confidence=self.confidence_)
        steps, confidence, step_left, task_left = self._forecasts(self.posterior_[None])
        step = int(steps[0])
        return Estimate(
            step,
            confidence=float(confidence[0]),
            step_remaining_s=None if math.isnan(step_left[0]) else float(step_left[0]),
            task_remaining_s=float(task_left[0]),
            step_starts_s=self._step_starts(self.posterior_, step),
        )

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state returned by :meth:`get_state`."""
        self._started()
        super().set_state(state)
        self.window_posteriors_ = self.window_posteriors_.reshape(-1, self.chain_.n_states)
        self.window_likelihoods_ = self.window_likelihoods_.reshape(-1, self.task.n_steps)

    # -- whole trials ------------------------------------------------------------------------------

    def predict(self, observations: np.ndarray) -> np.ndarray:
        """Step of every frame; with a lag, frame t's step smoothed with the frames up to t + lag (or the end)."""
        if self.lag_frames:
            return self.predict_estimates(observations).steps
        return super().predict(observations)

    def predict_estimates(self, observations: np.ndarray) -> Estimates:
        """Every frame's estimate of a whole trial, as :meth:`update` and :meth:`estimate` give them, vectorised.

        With a lag, frame t's step and confidence are smoothed with the frames up to t + lag (or
        the trial's end) and the forecasts are NaN.
        """
        self._started()
        observations = check_observations(self.task, observations)
        if observations.ndim == 2 and self.top1:
            observations = observations.argmax(axis=1)
        if observations.ndim == 2 and (observations < 0).any():
            raise DataError("hsmm: soft observations hold negative values")
        step_likelihoods = self._step_likelihoods(observations, repeated(observations))
        n = len(observations)
        columns = [np.full(n, np.nan) for _ in range(4)]
        alpha = None
        for start in range(0, n, BLOCK_FRAMES):
            frames = np.arange(start, min(start + BLOCK_FRAMES, n))
            alphas = np.empty((len(frames), self.chain_.n_states))
            for k, t in enumerate(frames):
                alpha, total = self.chain_.filter_step(alpha, step_likelihoods[t][self.chain_.step_of_state])
                if not total[0] > 0.0:
                    raise DataError(f"hsmm: the observation of frame {t} has no probability under any step")
                alphas[k] = alpha
            if self.lag_frames:
                messages = self.chain_.lag_messages(step_likelihoods, self.lag_frames, frames[0], frames[-1] + 1)
                smoothed = _normalised(alphas * messages)
                probabilities = self.chain_.step_probabilities(smoothed)
                steps = self._reported(probabilities)
                columns[0][frames] = steps
                columns[1][frames] = probabilities[np.arange(len(steps)), steps]
            else:
                for column, values in zip(columns, self._forecasts(alphas)):
                    column[frames] = values
        return Estimates(columns[0].astype(np.int64), *columns[1:])

    # -- shared maths ------------------------------------------------------------------------------

    def _step_likelihoods(self, observations: np.ndarray, repeats: np.ndarray) -> np.ndarray:
        """``(rows, steps)`` likelihoods: rows are frames of a trial, or streams of a bank."""
        return self.evidence_.step_likelihoods(observations, repeats)

    def _forecasts(self, alphas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per row of filtered distributions: step, its probability, seconds left in it (NaN in the last step), in the task."""
        probabilities = self.chain_.step_probabilities(alphas)
        rows = np.arange(len(alphas))
        steps = self._reported(probabilities)
        confidence = probabilities[rows, steps]
        to_end = self.chain_.step_probabilities(alphas * self._to_step_end)[rows, steps] / confidence
        step_left = np.where(steps == self.task.n_steps - 1, np.nan, to_end * self.dt)
        return steps, confidence, step_left, alphas @ self._to_last_step * self.dt

    def _step_starts(self, alpha: np.ndarray, step: int) -> tuple[float, ...]:
        """Expected seconds until each later step begins, given the current step (and that it is reached)."""
        states = self.chain_.states_of[step]
        weights = alpha[states]
        reach = weights @ self.chain_.reach[states, step + 1 :]
        frames = weights @ self.chain_.reached_frames[states, step + 1 :]
        return tuple((frames / reach * self.dt).tolist())

    # -- saving ------------------------------------------------------------------------------------

    def save(self, path: str | Path) -> Path:
        """Write the fitted model as JSON (parameters, durations, evidence, training trials); returns the path."""
        if not hasattr(self, "evidence_"):
            raise DataError("hsmm: nothing to save; call fit() first")
        document = {
            "format": FORMAT,
            "method": self.name,
            "task": self.task.name,
            "n_steps": self.task.n_steps,
            "n_actions": self.task.n_actions,
            "params": self.get_params(),
            "durations": self.durations_,
            "short_step_bias": self.short_step_bias_,
            "evidence": self.evidence_.to_dict(),
            "trained_on": self.trained_on_,
        }
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(document, indent=1) + "\n")
        return path

    @classmethod
    def load(cls, path: str | Path, fitted: FittedTask, **inference_settings: Any) -> HSMM:
        """The tracker saved at ``path`` by :meth:`save`, for ``fitted``'s task (every parameter is the fit's)."""
        cls.check_inference_settings(path, inference_settings)
        path = Path(path)
        try:
            document = json.loads(path.read_text())
        except OSError as error:
            raise DataError(f"{path}: cannot read saved hsmm ({error.strerror})") from error
        except json.JSONDecodeError as error:
            raise DataError(f"{path}: not a saved hsmm (invalid JSON: {error})") from error
        expected = {"format": FORMAT, "method": cls.name, "task": fitted.task.name,
                    "n_steps": fitted.task.n_steps, "n_actions": fitted.task.n_actions}
        for field, value in expected.items():
            if not isinstance(document, dict) or document.get(field) != value:
                found = document.get(field) if isinstance(document, dict) else type(document).__name__
                raise DataError(f"{path}: field {field!r} is {found!r}, expected {value!r}")
        try:
            tracker = cls(fitted, **document["params"])
            tracker.trained_on_ = list(document["trained_on"])
            tracker.durations_ = {k: [float(x) for x in document["durations"][k]] for k in ("mean_frames", "std_frames", "skip")}
            # Files written before the bias existed reported the most probable step.
            bias = float(document.get("short_step_bias", 0.0))
            tracker._install(tracker.durations_, Evidence.from_dict(document["evidence"]), bias)
        except (KeyError, TypeError, ValueError) as error:
            raise DataError(f"{path}: saved hsmm is incomplete or malformed ({type(error).__name__}: {error})") from error
        return tracker


class StreamBank:
    """Many independent streams of one fitted :class:`HSMM`, updated together (vectorised across streams).

    ``update(observations)`` takes one frame of every stream, ``(n_streams,)`` action indices or
    ``(n_streams, n_actions)`` probabilities, and returns every stream's step; the maths is the
    tracker's own (its chain and evidence), with one row per stream in ``posterior_``. The bank
    computes in float32, half the memory traffic of the tracker's float64, so a stream's step can
    differ from a lone tracker's only where two steps are equally probable to seven digits. It
    does not lag: ``tracker.lag_s`` must be 0.
    """

    dtype = np.float32

    def __init__(self, tracker: HSMM, n_streams: int) -> None:
        if not isinstance(tracker, HSMM):
            raise DataError(f"hsmm stream bank: needs a fitted hsmm tracker, got {type(tracker).__name__}")
        if not isinstance(n_streams, (int, np.integer)) or isinstance(n_streams, bool):
            raise DataError(f"hsmm stream bank: n_streams must be an int, got {n_streams!r}")
        if tracker.lag_frames:
            raise DataError("hsmm stream bank: a lagged tracker cannot run in a bank; use lag_s=0")
        if not hasattr(tracker, "chain_"):
            raise DataError("hsmm stream bank: the tracker is not fitted yet; call fit() or HSMM.load() first")
        if int(n_streams) < 1:
            raise DataError(f"hsmm stream bank: n_streams must be at least 1, got {n_streams}")
        self.tracker = tracker
        self.n_streams = int(n_streams)
        self._chain = tracker.chain_.astype(self.dtype)
        self._table = tracker._table.astype(self.dtype).reshape(-1, self._chain.n_states)
        shape = (self.n_streams, self._chain.n_states)
        self._buffers = (np.empty(shape, self.dtype), np.empty(shape, self.dtype))
        self._likelihood = np.empty(shape, self.dtype)
        self._scratch = np.empty((self.n_streams, self._chain.n_states - 1), self.dtype)
        self.reset()

    def reset(self) -> None:
        """Start every stream anew."""
        self.posterior_ = None
        self.previous_ = np.full(self.n_streams, -1)

    def update(self, observations: np.ndarray) -> np.ndarray:
        """One frame of every stream; returns each stream's step ``(n_streams,)``, chosen as the tracker chooses."""
        observations = self._checked(np.asarray(observations))
        top = top_actions(observations)
        repeats = top == self.previous_
        if observations.ndim == 1:
            # Rows of the (repeat, action) table: repeat * n_actions + action.
            np.take(self._table, repeats * self.tracker.task.n_actions + observations, axis=0, out=self._likelihood)
        else:
            self._likelihood[:] = self.tracker._step_likelihoods(observations, repeats)[:, self._chain.step_of_state]
        out = self._buffers[1] if self.posterior_ is self._buffers[0] else self._buffers[0]
        posterior, total = self._chain.filter_step(self.posterior_, self._likelihood, out=out, scratch=self._scratch)
        if not (total > 0.0).all():
            raise DataError(f"hsmm stream bank: stream {int(np.flatnonzero(~(total[:, 0] > 0))[0])}'s observation has no probability")
        self.posterior_, self.previous_ = posterior, top
        return self.tracker._reported(self._chain.step_probabilities(posterior))

    def _checked(self, observations: np.ndarray) -> np.ndarray:
        n, k = self.n_streams, self.tracker.task.n_actions
        if observations.shape == (n,) and np.issubdtype(observations.dtype, np.integer):
            if observations.min() < 0 or observations.max() >= k:
                raise DataError(f"hsmm stream bank: action indices must lie in 0..{k - 1}, found {observations.min()}..{observations.max()}")
            return observations
        if observations.shape == (n, k) and np.issubdtype(observations.dtype, np.floating):
            if not np.isfinite(observations).all() or (observations < 0).any():
                raise DataError("hsmm stream bank: probabilities must be finite and non-negative")
            if self.tracker.top1:
                return observations.argmax(axis=1)
            return observations
        raise DataError(
            f"hsmm stream bank: expected ({n},) action indices or ({n}, {k}) probabilities, "
            f"got an array of shape {observations.shape} and type {observations.dtype}"
        )


def _check_choice(parameter: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise DataError(f"hsmm: parameter {parameter!r} must be one of {', '.join(map(repr, choices))}, got {value!r}")


def _normalised(rows: np.ndarray) -> np.ndarray:
    return rows / rows.sum(axis=1, keepdims=True)
