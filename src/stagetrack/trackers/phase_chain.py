"""The expanded-state (phase-type) chain of a task's steps, on which :class:`~stagetrack.trackers.hsmm.HSMM` filters.

A step's duration is modelled by a run of *phases*: the chain stays in a phase with probability
``1 - p`` and moves to the next with ``p``, so the time spent in ``r`` phases is a negative binomial
whose mean ``r / p`` and variance ``r (1 - p) / p**2`` match the step's fitted duration (``r`` at
most :data:`MAX_PHASES`). After its last phase a step overruns with probability ``overtime``: one
more state with a geometric stay (of the step's mean duration, or a multiple), which gives the long right tail of
real step times (a worker who struggles with a leg) without widening the body of the distribution.
Leaving a step enters the next one, or skips it with its fitted skip probability (at most
:data:`MAX_SKIPS` in a row); the first step may be skipped at the start; the last step absorbs.

The transitions are a diagonal (stay), a superdiagonal (advance within a step) and a small block
from each step's exit states to the first states of later steps, so a frame costs a few vector
operations, O(states) = O(S r), for one stream or a matrix of many. States of a step are
contiguous, so step probabilities are sums over slices. Expected remaining times follow in closed
form from linear systems solved once per chain.
"""

from __future__ import annotations

import copy

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import splu

#: Most phases per step. r phases make the duration's coefficient of variation at least
#: 1/sqrt(r) (0.18 for 32): enough for HA4M's tight 3 s steps at 30 fps, and a step is at most
#: 33 states, so the HA4M chain has ~600 states.
MAX_PHASES = 32
#: Most steps skipped in a row (the real Lack trials skip two in a row once in 44 trials).
MAX_SKIPS = 2
#: Backward messages are rescaled every this many frames: a frame's likelihoods shrink a message by
#: at most ~1e-8 (the smallest smoothed emission), so eight frames stay far inside float64's range.
RESCALE_EVERY = 8


def negative_binomial_phases(mean_frames: np.ndarray, std_frames: np.ndarray, max_phases: int) -> tuple[np.ndarray, np.ndarray]:
    """Per step, the number of phases r and the exit probability p whose negative binomial matches mean and std.

    r = mean² / (var + mean), rounded and clipped to 1..``max_phases``; p = r / mean. With fewer
    phases than the moments ask for, the variance comes out larger than fitted, never smaller.
    """
    mean = np.maximum(np.asarray(mean_frames, dtype=float), 1.0)
    variance = np.asarray(std_frames, dtype=float) ** 2
    phases = np.clip(np.round(mean**2 / (variance + mean)), 1, max_phases).astype(np.int64)
    return phases, np.minimum(phases / mean, 1.0)


class PhaseChain:
    """The chain's states, sparse transitions and the expected-time tables of a task's steps.

    ``mean_frames``, ``std_frames``: the duration of every step in frames (the last step's is
    ignored: it absorbs); ``skip[s]``: the probability that step s is left out (``skip[0]``: that a
    trial starts without the leading null step; the last entry is ignored); ``overtime``: the
    probability that a step overruns, by a geometric extra whose mean is ``overtime_scale`` times the
    step's mean; ``geometric=True`` gives every step a single phase with exit
    probability 1/mean and no overtime (the duration model of a plain HMM).
    """

    def __init__(
        self,
        mean_frames: np.ndarray,
        std_frames: np.ndarray,
        skip: np.ndarray,
        overtime: float,
        overtime_scale: float = 1.0,
        max_phases: int = MAX_PHASES,
        geometric: bool = False,
    ) -> None:
        mean_frames = np.maximum(np.asarray(mean_frames, dtype=float), 1.0)
        n_steps = len(mean_frames)
        if geometric:
            phases, exit_p = np.ones(n_steps, np.int64), 1.0 / mean_frames
            overtime = 0.0
        else:
            phases, exit_p = negative_binomial_phases(mean_frames, std_frames, max_phases)
        # The last step lasts to the end of the trial: no duration to model, so one state that never leaves.
        phases[-1] = 1
        extra = 1 if overtime > 0 else 0
        sizes = phases + extra
        sizes[-1] = 1
        self.n_steps = n_steps
        self.phases = phases
        self.exit = exit_p
        self.first_state = np.r_[0, np.cumsum(sizes)[:-1]].astype(np.int64)
        #: The contiguous states of every step, as slices (views, where a mask would copy).
        self.states_of = [slice(int(a), int(b)) for a, b in zip(self.first_state, np.cumsum(sizes))]
        self.n_states = int(sizes.sum())
        self.step_of_state = np.repeat(np.arange(n_steps), sizes)
        skip = np.clip(np.asarray(skip, dtype=float), 0.0, 1.0)
        self._build(mean_frames * overtime_scale, skip, overtime)
        self.start = np.zeros(self.n_states)
        for step, probability in self._entries(-1, skip):
            self.start[self.first_state[step]] += probability
        self._expected_times()

    # -- construction ------------------------------------------------------------------------------

    def _entries(self, step: int, skip: np.ndarray) -> list[tuple[int, float]]:
        """Where the chain goes on leaving ``step`` (-1: at the start): (step entered, probability)."""
        last = self.n_steps - 1
        entries, reaching = [], 1.0
        for target in range(step + 1, step + 2 + MAX_SKIPS):
            if target >= last:
                entries.append((last, reaching))
                return entries
            skipped = skip[target] if target < step + 1 + MAX_SKIPS else 0.0
            entries.append((target, reaching * (1.0 - skipped)))
            reaching *= skipped
            if reaching == 0.0:
                break
        return entries

    def _build(self, overtime_frames: np.ndarray, skip: np.ndarray, overtime: float) -> None:
        """The transitions in three parts: stay in a state, advance to the next state of the step, exit the step.

        ``stay[i]`` and ``advance[i]`` (to state i + 1, within the step: the next phase or the
        overtime state) are vectors; leaving a step goes from one of its ``exit_states`` (the last
        phase, the overtime state) to the first state of a later step, ``exit_matrix[e, s]``.
        """
        n = self.n_states
        self.stay, self.advance = np.zeros(n), np.zeros(n)
        exit_states, exit_rows = [], []
        for step in range(self.n_steps - 1):
            first, r, p = self.first_state[step], self.phases[step], self.exit[step]
            body = np.arange(first, first + r)
            self.stay[body] = 1.0 - p
            self.advance[body[:-1]] = p
            leaving = [(body[-1], p * (1.0 - overtime))]
            if overtime > 0:
                tail = first + r
                tail_exit = 1.0 / max(overtime_frames[step], 1.0)
                self.advance[body[-1]] = p * overtime
                self.stay[tail] = 1.0 - tail_exit
                leaving.append((tail, tail_exit))
            for state, p_leave in leaving:
                row = np.zeros(self.n_steps)
                for target, probability in self._entries(step, skip):
                    row[target] += p_leave * probability
                exit_states.append(state)
                exit_rows.append(row)
        self.stay[self.first_state[-1]] = 1.0
        self.exit_states = np.array(exit_states, dtype=np.int64)
        self.exit_matrix = np.array(exit_rows).reshape(-1, self.n_steps)
        targets = self.first_state[np.nonzero(self.exit_matrix)[1]]
        states = np.arange(n)
        self.transitions = sparse.csr_matrix(
            (
                np.r_[self.stay, self.advance[:-1], self.exit_matrix[np.nonzero(self.exit_matrix)]],
                (np.r_[states, states[:-1], self.exit_states[np.nonzero(self.exit_matrix)[0]]],
                 np.r_[states, states[1:], targets]),
            ),
            shape=(n, n),
        )
        self.transitions.eliminate_zeros()

    def _expected_times(self) -> None:
        """Solve once for the expected frames until the step ends, the last step begins, each step begins."""
        n, last_step = self.n_states, self.n_steps - 1
        T = self.transitions.tocsr()
        step_of = self.step_of_state
        open_states = step_of < last_step
        coo = T.tocoo()
        within = step_of[coo.row] == step_of[coo.col]
        same = sparse.csr_matrix((coo.data[within], (coo.row[within], coo.col[within])), shape=T.shape)
        # Frames until the next step begins, counting this one's transition: g = 1 + T_same g.
        self.frames_to_step_end = np.full(n, np.nan)
        self.frames_to_step_end[open_states] = _solve(same, open_states, np.ones(open_states.sum()))
        # Frames until the last step begins: h = 1 + T_open h; 0 once there.
        self.frames_to_last_step = np.zeros(n)
        self.frames_to_last_step[open_states] = _solve(T, open_states, np.ones(open_states.sum()))
        # For every later step: the probability of reaching it (it may be skipped) and the expected
        # frames until it begins on the paths that reach it, E[frames · 1{reached}] (divided by
        # the reach where it is used: a weighted mean over states needs the two apart).
        self.reach = np.zeros((n, self.n_steps))
        self.reached_frames = np.zeros((n, self.n_steps))
        for target in range(1, self.n_steps):
            before = step_of < target
            into = np.asarray(T[:, step_of == target].sum(axis=1)).ravel()[before]
            lu = splu(sparse.identity(before.sum(), format="csc") - T[before][:, before].tocsc())
            reach = lu.solve(into)
            self.reach[before, target] = reach
            # Every transition on a reaching path adds a frame.
            self.reached_frames[before, target] = lu.solve(reach)
            self.reach[step_of == target, target] = 1.0

    # -- filtering ---------------------------------------------------------------------------------

    def forward(self, alpha: np.ndarray, out: np.ndarray | None = None, scratch: np.ndarray | None = None) -> np.ndarray:
        """One frame of the chain: the distribution over states after a transition (per row of a 2-d array).

        ``out``, if given, receives the result (it must not be ``alpha``); ``scratch``, of the
        shape of ``alpha[..., 1:]``, saves allocating a temporary (a bank of streams reuses both).
        """
        moved = np.multiply(alpha, self.stay, out=out)
        moved[..., 1:] += np.multiply(alpha[..., :-1], self.advance[:-1], out=scratch)
        moved[..., self.first_state] += alpha[..., self.exit_states] @ self.exit_matrix
        return moved

    def backward(self, beta: np.ndarray) -> np.ndarray:
        """The transitions applied to a backward message: (T beta)(i) = sum_j T[i, j] beta(j), per row."""
        moved = beta * self.stay
        moved[..., :-1] += self.advance[:-1] * beta[..., 1:]
        moved[..., self.exit_states] += beta[..., self.first_state] @ self.exit_matrix.T
        return moved

    def filter_step(
        self, alpha: np.ndarray | None, likelihood: np.ndarray, out: np.ndarray | None = None,
        scratch: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The filtered distribution after one more frame, and the normaliser (per row).

        ``alpha`` None starts a trial from the start distribution; ``out`` (not ``alpha``)
        receives the result, ``scratch`` is passed to :meth:`forward`. Normalising every frame
        keeps the numbers in range however long the trial.
        """
        joint = np.multiply(self.start, likelihood, out=out) if alpha is None else self.forward(alpha, out, scratch)
        if alpha is not None:
            joint *= likelihood
        total = joint.sum(axis=-1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            joint /= total
        return joint, total

    def astype(self, dtype: type) -> PhaseChain:
        """The same chain computing in another float type (a bank of many streams runs in float32)."""
        chain = copy.copy(self)
        for name in ("stay", "advance", "exit_matrix", "start"):
            setattr(chain, name, getattr(self, name).astype(dtype))
        return chain

    def lag_messages(self, step_likelihoods: np.ndarray, lag: int, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Backward messages over the next ``lag`` frames: row k ∝ p(o[t+1 .. t+lag] | state at t), t = start + k.

        ``step_likelihoods`` are the per-step likelihoods of consecutive frames ``(frames, steps)``;
        messages are computed for frames ``start .. stop - 1`` (all by default). Frames past the end
        of the array are absent: near the end a message covers fewer frames. Times a filtered
        distribution, a message gives the fixed-lag smoothed distribution of frame t.
        """
        n_frames = len(step_likelihoods)
        stop = n_frames if stop is None else stop
        likelihoods = step_likelihoods[start : min(stop + lag, n_frames)][:, self.step_of_state]
        beta = np.ones((stop - start, self.n_states))
        for k in range(lag, 0, -1):
            # Rows whose frame t has t + k inside the trial: a prefix of the block.
            n = min(stop, n_frames - k) - start
            if n <= 0:
                continue
            beta[:n] = self.backward(likelihoods[k : k + n] * beta[:n])
            if k % RESCALE_EVERY == 0 or k == 1:
                beta[:n] /= beta[:n].max(axis=1, keepdims=True)
        return beta

    # -- reading the distribution ------------------------------------------------------------------

    def step_probabilities(self, alpha: np.ndarray) -> np.ndarray:
        """Probability of every step (sums over each step's contiguous states), per row."""
        return np.add.reduceat(alpha, self.first_state, axis=-1)


def _solve(matrix: sparse.csr_matrix, keep: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x with (I - M[keep, keep]) x = rhs."""
    sub = matrix[keep][:, keep].tocsc()
    return splu(sparse.identity(sub.shape[0], format="csc") - sub).solve(rhs)
