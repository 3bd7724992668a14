"""How the trial LSTM's settings were chosen: candidates scored on validation trials only.

    python benchmarks/trial_lstm_selection.py [--data ../shared/data] [--split-seeds 3] [--jobs 2]
        [--recognizer stgcn [--soft]] [--train-trials K [K ...]] [--out DIR] CANDIDATE_JSON [CANDIDATE_JSON ...]

Each candidate is a JSON object of ``trial-lstm`` parameters over the defaults, e.g.
``'{"rate_hz": 5}'``. For every split seed and IKEA ASM Lack task (the tasks with validation
trials: the 3 HA4M trials of the real folder leave none), it fits the candidate on the split's
training trials, exactly as a benchmark does (early stopping on the validation trials included),
and scores the split's *validation* trials: macro F1 on simulated input at the benchmark's noise
levels, drawn with another seed than the early-stopping draw (or, with ``--recognizer``, on the
recognizer's outputs of the validation trials, next to ``baseline-prob`` on the same input). No
test trial is read. Prints one Markdown row per candidate: mean F1 over splits, tasks and
validation trials, per noise level, and the mean training time. ``--train-trials K ...`` fits each
candidate on only the first K training trials of every split (a random subset: a split's trials are
shuffled), once per K, to show how the score grows with the data. ``--out DIR`` also writes the table
as a run folder (``results.csv`` and ``config.json``, :func:`stagetrack.run_folder.write_measurements`).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from joblib import Parallel, delayed

from stagetrack.datasets import open_data
from stagetrack.durations import fit_durations
from stagetrack.metrics import macro_f1
from stagetrack.observations import SimulatedNoise, simulated_input
from stagetrack.run_folder import script_command, write_measurements
from stagetrack.splits import split_tasks
from stagetrack.trackers import make_tracker
from stagetrack.trackers.trial_lstm import VALIDATION_NOISE

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
TASKS = ["lack_coffee_table", "lack_side_table", "lack_tv_bench"]
#: Another seed than the early-stopping draw, so that the score is not the one the fit maximised.
SCORE_SEED = 7


def score(
    params: dict, data: Path, split_seed: int, task: str, recognizer: str | None, soft: bool, train_trials: int | None
) -> dict:
    """One candidate on one split and task (on its first ``train_trials`` training trials, None: all): validation F1 per input, and the training time."""
    torch.set_num_threads(1)
    folder = open_data(data)
    trials = folder.trials(TASKS)
    split = split_tasks(trials, "random", split_seed)[task]
    train = split.train[:train_trials]
    fitted = fit_durations(train[0].task, train)
    source = folder.recognizer(recognizer, trials, soft=soft) if recognizer else SimulatedNoise(0.0, 0)
    start = time.perf_counter()
    tracker = make_tracker("trial-lstm", fitted, **params).fit(train, split.validation, source)
    seconds = time.perf_counter() - start
    if recognizer:
        inputs = {source.label: [source.observations(t) for t in split.validation]}
        reference = make_tracker("baseline-prob", fitted).fit(train)
        top1 = [o.argmax(1) if o.ndim == 2 else o for o in inputs[source.label]]
        baseline = [macro_f1(t.steps, reference.predict(o)) for t, o in zip(split.validation, top1)]
    else:
        inputs = {str(p): [simulated_input(t, p, SCORE_SEED) for t in split.validation] for p in VALIDATION_NOISE}
        baseline = []
    f1 = {k: float(np.mean([macro_f1(t.steps, tracker.predict(o)) for t, o in zip(split.validation, v)])) for k, v in inputs.items()}
    return {"f1": f1, "baseline": float(np.mean(baseline)) if baseline else None, "seconds": seconds,
            "best_epoch": tracker.best_epoch_, "n_train": len(train)}


def main() -> None:
    """Score every candidate on every split seed and task; print a row per candidate and, with ``--out``, write them."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("candidates", nargs="+", type=json.loads)
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--split-seeds", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--recognizer", default=None)
    parser.add_argument("--soft", action="store_true")
    parser.add_argument("--train-trials", type=int, nargs="+", default=None, metavar="K",
                        help="fit on the first K training trials of every split, once per K")
    parser.add_argument("--out", type=Path, help="run folder to write results.csv and config.json to")
    args = parser.parse_args()
    if args.train_trials and min(args.train_trials) < 1:
        parser.error("--train-trials: every K must be >= 1")
    command = script_command(__file__, sys.argv[1:])
    print(f"command: {command}\n")
    header = "recognizer outputs (baseline-prob)" if args.recognizer else " | ".join(map(str, VALIDATION_NOISE)) + " | mean"
    print(f"| candidate | {header} | training time (s) |")
    print("|---|" + ("---:|" * (1 if args.recognizer else len(VALIDATION_NOISE) + 1)) + "---:|")
    jobs = [(seed, task) for seed in range(args.split_seeds) for task in TASKS]
    rows = []
    for params, train_trials in itertools.product(args.candidates, args.train_trials or [None]):
        results = Parallel(n_jobs=args.jobs)(
            delayed(score)(params, args.data, seed, task, args.recognizer, args.soft, train_trials) for seed, task in jobs
        )
        row = candidate_row(params, results, args.recognizer is not None, train_trials is not None)
        rows.append(row)
        scores = [v for k, v in row.items() if k.endswith("F1 (%)")]
        cells = f"{scores[0]:.1f} ({scores[1]:.1f})" if args.recognizer else " | ".join(f"{v:.1f}" for v in scores)
        trials_cell = f" ({row['training trials per task']:.0f} training trials)" if train_trials is not None else ""
        print(f"| `{row['candidate']}`{trials_cell} | {cells} | {row['mean training time (s)']:.0f} |", flush=True)
    if args.out is not None:
        notes = ["macro F1 (%) of the split's validation trials, mean over split seeds, Lack tasks and trials; "
                 "no test trial is read"]
        inputs = {"recognizer": args.recognizer, "soft": args.soft} if args.recognizer else {
            "noise": list(VALIDATION_NOISE), "noise_seed": SCORE_SEED}
        write_measurements(args.out, rows, command, notes, data=args.data, split_seeds=args.split_seeds, tasks=TASKS,
                           train_trials=args.train_trials, **inputs)


def candidate_row(params: dict, results: list[dict], recognizer: bool, count_trials: bool = False) -> dict:
    """A candidate's line of the table: its parameters, mean validation F1 per input, the mean training time.

    The inputs are the noise levels, then their mean; or a recognizer's outputs, then baseline-prob's F1 on them.
    With ``count_trials``, the mean number of training trials per task follows the parameters.
    """
    per_input = {k: float(np.mean([r["f1"][k] for r in results])) for k in results[0]["f1"]}
    if recognizer:
        scores = {"trial-lstm F1 (%)": next(iter(per_input.values())),
                  "baseline-prob F1 (%)": float(np.mean([r["baseline"] for r in results]))}
    else:
        scores = {f"noise {k} F1 (%)": v for k, v in per_input.items()}
        scores["mean F1 (%)"] = float(np.mean(list(per_input.values())))
    seconds = float(np.mean([r["seconds"] for r in results]))
    counted = {"training trials per task": float(np.mean([r["n_train"] for r in results]))} if count_trials else {}
    return {"candidate": json.dumps(params)} | counted | scores | {"mean training time (s)": seconds}


if __name__ == "__main__":
    main()
