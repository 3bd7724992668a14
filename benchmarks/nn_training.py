"""Training time and online speed of the neural trackers, per task, with their default settings.

    python benchmarks/nn_training.py [--data ../shared/data | --synthetic] [--seed 0]
                                     [--methods task-lstm,action-lstm,trial-lstm]
                                     [--predictions NAME [--soft]]
                                     [--stream-frames 20000] [--window-frames 2000] [--out DIR]

Fits every method for every task on the training part of a seeded 70:10:20 split (``--data``: the
real trials of a data folder; ``--synthetic``: the built-in synthetic default that ``stagetrack
reproduce`` uses, ``BenchConfig.synthetic_trials`` (15) per task, labelled synthetic), as a noise
benchmark does: the training trials of every task, the task's validation trials, simulated input;
with ``--predictions NAME`` (``--soft``: its probability vectors) as a recognizer run fits them
instead, on that recognizer's outputs of the data folder (``trial-lstm`` then also draws its
sampled trials; a task without the recognizer's outputs trains as in a noise run). Reports per
network the training trials, epochs, optimiser steps, the epoch kept by early stopping and the
seconds on one thread. ``action-lstm`` is one network for all tasks: trained once, then reused.
Then times online inference per stream on the test trials (input: their ideal actions with 20 %
noise), one frame at a time on one thread, in stream mode (and, for the paper's two networks,
window mode). Test frame accuracy is shown as a sanity check, not as a result. Prints Markdown
tables; ``--out DIR`` also writes each as a run folder (``results.csv`` and ``config.json``,
:func:`stagetrack.run_folder.write_measurements`): ``DIR/training`` and ``DIR/inference``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from stagetrack.config import BenchConfig
from stagetrack.datasets import open_data
from stagetrack.datasets.synthetic import synthetic_dataset
from stagetrack.durations import fit_durations
from stagetrack.observations import InputSource, SimulatedNoise, simulated_input
from stagetrack.run_folder import script_command, write_measurements
from stagetrack.splits import Split, split_tasks
from stagetrack.trackers import make_tracker
from stagetrack.trackers.action_lstm import forget_trained_networks
from stagetrack.trackers.neural import NeuralTracker
from stagetrack.trial import Trial

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
METHODS = ("task-lstm", "action-lstm", "trial-lstm")
NOISE = 0.2


def main() -> None:
    """Train and time every method on every task, print the tables and, with ``--out``, write them."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--synthetic", action="store_true", help="the synthetic default of stagetrack reproduce (15 trials per task)")
    parser.add_argument("--seed", type=int, default=0, help="split seed")
    parser.add_argument("--methods", default=",".join(METHODS))
    parser.add_argument("--predictions", metavar="NAME", help="train on this recognizer's outputs, as a recognizer run does")
    parser.add_argument("--soft", action="store_true", help="with --predictions: its probability vectors")
    parser.add_argument("--stream-frames", type=int, default=20_000, help="frames timed per task, stream mode")
    parser.add_argument("--window-frames", type=int, default=2_000, help="frames timed per task, window mode (0: skip)")
    parser.add_argument("--out", type=Path, help="folder to write the run folders training/ and inference/ to")
    args = parser.parse_args()

    if args.predictions and args.synthetic:
        parser.error("--predictions reads a data folder's recognizer outputs; it does not go with --synthetic")
    if args.soft and not args.predictions:
        parser.error("--soft says how to read a recognizer's outputs; give the recognizer with --predictions NAME")
    folder = None if args.synthetic else open_data(args.data)
    default = BenchConfig()
    trials = (synthetic_dataset(default.synthetic_trials, default.synthetic_seed) if folder is None
              else folder.trials())
    source = (folder.recognizer(args.predictions, trials, soft=args.soft) if args.predictions
              else SimulatedNoise(0.0, 0))
    splits = split_tasks(trials, "random", args.seed)
    command = script_command(__file__, sys.argv[1:])
    data = f"synthetic default ({default.synthetic_trials} synthetic trials per task)" if args.synthetic else str(args.data)
    trained_on = training_input(args.predictions, args.soft)
    print(f"command: {command}")
    print(f"data: {data}")
    print(f"training input: {trained_on}")
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads available; training runs on one")
    sizes = {name: {"train": len(s.train), "validation": len(s.validation), "test": len(s.test)}
             for name, s in splits.items()}
    print(", ".join(f"{name}: {n['train']} train / {n['validation']} val / {n['test']} test"
                    for name, n in sizes.items()), "\n")
    trackers, training = train_and_report(splits, args.methods.split(","), source)
    torch.set_num_threads(1)
    inference = time_and_report(trackers, splits, {"stream": args.stream_frames, "window": args.window_frames})
    if args.out is not None:
        notes = ["synthetic trials (the built-in synthetic default)"] if args.synthetic else []
        meta = {"data": data, "split_seed": args.seed, "split_sizes": sizes, "threads": 1,
                "training_input": trained_on}
        write_measurements(args.out / "training", training, command, notes, **meta)
        write_measurements(args.out / "inference", inference, command, [
            *notes, f"input: the test trials' ideal actions with {NOISE:g} simulated noise; test frame accuracy "
            "is a sanity check, not a result",
        ], noise=NOISE, stream_frames=args.stream_frames, window_frames=args.window_frames, **meta)


def training_input(predictions: str | None, soft: bool) -> str:
    """What the networks train on, in words, for the printout and the run folder."""
    if predictions is None:
        return "simulated noise (as a noise run)"
    return f"the {'probability vectors' if soft else 'top-1 outputs'} of recognizer {predictions} (as a recognizer run)"


def train_and_report(
    splits: dict[str, Split], methods: list[str], source: InputSource
) -> tuple[dict[tuple[str, str], NeuralTracker], list[dict]]:
    """Every method fitted for every task as a benchmark with input ``source`` fits it, and the table of budgets and times printed.

    Returns the fitted trackers and the table's rows.
    """
    train = [t for s in splits.values() for t in s.train]
    trackers, rows = {}, []
    forget_trained_networks()
    print("| method | task | training trials | epochs | optimiser steps | early stop at epoch | training time (s) |")
    print("|---|---|---:|---:|---:|---:|---:|")
    totals: dict[str, float] = {}
    for method in methods:
        for i, (name, split) in enumerate(splits.items()):
            tracker = make_tracker(method, fit_durations(split.train[0].task, split.train))
            start = time.perf_counter()
            trackers[method, name] = tracker.fit(train, split.validation, source)
            seconds = time.perf_counter() - start
            totals[method] = totals.get(method, 0.0) + seconds
            reused = method == "action-lstm" and i > 0
            row = {"method": method, "task": name, "training trials": len(tracker.train_names_),
                   "epochs": len(tracker.history_), "optimiser steps": tracker.steps_,
                   "early stop at epoch": tracker.best_epoch_, "training time (s)": seconds,
                   "network": "reused (trained above)" if reused else "trained"}
            rows.append(row)
            note = " (the network trained above, reused)" if reused else ""
            best = "—" if tracker.best_epoch_ is None else tracker.best_epoch_
            print(f"| {method} | {name} | {row['training trials']} | {row['epochs']} | {row['optimiser steps']:,} "
                  f"| {best} | {seconds:.1f}{note} |")
    print("\n" + ", ".join(f"{method}: {seconds:.1f} s" for method, seconds in totals.items()),
          f"— total training time {sum(totals.values()):.1f} s\n")
    return trackers, rows


def time_and_report(
    trackers: dict[tuple[str, str], NeuralTracker], splits: dict[str, Split], budgets: dict[str, int]
) -> list[dict]:
    """Online frames per second per inference mode, and test accuracy in stream mode: printed, and the rows."""
    rows = []
    print(f"| method | inference | task | steps | frames/s per stream (1 thread) | test frame accuracy, noise {NOISE} |")
    print("|---|---|---|---:|---:|---:|")
    for (method, name), tracker in trackers.items():
        inputs = [simulated_input(t, NOISE, 0) for t in splits[name].test]
        modes = ["stream", "window"] if "inference" in tracker.inference_params and budgets["window"] else ["stream"]
        for inference in modes:
            if tracker.inference_params:
                tracker.inference = inference
            fps = frames_per_second(tracker, inputs, budgets[inference])
            # Window mode is too slow to score every test trial; stream mode is what the benchmarks run.
            accuracy = frame_accuracy(tracker, splits[name].test, inputs) if inference == "stream" else None
            rows.append({"method": method, "inference": inference, "task": name, "steps": tracker.task.n_steps,
                         "frames/s per stream": fps,
                         f"test frame accuracy, noise {NOISE:g} (%)": None if accuracy is None else 100 * accuracy})
            shown = "—" if accuracy is None else f"{accuracy:.3f}"
            print(f"| {method} | {inference} | {name} | {tracker.task.n_steps} | {fps:,.0f} | {shown} |")
        if tracker.inference_params:
            tracker.inference = "stream"
    return rows


def frames_per_second(tracker: NeuralTracker, inputs: list[np.ndarray], budget: int) -> float:
    """Frames per second of ``update`` over the test inputs, trial after trial, up to ``budget`` frames."""
    frames, seconds = 0, 0.0
    while frames < budget:
        for observations in inputs:
            chunk = observations[: budget - frames].tolist()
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
