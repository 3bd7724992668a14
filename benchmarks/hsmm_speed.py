"""Update rate of the hsmm on one core: one stream frame by frame, and a bank of many streams at once.

    python benchmarks/hsmm_speed.py [--task ha4m_gear_train] [--frames 100000] [--streams 1000 10000]
                                    [--bank-frames 200] [--out DIR]

Targets (issue #6): >= 5,000 frames/s for one stream of the HA4M task, >= 200,000 frame-updates/s
for a bank of streams (a factory of thousands of stations on one machine). The tracker is fitted
on synthetic trials drawn from the task's calibrated profile (so the chain has its real size: the
HA4M task's tight step durations take the most phases), and fed their noisy actions as in
``speed.py`` (10 % of frames replaced), hard and soft; the bank gives every stream its own offset
into that input. The soft rows time a tracker fitted under soft input of the same kind (so that
its evidence pools the vector with its most probable action, as in a ``--soft`` benchmark run). Rates are given per second of wall time and per second of this process's CPU
time (one thread): on a shared machine the second is the one that measures the code. Prints a
Markdown table and the command line; ``--out DIR`` also writes the table as a run folder
(``results.csv`` and ``config.json``, :func:`stagetrack.run_folder.write_measurements`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from speed import NOISE_LEVEL, frames_per_second, long_input, soft_observations
from stagetrack.datasets.synthetic import builtin_profiles, synthetic_trials
from stagetrack.durations import fit_durations
from stagetrack.observations import RecognizerOutputs, add_noise
from stagetrack.run_folder import RunStart, script_command, write_measurements
from stagetrack.trackers import make_tracker
from stagetrack.trackers.hsmm import StreamBank

N_TRAINING_TRIALS = 10
SYNTHETIC_NOTE = (
    "synthetic trials: the tracker is fitted on, and fed, trials drawn from the task's calibrated profile "
    "(10 % of the input frames replaced)"
)


def soft_outputs(trials: list, rng: np.random.Generator) -> RecognizerOutputs:
    """Soft outputs of the training trials, of the kind ``long_input`` feeds: half on a noisy top-1, the rest at random."""
    outputs = {}
    for trial in trials:
        n = trial.task.n_actions
        outputs[trial.name] = soft_observations(add_noise(trial.ideal_actions, n, NOISE_LEVEL, rng), n, rng)
    return RecognizerOutputs("simulated", outputs, soft=True)


def bank_rate(bank: StreamBank, frames: np.ndarray) -> tuple[float, float]:
    """Frame-updates per second (of wall time, of this process's CPU time) of a bank fed ``frames`` from a reset."""
    bank.reset()
    wall, cpu = time.perf_counter(), time.process_time()
    for frame in frames:
        bank.update(frame)
    updates = frames.shape[0] * frames.shape[1]
    return updates / (time.perf_counter() - wall), updates / (time.process_time() - cpu)


def stream_rate(tracker, trial_inputs: list) -> tuple[float, float]:
    """Frames per second (of wall time, of this process's CPU time) of one tracker fed trial after trial."""
    cpu = time.process_time()
    wall_rate = frames_per_second(tracker, trial_inputs)
    return wall_rate, sum(len(o) for o in trial_inputs) / (time.process_time() - cpu)


def bank_input(observations: np.ndarray, n_streams: int, n_frames: int, rng: np.random.Generator) -> np.ndarray:
    """``(n_frames, n_streams, ...)``: stream k reads the input from its own random offset on."""
    offsets = rng.integers(0, len(observations) - n_frames, n_streams)
    return np.stack([observations[o : o + n_frames] for o in offsets], axis=1)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command-line options (``argv`` as ``sys.argv[1:]``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="ha4m_gear_train", choices=sorted(builtin_profiles()), help="built-in task")
    parser.add_argument("--frames", type=int, default=100_000, help="frames of input for one stream")
    parser.add_argument("--streams", type=int, nargs="+", default=[1000, 10000], help="bank sizes")
    parser.add_argument("--bank-frames", type=int, default=200, help="frames per stream in a bank run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="run folder to write results.csv and config.json to")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    """Time one stream and each bank size, hard and soft, and print the table."""
    started = RunStart.now()
    args = parse_args(argv)
    rng = np.random.default_rng(args.seed)
    trials = synthetic_trials(builtin_profiles()[args.task], N_TRAINING_TRIALS, args.seed)
    task = trials[0].task
    fitted = fit_durations(task, trials)
    trackers = {"hard": make_tracker("hsmm", fitted).fit(trials),
                "soft": make_tracker("hsmm", fitted).fit(trials, source=soft_outputs(trials, rng))}
    tracker = trackers["hard"]
    inputs = long_input(trials, args.frames, rng)
    rows = []
    with threadpool_limits(1):
        for kind, trial_inputs in inputs.items():
            rows.append(rate_row("one stream, frame by frame", kind, *stream_rate(trackers[kind], trial_inputs)))
        for n_streams in args.streams:
            for kind, trial_inputs in inputs.items():
                flat = np.concatenate([np.asarray(o) for o in trial_inputs])
                frames = bank_input(flat, n_streams, args.bank_frames, rng)
                rate = bank_rate(StreamBank(trackers[kind], n_streams), frames)
                rows.append(rate_row(f"bank of {n_streams:,} streams", kind, *rate))
    command = script_command(__file__, sys.argv[1:])
    print(f"{task.name}: {task.n_steps} steps, {tracker.chain_.n_states} states, {task.n_actions} actions, one thread\n")
    print("| hsmm | input | frame-updates/s (wall) | per CPU second |\n| --- | --- | ---: | ---: |")
    for row in rows:
        print("| {} | {} | {:,.0f} | {:,.0f} |".format(*row.values()))
    print(f"\ncommand: {command}")
    if args.out is not None:
        write_measurements(
            args.out, rows, command, [SYNTHETIC_NOTE], started, task=task.name, steps=task.n_steps,
            states=tracker.chain_.n_states, actions=task.n_actions, frames=args.frames, bank_frames=args.bank_frames,
            streams=args.streams, threads=1, seed=args.seed,
        )


def rate_row(what: str, kind: str, wall: float, cpu: float) -> dict:
    """One line of the table, in its columns: what ran, the input kind and the two rates."""
    return {"hsmm": what, "input": kind, "frame-updates/s (wall)": wall, "frame-updates/s (CPU)": cpu}


if __name__ == "__main__":
    main()
