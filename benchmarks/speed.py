"""Frames per second of every registered tracker on one core, with hard and with soft input.

    python benchmarks/speed.py [--methods baseline hmm ...] [--frames 100000] [--task ha4m_gear_train] [--out DIR]

The input is noisy synthetic trials of the task (every step's action for 1-4 s, 10 % of the
frames replaced by another action), tiled to the requested number of frames. Online trackers are
timed through their ``update`` loop, offline ones through ``predict``, one trial at a time, in
frames per second of CPU time.

What the per-frame input check of ``update`` costs: two copies of each online tracker are timed,
one as it is and one with the check bypassed (the protocol's ``_observation`` replaced by the
identity; for the rule trackers, which check inline, ``_observe`` replaced by the same run counting
without the checks, a soft vector reduced by a compiled ``argmax`` alone: the same numba call as
the tracker's but for its tests, and a little quicker than numpy's), both running every trial in
turn, in alternating order, over ``--repeats`` rounds; the check's share is ``1 - unchecked time /
checked time`` over all rounds, with its smallest and largest value in a single round (how far the
machine's noise moves it). Both are copies because a copy runs up to 1.5x faster than a tracker
that was built and fitted in place (Python lays out its attributes anew), which would swamp the
check. A bypass is used only if it follows a trial exactly as the tracker does and no longer
rejects an out-of-range action; otherwise the share is reported as missing rather than as free.

Prints a Markdown table; ``--out DIR`` also writes ``DIR/results.csv`` and ``DIR/config.json``
(command, versions, machine load), the run folder that ``benchmarks/readme_tables.py`` reads.
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path
from types import MethodType

import numba
import numpy as np
from threadpoolctl import threadpool_limits

from stagetrack.durations import fit_durations
from stagetrack.errors import DataError
from stagetrack.observations import add_noise
from stagetrack.run_folder import RunStart, script_command, write_measurements
from stagetrack.task import Task, load_task
from stagetrack.trackers import TRACKERS, Tracker, make_tracker
from stagetrack.trackers.baseline import CONFIRMING_FRAMES, _RuleTracker
from stagetrack.trial import Trial, make_trial

NOISE_LEVEL = 0.1
# The columns of a tracker whose check cannot be bypassed (an offline one): missing, not free.
NOT_CHECKED = dict.fromkeys(("unchecked_frames_per_s", "check_share", "check_share_min", "check_share_max"), float("nan"))
N_TRAINING_TRIALS = 5
# Speed does not depend on how well a network learned: one epoch is enough to time it.
FIT_PARAMS = {
    "task-lstm": {"epochs": 1, "min_steps": 0},
    "action-lstm": {"epochs": 1, "min_steps": 0},
    "trial-lstm": {"max_epochs": 1},
}


def walk_trial(task: Task, name: str, rng: np.random.Generator) -> Trial:
    """A trial that does every step in order, each for 1-4 seconds."""
    frames = rng.integers(int(task.fps), int(4 * task.fps), task.n_steps)
    return make_trial(task, name, np.repeat(task.step_actions, frames), task.fps)


def soft_observations(hard: np.ndarray, n_actions: int, rng: np.random.Generator) -> np.ndarray:
    """A recognizer's soft output for the actions ``hard``: half its mass on each, the rest spread at random."""
    soft = 0.5 * rng.dirichlet(np.ones(n_actions), len(hard))
    soft[np.arange(len(hard)), hard] += 0.5
    return soft


def long_input(trials: list[Trial], n_frames: int, rng: np.random.Generator) -> dict[str, list[np.ndarray]]:
    """Hard and soft observations of ``n_frames`` frames in all: the trials' noisy actions, tiled.

    Each kind is a list of per-trial arrays, so that trackers are reset at every trial boundary
    rather than sitting in the last step for most of the input.
    """
    task = trials[0].task
    lengths = [t.n_frames for t in trials]
    boundaries = np.cumsum(np.resize(lengths, n_frames // min(lengths) + 1))
    boundaries = boundaries[boundaries < n_frames]
    ideal = np.resize(np.concatenate([t.ideal_actions for t in trials]), n_frames)
    hard = add_noise(ideal, task.n_actions, NOISE_LEVEL, rng)
    soft = soft_observations(hard, task.n_actions, rng)
    # What a recognizer hands over frame by frame: Python ints, or float64 vectors.
    return {"hard": [part.tolist() for part in np.split(hard, boundaries)], "soft": list(np.split(soft, boundaries))}


def frames_per_second(tracker: Tracker, trials: list[np.ndarray]) -> float:
    """How many frames the tracker gets through per second of CPU time, over trials of observations."""
    return sum(len(o) for o in trials) / sum(cpu_seconds(tracker, o) for o in trials)


def cpu_seconds(tracker: Tracker, observations) -> float:
    """CPU time (``time.process_time``, so that other work on a shared machine does not count) of one trial.

    Online trackers run ``update`` frame by frame from a reset, offline ones ``predict``.
    """
    start = time.process_time()
    if tracker.online:
        tracker.reset()
        update = tracker.update
        for observation in observations:
            update(observation)
    else:
        tracker.predict(np.asarray(observations))
    return time.process_time() - start


def with_and_without_check(tracker: Tracker, sample: list) -> tuple[Tracker, Tracker] | None:
    """Two copies of an online tracker, alike but for the per-frame input check: kept, and bypassed.

    Both copies have the checking method set on the instance (the class's own, or the bypass), so
    that they differ in nothing else. The bypass counts only if it follows ``sample`` (valid
    observations of one trial) exactly as the tracker does and no longer rejects an out-of-range
    action; otherwise None.
    """
    name, bypass = ("_observe", _count_run) if isinstance(tracker, _RuleTracker) else ("_observation", _identity)
    checked, free = copy.deepcopy(tracker), copy.deepcopy(tracker)
    setattr(checked, name, MethodType(getattr(type(tracker), name), checked))
    setattr(free, name, MethodType(bypass, free))
    if _steps(free, sample) != _steps(tracker, sample):
        return None
    free.reset()
    try:
        free.update(free.task.n_actions)  # out of range: only a check would call this a DataError
    except DataError:
        return None
    except Exception:  # noqa: BLE001 - unchecked, the tracker fails however its arithmetic fails
        pass
    return checked, free


def _identity(tracker: Tracker, observation, nan_check: bool = True):
    """The protocol's ``_observation`` without its checks."""
    return observation


def _count_run(tracker: _RuleTracker, observation) -> int:
    """The rule trackers' ``_observe`` without its checks: the action, and the run of equal frames."""
    action = observation if type(observation) is int else _argmax(observation)
    if action == tracker.last_action_:
        tracker.run_length_ = min(tracker.run_length_ + 1, CONFIRMING_FRAMES)
    else:
        tracker.last_action_ = action
        tracker.run_length_ = 1
    return action


# Not cached on disk: the test loads this script as a module without a name, whose cache file
# a later run of the script cannot load.
@numba.njit
def _argmax(vector) -> int:
    """``most_probable_action`` without its tests of length and finiteness."""
    return vector.argmax()


def _steps(tracker: Tracker, observations: list) -> list[int]:
    tracker.reset()
    return [tracker.update(o) for o in observations]


def timed(tracker: Tracker, inputs: dict[str, list], repeats: int) -> list[dict]:
    """Frames per second per input kind, and the input check's share of an update where it can be bypassed."""
    rows = []
    for kind, observations in inputs.items():
        pair = with_and_without_check(tracker, observations[0]) if tracker.online else None
        if pair is None:
            rate = max(frames_per_second(tracker, observations) for _ in range(repeats))
            rows.append({"method": tracker.name, "input": kind, "frames_per_s": rate, **NOT_CHECKED})
            continue
        spent = np.zeros((repeats, 2))
        for round_ in range(repeats):
            for i, trial in enumerate(observations):
                # Both copies run each trial in turn, in alternating order, so that a change of the
                # machine's load between two timings falls on both alike.
                for which in (0, 1) if (i + round_) % 2 == 0 else (1, 0):
                    spent[round_, which] += cpu_seconds(pair[which], trial)
        checked, unchecked = spent.sum(axis=0)
        round_shares = 1 - spent[:, 1] / spent[:, 0]
        frames = repeats * sum(len(o) for o in observations)
        rows.append({"method": tracker.name, "input": kind, "frames_per_s": frames / checked,
                     "unchecked_frames_per_s": frames / unchecked, "check_share": 1 - unchecked / checked,
                     "check_share_min": round_shares.min(), "check_share_max": round_shares.max()})
    return rows


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command-line options (``argv`` as ``sys.argv[1:]``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", nargs="+", default=list(TRACKERS), choices=list(TRACKERS), metavar="METHOD")
    parser.add_argument("--frames", type=int, default=100_000, help="frames of input per run (default 100000)")
    parser.add_argument("--task", default="ha4m_gear_train", help="built-in task name or task file")
    parser.add_argument("--repeats", type=int, default=3, help="timing rounds (default 3)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="run folder to write results.csv and config.json to")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    """Time every requested method and print the table, the notes and the command line."""
    started = RunStart.now()
    args = parse_args(argv)
    rng = np.random.default_rng(args.seed)
    task = load_task(args.task)
    trials = [walk_trial(task, f"speed-{i}", rng) for i in range(N_TRAINING_TRIALS)]
    fitted = fit_durations(task, trials)
    inputs = long_input(trials, args.frames, rng)

    rows, notes = [], []
    for method in args.methods:
        try:
            tracker = make_tracker(method, fitted, **FIT_PARAMS.get(method, {})).fit(trials)
        except ImportError as error:
            notes.append(f"{method}: skipped, cannot import ({error})")
            continue
        with threadpool_limits(1):
            if "torch" in sys.modules:
                sys.modules["torch"].set_num_threads(1)
            rows += timed(tracker, inputs, args.repeats)

    # As it is rerun from the repository root, wherever this copy of the script lies.
    command = script_command(__file__, sys.argv[1:])
    print(f"{task.name}: {args.frames} frames, {task.n_steps} steps, {task.n_actions} actions, one thread\n")
    print("| method | input | frames/s | input check |\n| --- | --- | ---: | ---: |")
    for row in rows:
        share = "–" if row["check_share"] != row["check_share"] else (
            f"{100 * row['check_share']:.1f} % ({100 * row['check_share_min']:.1f} to {100 * row['check_share_max']:.1f})"
        )
        print(f"| {row['method']} | {row['input']} | {row['frames_per_s']:,.0f} | {share} |")
    for note in notes:
        print(f"\n- {note}")
    print(f"\ncommand: {command}")
    if args.out is not None:
        write_measurements(args.out, rows, command, notes, started, task=task.name, frames=args.frames, repeats=args.repeats)

if __name__ == "__main__":
    main()
