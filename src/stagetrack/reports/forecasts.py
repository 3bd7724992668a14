"""Report pieces of the forecasting trackers: time-left errors, calibration, the lag curve, the hsmm ablations.

- :func:`forecast_summary` / :func:`forecast_table`: per task, condition and method, the mean
  absolute error of the seconds left in the step and in the task (mean over a split's test trials,
  then mean ± std over splits) and the expected calibration error of the reported step's
  probability, pooled over every test frame (``forecasts.csv``, ``forecasts.md``);
- :func:`reliability_figure`: accuracy against confidence, pooled over tasks, one panel per
  condition (``reliability.png``);
- :func:`lag_variants` / :func:`f1_vs_lag_figure`: F1 against the fixed lag of the hsmm variants
  that differ only in ``lag_s`` (``f1_vs_lag.png``);
- :func:`ablation_table`: every hsmm variant of the run beside the full model (``ablations.md``);
- :func:`write_forecast_sections`: writes those of the tables that apply to a run (with
  ``errors.md``, :mod:`stagetrack.reports.errors`) and returns them for the run's report.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping
from itertools import cycle
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib import colormaps
from matplotlib.figure import Figure

from stagetrack.metrics import expected_calibration_error
from stagetrack.reports.errors import error_table
from stagetrack.reports.plots import PAGE_COLUMNS, panel_grid
from stagetrack.reports.tables import condition_title, method_label, task_title
from stagetrack.task import Task
from stagetrack.trackers import parse_method

FORECAST_COLUMNS = (("step_left_mae_s", "Step left MAE (s)"), ("task_left_mae_s", "Task left MAE (s)"))
ABLATED = "hsmm"
#: Reliability bins holding less than this share of the frames are not drawn.
MIN_BIN_SHARE = 0.002


def forecast_summary(per_trial: pd.DataFrame, calibration: dict[tuple[str, str, str], np.ndarray]) -> pd.DataFrame:
    """Per task, condition and method with a confidence: time-left MAEs (mean, std over splits) and pooled ECE."""
    keys = ["task", "condition", "method", "online"]
    metrics = [column for column, _ in FORECAST_COLUMNS]
    scored = per_trial[per_trial["ece"].notna()] if "ece" in per_trial else per_trial.iloc[:0]
    if scored.empty:
        return pd.DataFrame(columns=[*keys, *metrics, *(f"{m}_std" for m in metrics), "ece"])
    per_split = scored.groupby([*keys, "split_seed"], sort=False)[metrics].mean()
    over_splits = per_split.groupby(keys, sort=False)
    summary = over_splits.mean().join(over_splits.std().add_suffix("_std")).reset_index()
    summary["ece"] = [
        expected_calibration_error(calibration[(r.task, r.condition, r.method)]) for r in summary.itertuples()
    ]
    return summary


def forecast_table(summary: pd.DataFrame) -> str:
    """Markdown table of :func:`forecast_summary`: time-left errors and calibration per task, condition, method."""
    header = ["Task", "Condition", "Method", *(title for _, title in FORECAST_COLUMNS), "ECE (%)"]
    lines = [header, ["---", "---", "---", *["---:"] * (len(header) - 3)]]
    previous: list[str] = []
    for row in summary.itertuples():
        keys = [task_title(row.task), str(row.condition), method_label(row.method, row.online)]
        shown = [k if previous[: i + 1] != keys[: i + 1] else "" for i, k in enumerate(keys)]
        previous = keys
        cells = [_cell(getattr(row, c), getattr(row, f"{c}_std")) for c, _ in FORECAST_COLUMNS]
        lines.append([*shown, *cells, _cell(row.ece, np.nan)])
    return "\n".join("| " + " | ".join(line) + " |" for line in lines)


def reliability_figure(calibration: dict[tuple[str, str, str], np.ndarray], noise: bool, title: str) -> Figure:
    """Accuracy against confidence per method, pooled over tasks: one panel per condition, the diagonal dashed.

    ``noise``: the conditions are noise levels (else recognizers), for the panel titles; ``title``
    names what was pooled (the tasks, labelled synthetic where they are).

    A marker's area is the share of frames in its confidence bin; bins with under 0.2 % of the
    frames are left out, since their accuracy is noise.
    """
    conditions = list(dict.fromkeys(condition for _, condition, _ in calibration))
    methods = list(dict.fromkeys(method for _, _, method in calibration))
    colours = dict(zip(methods, cycle(colormaps["tab10"].colors)))
    figure, axes = panel_grid(len(conditions), (2.5, 2.75), PAGE_COLUMNS)
    for ax, condition in zip(axes, conditions):
        for method in methods:
            counts = [c for (_, cond, m), c in calibration.items() if cond == condition and m == method]
            if not counts:
                continue
            pooled = np.sum(counts, axis=0)
            frames, correct, confidence = pooled.T
            used = frames >= max(1.0, MIN_BIN_SHARE * frames.sum())
            x, y = confidence[used] / frames[used], correct[used] / frames[used]
            ax.plot(x, y, color=colours[method], linewidth=1, marker="o", markersize=2,
                    label=f"{method}, ECE {expected_calibration_error(pooled):.1f} %")
            # Not clipped: a bin at confidence 1 would show half its marker.
            ax.scatter(x, y, s=400 * frames[used] / frames.sum(), color=colours[method], alpha=0.5, clip_on=False)
        ax.plot([0, 1], [0, 1], linestyle="--", color="grey", linewidth=0.8)
        ax.set(xlim=(0, 1.02), ylim=(0, 1.02))
        ax.set_title(condition_title(condition, noise), fontsize=8.5)
        ax.legend(fontsize=6.5, loc="best")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7, labelbottom=True)
    figure.supxlabel("confidence of the reported step", fontsize=8)
    figure.supylabel("share of those frames where it is right", fontsize=8)
    # Wrapped to the figure's width: one panel holds about 32 characters of a 10 pt title.
    figure.suptitle(textwrap.fill(title, 32 * axes[0].get_gridspec().ncols), fontsize=10)
    return figure


def lag_variants(summary: pd.DataFrame) -> dict[str, float]:
    """Method -> lag (s) of the hsmm variants that differ only in ``lag_s`` from a variant of the run (at least two lags)."""
    groups: dict[tuple, dict[str, float]] = {}
    for method in dict.fromkeys(summary["method"]):
        name, params = parse_method(method)
        if name != ABLATED:
            continue
        lag = float(params.pop("lag_s", 0.0))
        groups.setdefault(tuple(sorted(params.items())), {})[method] = lag
    best = max(groups.values(), key=len, default={})
    return best if len(best) >= 2 else {}


def f1_vs_lag_figure(summary: pd.DataFrame, noise: bool) -> Figure:
    """F1 against the lag of the hsmm variants, per task and averaged over tasks; one line per condition.

    The offline ``hmm-viterbi``, where the run has it, is drawn dashed at the right edge as the
    reference that sees the whole trial. ``noise``: the conditions are noise levels (else recognizers).
    """
    lags = lag_variants(summary)
    if not lags:
        raise ValueError("the summary has no hsmm variants that differ in lag_s")
    rows = summary[summary["method"].isin(lags)].assign(lag=lambda f: f["method"].map(lags))
    tasks = list(dict.fromkeys(rows["task"]))
    panels = [*tasks, "Average"] if len(tasks) > 1 else tasks
    conditions = list(dict.fromkeys(rows.sort_values("noise")["condition"]))
    colours = dict(zip(conditions, cycle(colormaps["viridis"](np.linspace(0, 0.9, len(conditions))))))
    figure, axes = panel_grid(len(panels), (2.5, 2.75), PAGE_COLUMNS)
    reference = summary[summary["method"] == "hmm-viterbi"]
    for ax, panel in zip(axes, panels):
        chosen = rows if panel == "Average" else rows[rows["task"] == panel]
        offline = reference if panel == "Average" else reference[reference["task"] == panel]
        for condition in conditions:
            curve = chosen[chosen["condition"] == condition].groupby("lag")["f1"].mean()
            ax.plot(curve.index, curve.values, marker="o", markersize=4, color=colours[condition], label=condition_title(condition, noise))
            viterbi = offline.loc[offline["condition"] == condition, "f1"]
            if len(viterbi):
                ax.axhline(viterbi.mean(), color=colours[condition], linestyle="--", linewidth=0.8)
        ax.set_title(task_title(panel) if panel != "Average" else "Average over tasks", fontsize=8.5)
        ax.set_xticks(sorted(set(lags.values())))
        ax.set_xlabel("lag (s)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    figure.supylabel("F1 (%)  (dashed: hmm-viterbi, offline)", fontsize=8)
    axes[len(panels) - 1].legend(fontsize=6.5, loc="lower right")
    return figure


def ablation_table(summary: pd.DataFrame) -> str | None:
    """Markdown: F1 of every hsmm variant of the run, per task and on average, and the change from ``hsmm``.

    None when the run has no hsmm variant beside the full model.
    """
    variants = [m for m in dict.fromkeys(summary["method"]) if parse_method(m)[0] == ABLATED]
    if ABLATED not in variants or len(variants) < 2:
        return None
    rows = summary[summary["method"].isin(variants)].astype({"condition": str})
    tasks = list(dict.fromkeys(rows["task"]))
    f1 = rows.pivot_table(index=["condition", "method"], columns="task", values="f1", sort=False)[tasks]
    f1["Average"] = f1.mean(axis=1)
    header = ["Condition", "Variant", *(task_title(t) for t in tasks), "Average", "Δ Average"]
    lines = [header, ["---", "---", *["---:"] * (len(header) - 2)]]
    for condition in dict.fromkeys(rows.sort_values("noise", na_position="last")["condition"]):
        full = f1.loc[(condition, ABLATED), "Average"]
        for i, method in enumerate(m for m in variants if (condition, m) in f1.index):
            values = f1.loc[(condition, method)]
            delta = "" if method == ABLATED else f"{values['Average'] - full:+.1f}"
            lines.append([condition if i == 0 else "", method, *(f"{v:.1f}" for v in values), delta])
    return "\n".join("| " + " | ".join(line) + " |" for line in lines)


def _cell(mean: float, std: float) -> str:
    if pd.isna(mean):
        return "–"
    return f"{mean:.1f}" + ("" if pd.isna(std) else f" ± {std:.1f}")



def write_forecast_sections(
    out: Path,
    summary: pd.DataFrame,
    per_trial: pd.DataFrame,
    calibration: Mapping[tuple[str, str, str], np.ndarray],
    confusions: Mapping[tuple[str, str, str], np.ndarray],
    tasks: Mapping[str, Task],
) -> dict[str, str]:
    """Write ``forecasts.md/.csv``, ``ablations.md`` and ``errors.md`` where they apply; return them by report title."""
    sections = {}
    forecasts = forecast_summary(per_trial, calibration)
    if not forecasts.empty:
        forecasts.to_csv(out / "forecasts.csv", index=False)
        sections["Time left and calibration"] = forecast_table(forecasts)
    tables = {"hsmm ablations (F1)": ablation_table(summary), "Where hsmm still errs": error_table(confusions, tasks, ABLATED)}
    sections |= {title: table for title, table in tables.items() if table is not None}
    files = {"Time left and calibration": "forecasts.md", "hsmm ablations (F1)": "ablations.md",
             "Where hsmm still errs": "errors.md"}
    for title, text in sections.items():
        # Each file opens with its title: read on its own, errors.md would not say which tracker it is about.
        (out / files[title]).write_text(f"# {title}\n\n{text}\n")
    return sections
