"""What an observation says about the step: the evidence model of the hsmm, learned on training trials.

**Hard input.** ``B[s, o] = P(observed action o | true step s)`` is counted on the training trials'
observations under the run's own input source (the simulated noise at that level, a recognizer's
outputs), Dirichlet-smoothed. By default every step with the same action shares one row, counted
over all of them (``per_step=False``): the input depends on the action a worker performs, not on
which repetition of it this is, and rows counted apart differ by sampling noise that a long step
accumulates into false evidence for a later repetition. ``per_step=True`` counts each step apart,
shrunk towards its action's shared row by ``TIE_FRAMES`` frames.

**Runs of errors.** A recognizer's mistakes last seconds, not frames. The model says so: with
probability ``rho`` a frame repeats the previous frame's observation, otherwise the step emits
afresh, ``P(o_t | s, o_t-1) = rho [o_t = o_t-1] + (1 - rho) B[s, o_t]``. Within a step the
observations then still occur at the rates ``B`` says, so ``B`` is counted over every frame, and
``rho`` is fitted by EM given ``B`` on the training trials (there the steps are known; the hidden
variable is whether a frame repeated or was emitted): a run of one observation counts about once,
and the simulated noise, whose errors are independent, gets ``rho`` near 0. Fitting ``B`` inside
the same EM, from the frames judged fresh, was the first design: with few training trials a
Dirichlet pseudo-count outweighs those few frames, the flattened ``B`` makes every repeat look
likelier still, and the fit can run away to ``rho`` near 1 with no evidence left.

**Soft input.** A recognizer's probability vector q is its posterior over the true action, so
(the hybrid HMM/network rule) ``q(a) / pi(a)`` is proportional to the likelihood of the frame
under action a, with ``pi`` the class prior, measured as the mean output on the training trials:
a class the recognizer favours everywhere, null above all, is then no evidence. With
``w = (q / pi) / sum(q / pi)``, ``l(s) = sum_a B[s, a] w(a)``, where ``B[s, a]`` is now the share of
the frames of the steps with s's action whose *labelled* action is a on the training trials. Persistence is fitted by EM as
for hard input; a frame repeats when its most probable action is the previous frame's. Fed a
one-hot vector, a tracker fitted on hard input computes exactly its hard likelihood.

**Soft input, pooled with its most probable action.** The vector read as a posterior keeps the
recognizer's confidence but trusts a calibration the released vectors do not have; its most
probable action, with its confusions counted on the training trials as for hard input, is
calibrated but blind to the confidence. The soft likelihood is their geometric pool,
``l_soft ** (1 - w) * l_top ** w`` with ``w = top_weight`` (each with its own persistence): on the
development folds the pool at 0.5 scored above either alone with every recognizer but one
(README, "How a probability vector is read").

**Temper.** The likelihood may be raised to a power ``temper`` (1 unless set): a flatter
evidence for a recognizer whose errors the persistence model does not capture.

**Drawing.** The model also generates: :meth:`Evidence.sample` draws a trial's hard observations
given its steps, and :class:`VectorBank` shows drawn actions as a recognizer's own probability
vectors (the sampled trials of ``trial-lstm``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from stagetrack.task import Task
from stagetrack.trial import Trial

#: Pseudo-count added to every (step, action) cell and to the class prior.
DIRICHLET = 1.0
#: Weight, in frames, of the pooled counts of the steps with the same action in a step's own
#: emission (``per_step=True``).
TIE_FRAMES = 50.0
#: EM iterations for the persistence (each a few vector operations over the distinct training frames).
EM_ITERATIONS = 60
#: Where EM starts the repeat probability.
START_PERSISTENCE = 0.5
_PROBE = np.random.default_rng(20240607)


@dataclass(frozen=True)
class Evidence:
    """The likelihood of an observation under every step: emissions, class prior, persistence, temper."""

    emission: np.ndarray
    prior: np.ndarray
    persistence: float = 0.0
    temper: float = 1.0
    #: Soft input: the evidence of the vectors' most probable actions, counted as for hard input,
    #: and its weight in the pooled likelihood (0: the vector alone).
    top: Evidence | None = None
    top_weight: float = 0.0

    def with_temper(self, temper: float) -> Evidence:
        """The same evidence raised to another power."""
        return replace(self, temper=float(temper))

    def step_likelihoods(self, observations: np.ndarray, repeats: np.ndarray) -> np.ndarray:
        """``(rows, steps)`` likelihoods of rows of observations: action indices ``(rows,)`` or probabilities ``(rows, K)``.

        ``repeats[i]`` says whether row i's most probable action is that of the frame before it.
        """
        likelihood = self._untempered(observations, repeats)
        if observations.ndim == 2 and self.top is not None and self.top_weight > 0.0:
            counted = self.top._untempered(top_actions(observations), repeats)
            likelihood = likelihood ** (1.0 - self.top_weight) * counted**self.top_weight
        return likelihood if self.temper == 1.0 else likelihood**self.temper

    def _untempered(self, observations: np.ndarray, repeats: np.ndarray) -> np.ndarray:
        if observations.ndim == 1:
            fresh = self.emission[:, observations].T
        else:
            weights = observations / self.prior
            weights /= weights.sum(axis=1, keepdims=True)
            fresh = weights @ self.emission.T
        return self.persistence * repeats[:, None] + (1.0 - self.persistence) * fresh

    def hard_table(self) -> np.ndarray:
        """``(2, K, steps)``: the likelihood of every action index, after a different (0) or the same (1) action."""
        actions = np.arange(self.emission.shape[1])
        return np.stack([self.step_likelihoods(actions, np.full(len(actions), repeat)) for repeat in (False, True)])

    def sample(self, steps: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Hard observations of a trial whose per-frame steps are ``steps``, drawn from this model.

        Every frame repeats the previous frame's observation with probability ``persistence``, else
        its step emits afresh from its row of ``emission`` (the temper and the pooled top-1 evidence,
        which shape the likelihood only, play no part).
        """
        rows = self.emission[np.asarray(steps)]
        fresh = (rows.cumsum(axis=1) < rng.random((len(rows), 1))).sum(axis=1).clip(max=rows.shape[1] - 1)
        emits = rng.random(len(rows)) >= self.persistence
        emits[:1] = True
        # A repeating frame shows what the last frame that emitted showed.
        last_emitted = np.maximum.accumulate(np.where(emits, np.arange(len(rows)), 0))
        return fresh[last_emitted]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values."""
        return {"emission": self.emission.tolist(), "prior": self.prior.tolist(),
                "persistence": self.persistence, "temper": self.temper,
                "top": None if self.top is None else self.top.to_dict(), "top_weight": self.top_weight}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> Evidence:
        """The evidence written by :meth:`to_dict` (without ``top``, as saved before it existed: none)."""
        top = values.get("top")
        return cls(np.asarray(values["emission"], dtype=float), np.asarray(values["prior"], dtype=float),
                   float(values["persistence"]), float(values["temper"]),
                   None if top is None else cls.from_dict(top), float(values.get("top_weight", 0.0)))


def top_actions(observations: np.ndarray) -> np.ndarray:
    """The most probable action of every row: the indices themselves for hard input."""
    return observations if observations.ndim == 1 else observations.argmax(axis=1)


def repeated(observations: np.ndarray) -> np.ndarray:
    """Per frame of one trial: is its most probable action that of the frame before (never at frame 0)."""
    top = top_actions(observations)
    return np.r_[False, top[1:] == top[:-1]]


def fit_evidence(
    task: Task, trials: Sequence[Trial], observations: list[np.ndarray], per_step: bool = False, top_weight: float = 0.0
) -> Evidence:
    """Emissions, class prior and persistence fitted on training trials and their observations.

    ``observations[i]`` are trial i's action indices or probability vectors (one kind for all).
    Hard: emissions counted over every frame. Soft: emissions from the trials' action labels (the
    recognizer's vector is its posterior over the true action), and, pooled with weight
    ``top_weight``, the hard evidence of the vectors' most probable actions. Persistence by EM
    given the emissions. ``per_step``: a row per step (shrunk towards its action's) instead of one per action.
    """
    n_actions = task.n_actions
    frames = np.concatenate([_as_vectors(o, n_actions) for o in observations])
    steps = np.concatenate([t.steps for t in trials])
    soft = observations[0].ndim == 2
    prior = (frames.sum(axis=0) + DIRICHLET) / (len(frames) + n_actions * DIRICHLET)
    could_repeat = max(len(frames) - len(observations), 1)
    counted = np.eye(n_actions)[np.concatenate([t.actions for t in trials])] if soft else frames
    emission = _smoothed(task, _step_counts(task, steps, counted), per_step)
    # EM only needs each distinct (step, repeat, observation) once, with its count: a few hundred
    # rows for hard input or for outputs that are constant over runs, instead of every frame.
    rows = np.column_stack([steps, np.concatenate([repeated(o) for o in observations]), frames])
    # Rows are told apart by a random projection (np.unique on whole rows sorts them, ~50x slower).
    _, first, which = np.unique(rows @ _PROBE.random(rows.shape[1]), return_index=True, return_inverse=True)
    rows, counts = rows[first], np.bincount(which)
    true_steps, repeats = rows[:, 0].astype(np.int64), rows[:, 1] > 0
    weights = rows[:, 2:] / prior
    weights /= weights.sum(axis=1, keepdims=True)
    # The emissions are fixed, so is every row's likelihood of being emitted afresh.
    fresh = np.einsum("fk,fk->f", weights, emission[true_steps])
    persistence = START_PERSISTENCE
    for _ in range(EM_ITERATIONS):
        repeat = np.where(repeats, persistence / (persistence + (1.0 - persistence) * fresh), 0.0)
        persistence = float(repeat @ counts / could_repeat)
    if not soft or top_weight == 0.0:
        return Evidence(emission, prior, persistence)
    top = fit_evidence(task, trials, [top_actions(o) for o in observations], per_step)
    return Evidence(emission, prior, persistence, top=top, top_weight=float(top_weight))


def fixed_evidence(task: Task, p_match: float) -> Evidence:
    """The paper's untrained evidence: each step shows its action with ``p_match``, the rest uniform; no persistence."""
    from stagetrack.trackers.hmm import emission_matrix

    uniform = np.full(task.n_actions, 1.0 / task.n_actions)
    return Evidence(emission_matrix(task.step_actions, task.n_actions, p_match), uniform)


def _as_vectors(observations: np.ndarray, n_actions: int) -> np.ndarray:
    if observations.ndim == 1:
        return np.eye(n_actions)[observations]
    return np.asarray(observations, dtype=float)


def _step_counts(task: Task, steps: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """(steps, K) sums of the frames' observation vectors by true step."""
    return np.eye(task.n_steps)[steps].T @ frames


def _smoothed(task: Task, counts: np.ndarray, per_step: bool) -> np.ndarray:
    """Rows of P(observation | step): its action's pooled counts, or (``per_step``) the step's own
    counts plus TIE_FRAMES frames of those."""
    actions = task.step_actions
    pooled = np.zeros_like(counts)
    for action in np.unique(actions):
        same = actions == action
        total = counts[same].sum(axis=0) + DIRICHLET
        pooled[same] = total / total.sum()
    if not per_step:
        return pooled
    return (counts + TIE_FRAMES * pooled) / (counts.sum(axis=1, keepdims=True) + TIE_FRAMES)


@dataclass(frozen=True)
class VectorBank:
    """A recognizer's real probability vectors, to show drawn top-1 outputs as that recognizer would.

    :meth:`Evidence.sample` draws the most probable action of every frame; a tracker fed vectors
    needs the vectors too. A drawn run of action c, begun where the labelled action is a, is
    shown as a stretch of the recognizer's own consecutive vectors on the training trials: from a
    random frame labelled a whose most probable action is c (any frame whose most probable action
    is c where none is labelled a), for as long as the real frames keep c, then from another such
    frame. So the vectors keep the recognizer's confidence and how it drifts within a run. A
    class the recognizer never put first on the training trials is shown one-hot.
    """

    vectors: np.ndarray
    #: Per frame: the end (exclusive) of the real run of its most probable action that holds it.
    run_ends: np.ndarray
    #: Frames per ``labelled action * K + most probable action``, and per most probable action alone.
    by_pair: dict[int, np.ndarray]
    by_top: dict[int, np.ndarray]

    @classmethod
    def of(cls, trials: Sequence[Trial], vectors: list[np.ndarray]) -> VectorBank:
        """The bank of the recognizer's vectors ``vectors[i]`` of training trial ``trials[i]``."""
        frames = np.concatenate(vectors).astype(np.float32)
        top = frames.argmax(axis=1)
        labelled = np.concatenate([t.actions for t in trials])
        starts = ~np.concatenate([repeated(v) for v in vectors])
        boundaries = np.r_[np.flatnonzero(starts), len(frames)]
        run_ends = boundaries[1:][np.cumsum(starts) - 1]
        return cls(frames, run_ends, _frames_by(labelled * frames.shape[1] + top), _frames_by(top))

    def dress(self, drawn: np.ndarray, labelled: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``(frames, K)`` vectors for a trial's drawn most probable actions ``drawn`` and labelled actions ``labelled``."""
        n_actions = self.vectors.shape[1]
        out = np.empty((len(drawn), n_actions), dtype=np.float32)
        edges = np.r_[np.flatnonzero(~repeated(drawn)), len(drawn)]
        for start, end in zip(edges[:-1], edges[1:]):
            action = int(drawn[start])
            pool = self.by_pair.get(int(labelled[start]) * n_actions + action, self.by_top.get(action))
            if pool is None:
                out[start:end] = np.eye(n_actions, dtype=np.float32)[action]
                continue
            while start < end:
                frame = int(rng.choice(pool))
                length = min(end - start, int(self.run_ends[frame]) - frame)
                out[start:start + length] = self.vectors[frame:frame + length]
                start += length
        return out


def _frames_by(keys: np.ndarray) -> dict[int, np.ndarray]:
    """The frame indices of every distinct value of ``keys``, in frame order."""
    distinct, which = np.unique(keys, return_inverse=True)
    groups = np.split(np.argsort(which, kind="stable"), np.cumsum(np.bincount(which))[:-1])
    return dict(zip(distinct.tolist(), groups))
