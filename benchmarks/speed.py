"""Frames per second of every registered tracker on one core, with hard and with soft input.

    python benchmarks/speed.py [--methods baseline hmm ...] [--frames 100000] [--task ha4m_gear_train]

The input is noisy synthetic trials of the task (every step's action for 1-4 s, 10 % of the
frames replaced by another action), tiled to the requested number of frames. Online trackers are
timed through their ``update`` loop, offline ones through ``predict``, one trial at a time.
Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits

from stagetrack.durations import fit_durations
from stagetrack.observations import add_noise
from stagetrack.task import Task, load_task
from stagetrack.trackers import TRACKERS, Tracker, make_tracker
from stagetrack.trial import Trial, make_trial

NOISE_LEVEL = 0.1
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
    # A recognizer's soft output: half its mass on the reported action, the rest spread at random.
    soft = 0.5 * rng.dirichlet(np.ones(task.n_actions), n_frames)
    soft[np.arange(n_frames), hard] += 0.5
    # What a recognizer hands over frame by frame: Python ints, or float64 vectors.
    return {"hard": [part.tolist() for part in np.split(hard, boundaries)], "soft": list(np.split(soft, boundaries))}


def frames_per_second(tracker: Tracker, trials: list[np.ndarray]) -> float:
    """How many frames the tracker gets through per second, over trials of observations."""
    start = time.perf_counter()
    for observations in trials:
        if tracker.online:
            tracker.reset()
            update = tracker.update
            for observation in observations:
                update(observation)
        else:
            tracker.predict(np.asarray(observations))
    return sum(len(o) for o in trials) / (time.perf_counter() - start)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", nargs="+", default=list(TRACKERS), choices=list(TRACKERS), metavar="METHOD")
    parser.add_argument("--frames", type=int, default=100_000, help="frames of input per run (default 100000)")
    parser.add_argument("--task", default="ha4m_gear_train", help="built-in task name or task file")
    parser.add_argument("--seed", type=int, default=0)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    """Time every requested method and print the table, the notes and the command line."""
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
            rows += [(method, kind, frames_per_second(tracker, obs)) for kind, obs in inputs.items()]

    print(f"{task.name}: {args.frames} frames, {task.n_steps} steps, {task.n_actions} actions, one thread\n")
    print("| method | input | frames/s |\n| --- | --- | ---: |")
    for method, kind, rate in rows:
        print(f"| {method} | {kind} | {rate:,.0f} |")
    for note in notes:
        print(f"\n- {note}")
    print(f"\ncommand: {shlex.join(['python', *sys.argv])}")


if __name__ == "__main__":
    main()
