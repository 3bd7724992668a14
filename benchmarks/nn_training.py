"""Training time and online speed of the two neural trackers on the real trials.

    python benchmarks/nn_training.py [--data ../shared/data] [--seed 0] [--stream-frames 20000] [--window-frames 2000]

Trains ``task-lstm`` (one network per task) and ``action-lstm`` (one network for all tasks) with
the paper's settings on the training part of a seeded 70:10:20 split of every task found in the
data folder, then times online inference per stream on the test trials (input: their ideal
actions with 20 % noise), one frame at a time on one thread, in both inference modes. Test frame
accuracy on that input is shown as a sanity check, not as a result. Prints Markdown tables.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch

from stagetrack.datasets import load_dataset
from stagetrack.durations import fit_durations
from stagetrack.trackers.neural import NeuralTracker
from stagetrack.observations import simulated_input
from stagetrack.splits import Split, split_tasks
from stagetrack.trackers import make_tracker
from stagetrack.trackers.action_lstm import forget_trained_networks
from stagetrack.trial import Trial

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
NOISE = 0.2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--seed", type=int, default=0, help="split seed")
    parser.add_argument("--stream-frames", type=int, default=20_000, help="frames timed per task, stream mode")
    parser.add_argument("--window-frames", type=int, default=2_000, help="frames timed per task, window mode")
    args = parser.parse_args()

    splits = split_tasks(load_dataset(args.data), "random", args.seed)
    print(f"command: python {shlex.join(sys.argv)}")
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads available; training runs on one")
    print(", ".join(f"{name}: {len(s.train)} train / {len(s.test)} test" for name, s in splits.items()), "\n")
    trackers = train_and_report(splits)
    torch.set_num_threads(1)
    time_and_report(trackers, splits, {"stream": args.stream_frames, "window": args.window_frames})


def train_and_report(splits: dict[str, Split]) -> dict[tuple[str, str], NeuralTracker]:
    """Both methods fitted for every task on the training trials of all tasks, with a table of times."""
    train = [t for s in splits.values() for t in s.train]
    trackers = {}
    forget_trained_networks()
    print("| method | task | training trials | training time (s) |\n|---|---|---:|---:|")
    total = 0.0
    for method in ("task-lstm", "action-lstm"):
        for i, (name, split) in enumerate(splits.items()):
            tracker = make_tracker(method, fit_durations(split.train[0].task, split.train))
            start = time.perf_counter()
            trackers[method, name] = tracker.fit(train)
            seconds = time.perf_counter() - start
            total += seconds
            note = " (the network trained above, memoised)" if method == "action-lstm" and i > 0 else ""
            print(f"| {method} | {name} | {len(tracker.train_names_)} | {seconds:.1f}{note} |")
    print(f"\ntotal training time: {total:.1f} s\n")
    return trackers


def time_and_report(
    trackers: dict[tuple[str, str], NeuralTracker], splits: dict[str, Split], budgets: dict[str, int]
) -> None:
    """A table of online frames per second in both inference modes, and test accuracy in stream mode."""
    print("| method | inference | task | steps | frames/s per stream (1 thread) | test frame accuracy, noise 0.2 |")
    print("|---|---|---|---:|---:|---:|")
    for (method, name), tracker in trackers.items():
        inputs = [simulated_input(t, NOISE, 0) for t in splits[name].test]
        for inference, budget in budgets.items():
            tracker.inference = inference
            fps = frames_per_second(tracker, inputs, budget)
            # Window mode is too slow to score every test trial; stream mode is what the benchmarks run.
            shown = f"{frame_accuracy(tracker, splits[name].test, inputs):.3f}" if inference == "stream" else "—"
            print(f"| {method} | {inference} | {name} | {tracker.task.n_steps} | {fps:,.0f} | {shown} |")
        tracker.inference = "stream"


def frames_per_second(tracker: NeuralTracker, inputs: list[np.ndarray], budget: int) -> float:
    """Frames per second of ``update`` over the test inputs, trial after trial, up to ``budget`` frames."""
    frames, seconds = 0, 0.0
    for observations in inputs:
        chunk = observations[: budget - frames]
        tracker.reset()
        start = time.perf_counter()
        for o in chunk:
            tracker.update(o)
        seconds += time.perf_counter() - start
        frames += len(chunk)
        if frames >= budget:
            break
    return frames / seconds


def frame_accuracy(tracker: NeuralTracker, trials: list[Trial], inputs: list[np.ndarray]) -> float:
    """Mean frame accuracy over the test trials."""
    return float(np.mean([np.mean(tracker.predict(o) == t.steps) for t, o in zip(trials, inputs)]))


if __name__ == "__main__":
    main()
