"""How often a recognizer's output agrees with the step's action: what any tracker fed it has to work with.

    python benchmarks/recognizer_agreement.py [--data ../shared/data] [--recognizers stgcn hcn i3d_rgb_dev3]

For every recognizer, input kind (top-1, and the most probable action of the probability vector
merged into the task's actions, as ``--soft`` feeds it) and task, over all trials it covers: the
share of frames whose action is the action of the true step, and the same for the frames of each
action's steps (its recall). Prints a Markdown table and the command line.
"""

from __future__ import annotations

import argparse
import shlex
import sys

import numpy as np

from stagetrack.datasets import open_data
from stagetrack.splits import trials_by_task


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
    args = parser.parse_args(argv)
    folder = open_data(args.data)
    trials = folder.trials()
    print("| recognizer | input | task | frames agreeing (%) | per action (%) |\n| --- | --- | --- | ---: | --- |")
    for name in args.recognizers:
        for soft in (False, True):
            outputs = folder.recognizer(name, trials, soft=soft)
            for task_name, group in trials_by_task([t for t in trials if outputs.covers(t)]).items():
                task = group[0].task
                ideal = np.concatenate([t.ideal_actions for t in group])
                observed = np.concatenate([outputs.observations(t) for t in group])
                observed = observed.argmax(axis=1) if soft else observed
                share, recall = agreement(ideal, observed, task.n_actions)
                per_action = ", ".join(f"{task.action_names[a]} {100 * r:.0f}" for a, r in enumerate(recall) if r == r)
                print(f"| {name} | {'soft (merged, most probable)' if soft else 'top-1'} | {task_name} | {100 * share:.0f} | {per_action} |")
    print(f"\ncommand: {shlex.join(['python', *sys.argv])}")


if __name__ == "__main__":
    main()
