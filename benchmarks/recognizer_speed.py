"""Speed of the ST-GCN recognizer on the CPU: live prediction at every camera frame, and training throughput.

    python benchmarks/recognizer_speed.py [--data ../shared/data] [--frames 300] [--train-windows 128] [--out DIR]

Runs the paper-sized network (64-128-256 channels) on the real HA4M ``UpSkel`` skeletons of the
data folder (synthetic skeletons, labelled so, when there are none). Its weights come from one
short training epoch: speed does not depend on them. Measures

- live inference: :class:`~stagetrack.recognition.online.OnlineRecognizer` fed one 30 fps frame
  at a time, one 3 s window classified per frame, on 1 and on 2 torch threads, and in bfloat16
  (target: >= 30 windows/s, one prediction per frame of a 30 fps camera);
- batch prediction of a whole recording (``predict_proba``, the ``har predict`` path);
- training throughput in windows/s (forward, backward, optimiser step, augmentation included) for
  a few batch sizes and network frame rates, on one thread, and from it the time of one epoch on
  HA4M's full release (the training trials of ``train.split1.bundle``; recording length as the
  mean of the trials here) at the default one window per 0.5 s of recording.

Prints Markdown tables and the machine load; ``--out DIR`` also writes each table as a run folder
(``results.csv`` and ``config.json``, :func:`stagetrack.run_folder.write_measurements`):
``DIR/inference`` and ``DIR/training``. Each rate is given per second of wall time and per
second of the process's CPU time: on a shared machine the first falls with the load, the second
says what a core of its own would give (for one thread; with two, CPU time adds up both).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from stagetrack.recognition import SkeletonRecognizer, SkeletonTrial
from stagetrack.recognition.online import OnlineRecognizer
from stagetrack.run_folder import load_average, script_command, write_measurements

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
CLASSES = {i: f"class {i}" for i in range(13)}


LIVE = "live, one 3 s window per 30 fps frame (15 fps, 45 frames)"
#: (threads, bfloat16) of each live inference setting.
LIVE_SETTINGS = ((1, False), (2, False), (1, True))
#: (network fps, batch size) of each training setting.
TRAINING_SETTINGS = ((15.0, 16), (15.0, 64), (30.0, 64))


def main() -> None:
    """Time live and batch inference and training, print the tables and, with ``--out``, write them."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--frames", type=int, default=300, help="frames fed to the live recognizer per setting")
    parser.add_argument("--train-windows", type=int, default=128, help="training windows timed per setting")
    parser.add_argument("--out", type=Path, help="folder to write the run folders inference/ and training/ to")
    args = parser.parse_args()
    command, load_before = script_command(__file__, sys.argv[1:]), load_average()
    print(f"`{command}`; load average before: {load_before:.2f}\n")
    trials, where = _trials(args.data)
    print(f"skeletons: {where}\n")

    inference = _inference_rows(trials[0], args.frames)
    print("| inference | threads | windows/s (wall) | windows/s (CPU) |\n| --- | ---: | ---: | ---: |")
    for row in inference:
        print("| {} | {} | {:,.1f} | {:,.1f} |".format(*row.values()))

    windows = _release_seconds(args.data, trials) / SkeletonRecognizer().stride_s
    training = _training_rows(trials, args.train_windows, windows)
    print(
        "\n| training, 1 thread (network fps, batch) | windows/s (wall) | windows/s (CPU) "
        "| one epoch of the HA4M full release at the CPU rate |\n| --- | ---: | ---: | ---: |"
    )
    for row in training:
        fps, batch, wall, cpu, minutes = row.values()
        print(f"| {fps:g} fps, batch {batch} | {wall:,.1f} | {cpu:,.1f} | {minutes:,.0f} min ({windows:,.0f} windows) |")
    load_after = load_average()
    print(f"\nload average after: {load_after:.2f}")
    if args.out is not None:
        meta = {"skeletons": where, "frames": args.frames, "train_windows": args.train_windows,
                "load_average_before": load_before, "load_average_after": load_after}
        notes = ["synthetic skeletons: no HA4M UpSkel skeletons were found"] if where.startswith("synthetic") else []
        write_measurements(args.out / "inference", inference, command, notes, **meta)
        stride = SkeletonRecognizer().stride_s
        epoch = (f"one epoch of the HA4M full release: {windows:,.0f} windows, one per {stride:g} s of recording over "
                 "the training trials of train.split1.bundle, at the mean length of the trials here")
        write_measurements(args.out / "training", training, command, [*notes, epoch], threads=1,
                           ha4m_epoch_windows=windows, **meta)


def _inference_rows(trial: SkeletonTrial, frames: int) -> list[dict]:
    """Windows per second of live inference in each setting, then of batch prediction of a recording."""
    recognizer = _briefly_trained(trial, fps=15.0)
    rows = []
    for threads, bfloat16 in LIVE_SETTINGS:
        torch.set_num_threads(threads)
        wall, cpu = _rates(frames, lambda: _live(recognizer, trial, frames, bfloat16))
        rows.append(_inference_row(LIVE + (", bfloat16" if bfloat16 else ""), threads, wall, cpu))
    torch.set_num_threads(1)
    part = SkeletonTrial(trial.name, _head(trial, frames), trial.fps, trial.labels[:frames])
    wall, cpu = _rates(frames, lambda: recognizer.predict_proba(part))
    rows.append(_inference_row("batch prediction of a recording (`har predict`)", 1, wall, cpu))
    return rows


def _inference_row(what: str, threads: int, wall: float, cpu: float) -> dict:
    return {"inference": what, "threads": threads, "windows/s (wall)": wall, "windows/s (CPU)": cpu}


def _training_rows(trials: list[SkeletonTrial], n_windows: int, epoch_windows: float) -> list[dict]:
    """Training windows per second on one thread in each setting, and the minutes of one HA4M epoch at the CPU rate."""
    rows = []
    for fps, batch in TRAINING_SETTINGS:
        wall, cpu = _rates(n_windows, lambda: _train(trials, fps, batch, n_windows))
        rows.append({"network fps": fps, "batch": batch, "windows/s (wall)": wall, "windows/s (CPU)": cpu,
                     "one HA4M epoch at the CPU rate (min)": epoch_windows / cpu / 60})
    return rows


def _trials(data: Path) -> tuple[list[SkeletonTrial], str]:
    """The real HA4M trials with UpSkel skeletons, or synthetic ones."""
    from stagetrack.datasets import open_data
    from stagetrack.errors import DataError
    from stagetrack.recognition import skeleton_trials
    from stagetrack.skeletons import get_layout

    try:
        real = open_data(data).trials(["ha4m_gear_train"])
        return skeleton_trials(real, get_layout("ha4m-upskel")), f"{len(real)} real HA4M trials in {data}"
    except DataError:
        return [_synthetic_trial()], "synthetic (no HA4M UpSkel skeletons found)"


def _synthetic_trial(n_frames: int = 2600) -> SkeletonTrial:
    from stagetrack.skeletons import get_layout, make_skeleton

    rng = np.random.default_rng(0)
    positions = rng.normal(0, 200, (1, 23, 3)) + np.cumsum(rng.normal(0, 3, (n_frames, 23, 3)), axis=0)
    skeleton = make_skeleton(positions, None, get_layout("ha4m-upskel"), "synthetic skeleton")
    return SkeletonTrial("synthetic", skeleton, 30.0, rng.integers(0, 13, n_frames))


def _head(trial: SkeletonTrial, n: int):
    from stagetrack.skeletons import Skeleton

    return Skeleton(trial.skeleton.positions[:n], trial.skeleton.confidence[:n], trial.skeleton.source)


def _briefly_trained(trial: SkeletonTrial, fps: float, batch_size: int = 16, windows: int = 16) -> SkeletonRecognizer:
    stride = trial.n_frames / trial.fps / windows
    return SkeletonRecognizer(fps=fps, epochs=1, batch_size=batch_size, stride_s=stride).fit([trial], CLASSES, progress=False)


def _rates(n: int, work) -> tuple[float, float]:
    """``n`` items done by ``work()`` per second of wall time and per second of this process's CPU time."""
    wall, cpu = time.perf_counter(), time.process_time()
    work()
    return n / (time.perf_counter() - wall), n / (time.process_time() - cpu)


def _live(recognizer: SkeletonRecognizer, trial: SkeletonTrial, frames: int, bfloat16: bool) -> None:
    online = OnlineRecognizer(recognizer, trial.fps, bfloat16=bfloat16)
    for t in range(frames):
        online.update(trial.skeleton.positions[t], trial.skeleton.confidence[t])


def _train(trials: list[SkeletonTrial], fps: float, batch: int, windows: int) -> None:
    total_s = sum(t.n_frames / t.fps for t in trials)
    SkeletonRecognizer(fps=fps, epochs=1, batch_size=batch, stride_s=total_s / windows).fit(trials, CLASSES, progress=False)


def _release_seconds(data: Path, trials: list[SkeletonTrial]) -> float:
    """Seconds of recording in the training trials of HA4M's split1 (mean length of the trials here)."""
    from stagetrack.datasets.ha4m import read_bundle

    bundle = data / "ha4m" / "train.split1.bundle"
    n = len(read_bundle(bundle)) if bundle.exists() else 152
    return n * float(np.mean([t.n_frames / t.fps for t in trials]))


if __name__ == "__main__":
    main()
