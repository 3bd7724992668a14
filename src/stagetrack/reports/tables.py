"""The summary of a run (``results.csv``) and the tables made from it: the paper's and a segment table."""

from __future__ import annotations

import numpy as np
import pandas as pd

from stagetrack.datasets.synthetic import SYNTHETIC_PREFIX, synthetic_title
from stagetrack.errors import DataError
from stagetrack.task import builtin_task_names, load_task

METRICS = ("acc", "f1", "edit", "f1_10", "f1_25", "f1_50", "delay_s", "detected", "backward_jumps")
KEYS = ("task", "dataset", "condition", "noise", "method", "online")
SUMMARY_COLUMNS = (*KEYS, *METRICS, *(f"{m}_std" for m in METRICS), "n_trials", "n_splits")
IKEA_ASM = "ikea_asm"
MISSING = "–"
# Segment table: (summary column, header, decimals).
SEGMENT_COLUMNS = (
    ("edit", "Edit", 1),
    ("f1_10", "F1@10", 1),
    ("f1_25", "F1@25", 1),
    ("f1_50", "F1@50", 1),
    ("delay_s", "Delay (s)", 2),
    ("detected", "Detected (%)", 1),
    ("backward_jumps", "Backward jumps", 1),
)


def summarise(per_trial: pd.DataFrame) -> pd.DataFrame:
    """One row per task, condition and method: mean and std over split seeds of the test-trial means.

    The format is that of ``results.csv``, described in :mod:`stagetrack.reports`.
    """
    required = [*KEYS, "split_seed", "trial", *METRICS]
    missing = [c for c in required if c not in per_trial.columns]
    if missing:
        raise DataError(f"per-trial results: missing columns {missing}; expected the columns {required}")
    keys = list(KEYS)
    # dropna=False: recognizer conditions have no noise level, and must not vanish from the groups.
    per_split = per_trial.groupby([*keys, "split_seed"], dropna=False, sort=False).agg(
        **{m: (m, "mean") for m in METRICS}, n_trials=("trial", "nunique")
    )
    over_splits = per_split.groupby(keys, dropna=False, sort=False)
    summary = over_splits[list(METRICS)].mean().join(over_splits[list(METRICS)].std().add_suffix("_std"))
    summary["n_trials"] = over_splits["n_trials"].mean().round().astype(int)
    summary["n_splits"] = over_splits.size()
    summary = _in_condition_order(summary.reset_index(), first="task")
    return summary[list(SUMMARY_COLUMNS)].reset_index(drop=True)


def paper_table_frame(summary: pd.DataFrame) -> pd.DataFrame:
    """The numbers of :func:`paper_table`: per condition and method, Acc and F1 (and std) per column group.

    Column groups are the tasks (by title), then "IKEA ASM" (mean over the IKEA ASM tasks, when
    there are at least two; "IKEA-like (synthetic)" for synthetic ones) and "Average" (mean over all
    tasks, when there are at least two). A
    mean over tasks is missing when one of them lacks the row, so that averages stay comparable;
    it has no std, since the summary does not keep the per-split values it would need.
    """
    rows = _in_condition_order(summary.drop_duplicates(["condition", "method"]))
    rows = rows[["condition", "method", "online"]]
    index = pd.MultiIndex.from_frame(rows[["condition", "method"]])
    by_task = summary.set_index(["task", "condition", "method"])
    groups = {}
    for title, tasks in column_groups(summary).items():
        per_task = [by_task.loc[t].reindex(index) for t in tasks]
        groups[title] = per_task[0] if len(tasks) == 1 else _mean_over_tasks(per_task)
    table = rows.reset_index(drop=True)
    for title, values in groups.items():
        for metric, label in (("acc", "Acc"), ("f1", "F1")):
            table[f"{title} {label}"] = values[metric].to_numpy()
            table[f"{title} {label} std"] = values[f"{metric}_std"].to_numpy()
    return table


def column_groups(summary: pd.DataFrame) -> dict[str, list[str]]:
    """The column groups of the paper table and the tasks each averages.

    Every task (by title), then "IKEA ASM" (the IKEA ASM tasks, when there are at least two;
    "IKEA-like (synthetic)" for synthetic ones) and "Average" (every task, when there are at least two).
    """
    tasks = list(dict.fromkeys(summary["task"]))
    groups = {task_title(t): [t] for t in tasks}
    # Synthetic IKEA-like tasks ("synthetic-ikea_asm") get the same average, under another name.
    ikea_rows = summary["dataset"].str.endswith(IKEA_ASM)
    ikea = list(summary.loc[ikea_rows, "task"].unique())
    if len(ikea) >= 2:
        real = bool((summary.loc[ikea_rows, "dataset"] == IKEA_ASM).all())
        groups["IKEA ASM" if real else "IKEA-like (synthetic)"] = ikea
    if len(tasks) >= 2:
        groups["Average"] = tasks
    return groups


def paper_table(summary: pd.DataFrame, markdown: bool = True) -> str:
    """Accuracy and F1 in the layout of the paper's Tables II and III, as Markdown or plain text.

    One row per condition and method, the condition printed once per block; values with one
    decimal, "± std" over split seeds when there are several. The best online method of each
    condition is bold in every column (marked ``*`` in plain text); offline methods are labelled
    "(offline)" and never bold.
    """
    frame = paper_table_frame(summary)
    value_columns = [c for c in frame.columns[3:] if not c.endswith(" std")]
    best = _best_online(frame, value_columns)
    rows = []
    for i, row in frame.iterrows():
        cells = [str(row["condition"]), method_label(row["method"], row["online"])]
        for column in value_columns:
            cell = _cell(row[column], row[f"{column} std"], 1)
            cells.append(_highlight(cell, markdown) if best.at[i, column] else cell)
        rows.append(cells)
    table = _render(["Condition", "Method", *value_columns], _blank_repeats(rows, 1), 2, markdown)
    return table if markdown else table + "\n* best online method of its condition"


def segment_table(summary: pd.DataFrame) -> str:
    """Markdown table of the segment and online metrics per task, condition and method."""
    rows = [
        [
            task_title(row["task"]),
            str(row["condition"]),
            method_label(row["method"], row["online"]),
            *(_cell(row[metric], row[f"{metric}_std"], decimals) for metric, _, decimals in SEGMENT_COLUMNS),
        ]
        for _, row in summary.iterrows()
    ]
    header = ["Task", "Condition", "Method", *(title for _, title, _ in SEGMENT_COLUMNS)]
    return _render(header, _blank_repeats(rows, 2), 3, markdown=True)


def task_title(name: str) -> str:
    """The title of a built-in task or of its synthetic version ("Lack Side Table (synthetic)"), else the name."""
    base = name.removeprefix(SYNTHETIC_PREFIX)
    if base not in builtin_task_names():
        return name
    title = load_task(base).title or base
    return title if base == name else synthetic_title(title)


def condition_title(condition: str, noise: bool) -> str:
    """A condition as figure titles name it: "noise 0.3", or the recognizer ("recognizer stgcn")."""
    return f"noise {condition}" if noise else f"recognizer {condition}"


def method_label(method: str, online: bool) -> str:
    """The method's name, marked "(offline)" for decoders that see the whole trial."""
    return method if online else f"{method} (offline)"


def _in_condition_order(frame: pd.DataFrame, first: str | None = None) -> pd.DataFrame:
    """Noise levels ascending, then recognizer conditions, then methods in order of first appearance."""
    method_order = pd.Categorical(frame["method"], categories=list(dict.fromkeys(frame["method"])))
    keys = [first, "noise", "condition", "method_order"] if first else ["noise", "condition", "method_order"]
    ordered = frame.assign(method_order=method_order).sort_values(keys, kind="stable", na_position="last")
    return ordered.drop(columns="method_order")


def _mean_over_tasks(frames: list[pd.DataFrame]) -> pd.DataFrame:
    means = sum(f[["acc", "f1"]] for f in frames) / len(frames)
    return means.assign(acc_std=np.nan, f1_std=np.nan)


def _best_online(frame: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
    """True where a value is, at the printed precision, the best of the online methods of its condition."""
    shown = frame[columns].round(1).where(frame["online"].astype(bool), axis=0)
    best = shown.groupby(frame["condition"], sort=False).transform("max")
    return shown.eq(best) & shown.notna()


def _cell(mean: float, std: float, decimals: int) -> str:
    if pd.isna(mean):
        return MISSING
    return f"{mean:.{decimals}f}" + ("" if pd.isna(std) else f" ± {std:.{decimals}f}")


def _highlight(cell: str, markdown: bool) -> str:
    return f"**{cell}**" if markdown else f"{cell}*"


def _blank_repeats(rows: list[list[str]], n_keys: int) -> list[list[str]]:
    """Blank the leading key cells that repeat the row above, like the paper's multirow blocks."""
    blanked = []
    for i, row in enumerate(rows):
        repeats = [i > 0 and row[: j + 1] == rows[i - 1][: j + 1] for j in range(n_keys)]
        blanked.append(["" if r else cell for r, cell in zip(repeats, row)] + row[n_keys:])
    return blanked


def _render(header: list[str], rows: list[list[str]], n_text: int, markdown: bool) -> str:
    """A Markdown pipe table, or the same cells aligned as plain text; text left, numbers right."""
    right = [j >= n_text for j in range(len(header))]
    if markdown:
        lines = [header, ["---:" if r else "---" for r in right], *rows]
        return "\n".join("| " + " | ".join(line) + " |" for line in lines)
    widths = [max(len(line[j]) for line in [header, *rows]) for j in range(len(header))]
    return "\n".join(
        "  ".join(c.rjust(w) if r else c.ljust(w) for c, w, r in zip(line, widths, right)).rstrip()
        for line in [header, *rows]
    )
