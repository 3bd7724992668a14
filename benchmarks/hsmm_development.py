"""The development folds on which the hsmm's constants were chosen: they never score a test trial.

    python benchmarks/hsmm_development.py [--data ../shared/data] [--methods hsmm 'hsmm[overtime=0.2]' ...]
                                          [--inputs noise0 noise0.3 stgcn hcn:soft ...] [--jobs N]
                                          [--models DIR] [--out DIR]

For each Lack task, the trials that are in no test set of random split seeds 0-2 (7 per task in
``../shared/data``) are held out in turn; each is scored after fitting on the task's other trials
but two (the two that follow it, which serve as validation trials). The scores of the benchmark
tables (test trials of every split) are never looked at. An input is ``noise<level>`` (simulated
noise, noise seed 0) or a recognizer name, ``:soft`` for its probabilities (``:soft-null`` for them with
the classes outside the task counted as null instead of left out). Prints the mean F1 per
input and method as a Markdown table, and the command line; ``--out DIR`` also writes the table as
a run folder (``results.csv`` and ``config.json``, :func:`stagetrack.run_folder.write_measurements`).
``--jobs N`` scores the (input, method) pairs in N processes; the scores do not depend on it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

from stagetrack.datasets import DataFolder, open_data
from stagetrack.durations import fit_durations
from stagetrack.experiments import fit_tracker
from stagetrack.metrics import macro_f1
from stagetrack.observations import InputSource, SimulatedNoise
from stagetrack.run_folder import script_command, write_measurements
from stagetrack.splits import split_tasks, trials_by_task
from stagetrack.trackers import make_tracker
from stagetrack.trial import Trial

LACK = ["lack_coffee_table", "lack_side_table", "lack_tv_bench"]
SPLIT_SEEDS = 3
DEFAULT_INPUTS = ["noise0", "noise0.1", "noise0.3", "noise0.5", "stgcn", "hcn", "i3d_rgb_dev3",
                  "stgcn:soft", "hcn:soft", "i3d_rgb_dev3:soft"]


def development_folds(trials: list[Trial]) -> Iterator[tuple[Trial, list[Trial], list[Trial]]]:
    """(held-out trial, training trials, validation trials) for every trial in no test set of the split seeds."""
    tested = {t.name for seed in range(SPLIT_SEEDS) for split in split_tasks(trials, "random", seed).values()
              for t in split.test}
    for group in trials_by_task(trials).values():
        development = [t for t in group if t.name not in tested]
        for i, held in enumerate(development):
            validation = [development[(i + 1) % len(development)], development[(i + 2) % len(development)]]
            yield held, [t for t in group if t is not held and t not in validation], validation


def input_source(spec: str, folder: DataFolder, trials: list[Trial]) -> InputSource:
    """``noise0.3`` or ``stgcn`` / ``stgcn:soft`` / ``stgcn:soft-null`` as an input source."""
    if spec.startswith("noise"):
        return SimulatedNoise(float(spec.removeprefix("noise")), 0)
    name, _, kind = spec.partition(":")
    return folder.recognizer(name, trials, soft=kind.startswith("soft"), outside="null" if kind == "soft-null" else "drop")


def method_scores(data: str, spec: str, method: str, models: Path | None = None) -> list[float]:
    """Macro F1 (percent) of one method on one input, per development fold (a job of its own).

    With ``models``, networks are loaded from that folder, or trained and saved there (as a
    benchmark's ``--models`` does), so that methods differing only in how a network is run share it.
    """
    folder = open_data(data)
    trials = folder.trials(LACK)
    source = input_source(spec, folder, trials)
    scores = []
    for held, train, validation in development_folds(trials):
        tracker = fit_tracker(make_tracker(method, fit_durations(held.task, train)), train, validation, source, models)
        scores.append(macro_f1(held.steps, tracker.predict(source.observations(held))))
    return scores


def main(argv: list[str] | None = None) -> None:
    """Score every method on every input over the development folds and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="../shared/data")
    parser.add_argument("--methods", nargs="+", default=["hsmm", "hsmm[overtime=0.2]", "hsmm[skips=false]"])
    parser.add_argument("--inputs", nargs="+", default=DEFAULT_INPUTS)
    parser.add_argument("--jobs", type=int, default=1, help="parallel processes, one job per input and method (default 1)")
    parser.add_argument("--models", type=Path, help="folder to load networks from, or train and save them in")
    parser.add_argument("--out", type=Path, help="run folder to write results.csv and config.json to")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error("--jobs must be >= 1")
    folds = list(development_folds(open_data(args.data).trials(LACK)))
    print(f"{len(folds)} development folds\n")
    print("| input | " + " | ".join(args.methods) + " |\n| --- |" + " ---: |" * len(args.methods))
    jobs = [(spec, method) for spec in args.inputs for method in args.methods]
    results = Parallel(n_jobs=args.jobs, return_as="generator")(
        delayed(method_scores)(args.data, spec, method, args.models) for spec, method in jobs
    )
    rows = []
    for spec in args.inputs:
        means = {method: float(np.mean(next(results))) for method in args.methods}
        rows.append({"input": spec} | {f"{method} F1 (%)": mean for method, mean in means.items()})
        print(f"| {spec} | " + " | ".join(f"{mean:.1f}" for mean in means.values()) + " |", flush=True)
    command = script_command(__file__, sys.argv[1:])
    print(f"\ncommand: {command}")
    if args.out is not None:
        notes = [f"mean macro F1 over {len(folds)} development folds (trials in no test set of split seeds "
                 f"0-{SPLIT_SEEDS - 1}); no test trial is scored"]
        write_measurements(args.out, rows, command, notes, data=args.data, tasks=LACK, folds=len(folds),
                           held_out=[held.name for held, _, _ in folds], methods=args.methods)


if __name__ == "__main__":
    main()
