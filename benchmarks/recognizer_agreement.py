"""How often a recognizer's output agrees with the step's action: what any tracker fed it has to work with.

    python benchmarks/recognizer_agreement.py [--data ../shared/data] [--recognizers stgcn hcn i3d_rgb_dev3] [--out DIR]

For every recognizer, input kind (top-1; the most probable action of the probability vector as
``--soft`` feeds it, the classes outside the task left out; and the same with them counted as null,
``--outside-classes null``) and task, over all trials it covers: the
share of frames whose action is the action of the true step, and the same for the frames of each
action's steps (its recall). Prints a Markdown table and the command line; ``--out DIR`` also writes
the table as a run folder (``results.csv`` and ``config.json``, :func:`stagetrack.run_folder.write_measurements`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from stagetrack.datasets import open_data
from stagetrack.run_folder import script_command, write_measurements
from stagetrack.splits import trials_by_task


#: (row label, soft, what the probabilities do with the classes outside the task).
INPUT_KINDS = (("top-1", False, "drop"), ("soft (most probable)", True, "drop"),
               ("soft, outside classes as null (most probable)", True, "null"))


def agreement(step_actions: np.ndarray, observed: np.ndarray, n_actions: int) -> tuple[float, np.ndarray]:
    """Share of frames where the observed action is the step's, and that share per step action."""
    right = observed == step_actions
    recall = np.array([right[step_actions == a].mean() if (step_actions == a).any() else np.nan for a in range(n_actions)])
    return float(right.mean()), recall


def main(argv: list[str] | None = None) -> None:
    """Print the agreement table of the requested recognizers."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="../shared/data")
    parser.add_argument("--recognizers", nargs="+", default=["stgcn", "hcn", "i3d_rgb_dev3"])
    parser.add_argument("--out", type=Path, help="run folder to write results.csv and config.json to")
    args = parser.parse_args(argv)
    folder = open_data(args.data)
    trials = folder.trials()
    print("| recognizer | input | task | frames agreeing (%) | per action (%) |\n| --- | --- | --- | ---: | --- |")
    rows = []
    for name in args.recognizers:
        for kind, soft, outside in INPUT_KINDS:
            outputs = folder.recognizer(name, trials, soft=soft, outside=outside)
            for task_name, group in trials_by_task([t for t in trials if outputs.covers(t)]).items():
                task = group[0].task
                ideal = np.concatenate([t.ideal_actions for t in group])
                observed = np.concatenate([outputs.observations(t) for t in group])
                observed = observed.argmax(axis=1) if soft else observed
                share, recall = agreement(ideal, observed, task.n_actions)
                # A task's own actions, as many as it has: one text cell, not a column per action.
                per_action = ", ".join(f"{task.action_names[a]} {100 * r:.0f}" for a, r in enumerate(recall) if r == r)
                rows.append({"recognizer": name, "input": kind,
                             "task": task_name, "frames agreeing (%)": 100 * share, "per action (%)": per_action})
                print(f"| {name} | {rows[-1]['input']} | {task_name} | {100 * share:.1f} | {per_action} |")
    command = script_command(__file__, sys.argv[1:])
    print(f"\ncommand: {command}")
    if args.out is not None:
        notes = ["frames agreeing: share of all the frames of the task's trials the recognizer covers whose observed "
                 "action is the true step's; per action: that share for the frames of each action's steps (recall)"]
        write_measurements(args.out, rows, command, notes, data=args.data, recognizers=args.recognizers)


if __name__ == "__main__":
    main()
