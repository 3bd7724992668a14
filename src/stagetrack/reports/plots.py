"""Figures of a run, drawn on Agg canvases without pyplot: nothing is displayed or left open.

Each ``*_figure`` function returns a :class:`~matplotlib.figure.Figure`; :func:`save_figure`
writes it.

Sized for print: a page-wide figure is at most ~8 inches across, and no text is smaller than
6 points at that size.
"""

from __future__ import annotations

from itertools import cycle
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib import colormaps
from matplotlib.figure import Figure
from mpl_toolkits.axes_grid1 import ImageGrid

from stagetrack.reports.tables import method_label, task_title
from stagetrack.task import Task

DPI = 150
#: Smallest font (points) of tick labels.
SMALL = 7
#: Width of a page-wide figure (inches).
PAGE_WIDTH = 8.0
#: Panels per row of a grid, at most: three fit a page.
PAGE_COLUMNS = 3
#: Most methods an example-trial figure draws in one column of panels.
ONE_COLUMN_METHODS = 4


def method_colours(methods: list[str]) -> dict[str, tuple]:
    """A fixed colour per method, in the order given (tab10)."""
    return dict(zip(methods, cycle(colormaps["tab10"].colors)))


def panel_grid(n_panels: int, panel: tuple[float, float], max_columns: int, extra_height: float = 0.6) -> tuple[Figure, list]:
    """A figure of ``n_panels`` axes of ``panel`` inches (width, height), in rows of at most ``max_columns``.

    The axes share their y range; those past ``n_panels`` in the last row are hidden. The figure
    uses the constrained layout, with ``extra_height`` inches for titles and a legend.
    """
    n_cols = min(n_panels, max_columns)
    n_rows = -(-n_panels // n_cols)
    width, height = panel
    figure = Figure(figsize=(width * n_cols + 0.4, height * n_rows + extra_height), layout="constrained")
    axes = list(figure.subplots(n_rows, n_cols, squeeze=False, sharey=True).ravel())
    for ax in axes[n_panels:]:
        ax.set_visible(False)
    return figure, axes


def f1_vs_noise_figure(summary: pd.DataFrame, noise_seeds: int | None = None) -> Figure:
    """F1 against the noise level, one panel per task, one line per method (offline dashed).

    Points are the mean over a split's test trials and ``noise_seeds`` noise seeds, averaged over
    the splits; error bars are the std over splits. Each panel's title says how many test trials
    and splits each point rests on.
    """
    noisy = summary[summary["noise"].notna()]
    if noisy.empty:
        raise ValueError("the summary has no noise-level conditions to plot F1 against")
    tasks = list(dict.fromkeys(noisy["task"]))
    colours = method_colours(list(dict.fromkeys(noisy["method"])))
    figure, axes = panel_grid(len(tasks), (3.7, 2.9), max_columns=2, extra_height=0.9)
    for ax, task in zip(axes, tasks):
        rows_of_task = noisy[noisy["task"] == task]
        for method, rows in rows_of_task.groupby("method", sort=False):
            rows = rows.sort_values("noise")
            online = bool(rows["online"].iloc[0])
            ax.errorbar(
                rows["noise"], rows["f1"], yerr=rows["f1_std"].fillna(0.0) if rows["n_splits"].max() > 1 else None,
                color=colours[method], linestyle="-" if online else "--",
                marker="o", markersize=3.5, capsize=2.5, linewidth=1.2, label=method_label(method, online),
            )
        ax.set_title(f"{task_title(task)}\n{_counts(rows_of_task, noise_seeds)}", fontsize=8.5)
        ax.set(ylim=(0, 102), xticks=np.unique(noisy["noise"]))
        ax.set_xlabel("noise level", fontsize=8)
        ax.tick_params(labelsize=SMALL + 0.5)
        ax.grid(alpha=0.3)
    for ax in axes:
        if ax.get_subplotspec().is_first_col():
            ax.set_ylabel("F1 (%)", fontsize=8)
    # One entry per method, also for methods missing from the first task.
    legend = {label: handle for ax in axes for handle, label in zip(*ax.get_legend_handles_labels())}
    figure.legend(
        legend.values(), legend.keys(), loc="outside lower center", ncols=min(len(legend), 4), frameon=False,
        fontsize=7.5, title=_error_bars_note(noisy), title_fontsize=7.5,
    )
    return figure


def _counts(rows: pd.DataFrame, noise_seeds: int | None) -> str:
    """'3 test trials × 3 noise seeds, 3 splits' for the rows of one task."""
    trials, splits = int(rows["n_trials"].max()), int(rows["n_splits"].max())
    seeds = f" × {noise_seeds} noise seed{'s' * (noise_seeds != 1)}" if noise_seeds else ""
    per = " per split" if splits > 1 else ""
    return f"{trials} test trial{'s' * (trials != 1)}{seeds}{per}, {splits} split{'s' * (splits != 1)}"


def _error_bars_note(noisy: pd.DataFrame) -> str:
    if int(noisy["n_splits"].max()) > 1:
        return "mean over test trials and noise seeds; error bars: std over splits"
    return "mean over test trials and noise seeds; one split, so no error bars"


def confusion_figure(confusions: dict[str, np.ndarray], task: Task, title: str) -> Figure:
    """Row-normalised confusion matrices, one panel per method in a grid: true step down (named), predicted across."""
    for method, counts in confusions.items():
        if np.shape(counts) != (task.n_steps, task.n_steps):
            raise ValueError(
                f"{method}: confusion matrix of shape {np.shape(counts)}, expected "
                f"({task.n_steps}, {task.n_steps}) for task {task.name!r}"
            )
    names = [task.step_name(s) for s in range(task.n_steps)]
    # Room on the left for the longest step name; an ImageGrid places the square panels directly
    # (a layout engine would measure every tick label, several times as slow).
    left = 0.15 + 0.055 * max(len(n) for n in names)
    # A row and a column of the matrix for every 7-point step number: as many panels across as
    # fit a page, three at most.
    panel = max(1.4, 0.115 * task.n_steps)
    fitting = int((PAGE_WIDTH - left - 0.9) // (panel + 0.12))
    n_cols = max(1, min(len(confusions), PAGE_COLUMNS, fitting))
    n_rows = -(-len(confusions) // n_cols)
    width = panel * n_cols + left + 0.9
    figure = Figure(figsize=(width, panel * n_rows + 0.35 * n_rows + 0.8))
    grid = ImageGrid(
        figure, (left / width, 0.45 / figure.get_figheight(), 1 - (left + 0.75) / width,
                 1 - 1.05 / figure.get_figheight()),
        nrows_ncols=(n_rows, n_cols), axes_pad=(0.12, 0.38), share_all=True, label_mode="L",
        cbar_mode="single", cbar_location="right", cbar_pad=0.1, cbar_size="4%",
    )
    ticks = np.arange(task.n_steps)
    for ax, (method, counts) in zip(grid, confusions.items()):
        totals = counts.sum(axis=1, keepdims=True)
        # A step with no true frames gets an empty row rather than 0/0.
        shares = np.divide(counts, totals, out=np.zeros(counts.shape), where=totals > 0)
        image = ax.imshow(shares, cmap="Blues", vmin=0.0, vmax=1.0)
        ax.set_title(method, fontsize=8)
        ax.set(xticks=ticks, yticks=ticks, yticklabels=names)
        ax.tick_params(labelsize=SMALL, length=2)
        # Two-digit step numbers side by side would run into each other.
        ax.tick_params(axis="x", labelrotation=90 if task.n_steps > 12 else 0)
    for ax in grid[len(confusions):]:
        ax.set_visible(False)
        # The panel above an empty one ends its column: it carries the predicted steps.
        above = grid[grid.axes_all.index(ax) - n_cols]
        above.tick_params(axis="x", labelbottom=True)
        above.set_xlabel("predicted step", fontsize=7.5)
    for ax in grid.axes_column[0]:
        ax.set_ylabel("true step", fontsize=7.5)
    for ax in grid.axes_row[-1]:
        ax.set_xlabel("predicted step", fontsize=7.5)
    bar = grid.cbar_axes[0].colorbar(image)
    bar.set_label("share of the true step's frames", fontsize=7.5)
    bar.ax.tick_params(labelsize=SMALL)
    figure.suptitle(title, fontsize=9.5, y=1 - 0.2 / figure.get_figheight(), va="top")
    return figure


def example_trial_figure(
    task: Task,
    true_steps: np.ndarray,
    predictions: dict[str, np.ndarray],
    observations: np.ndarray,
    fps: float,
    title: str,
) -> Figure:
    """One trial over time, as small multiples: a panel per method (its estimate over the true step), the input below.

    The step axes name every step; the bottom panel shows the input action of each frame (the most
    probable one for soft input). Beyond four methods the panels take two columns, named on the
    left only, so that the figure stays about a page tall.
    """
    observations = np.asarray(observations)
    actions = observations.argmax(axis=1) if observations.ndim == 2 else observations
    for name, values in {"observations": actions, **predictions}.items():
        if len(values) != len(true_steps):
            raise ValueError(f"{name}: {len(values)} frames, but the true steps have {len(true_steps)}")
    seconds = np.arange(len(true_steps)) / fps
    n_cols = 1 if len(predictions) <= ONE_COLUMN_METHODS else 2
    n_rows = -(-len(predictions) // n_cols)
    step_height = max(1.1, 0.1 * task.n_steps)
    action_height = max(0.8, 0.12 * task.n_actions)
    heights = [step_height] * n_rows + [action_height]
    figure = Figure(figsize=(8, sum(heights) + 0.25 * len(heights) + 0.8), layout="constrained")
    grid = figure.add_gridspec(len(heights), n_cols, height_ratios=heights)
    axes = [figure.add_subplot(grid[i // n_cols, i % n_cols]) for i in range(len(predictions))]
    axes.append(figure.add_subplot(grid[-1, :]))
    for ax in axes[1:]:
        ax.sharex(axes[0])
    colours = method_colours(list(predictions))
    step_names = [task.step_name(s) for s in range(task.n_steps)]
    for i, (ax, (name, predicted)) in enumerate(zip(axes, predictions.items())):
        ax.step(seconds, true_steps, where="post", color="0.55", alpha=0.45, linewidth=4, label="true step")
        ax.step(seconds, predicted, where="post", color=colours[name], linewidth=1.1, label="estimate")
        ax.set_ylim(-0.6, task.n_steps - 0.4)
        ax.set_yticks(np.arange(task.n_steps), step_names)
        ax.text(0.005, 0.96, name, transform=ax.transAxes, ha="left", va="top", fontsize=8, fontweight="bold",
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1.5})
        ax.grid(alpha=0.25)
        ax.tick_params(axis="y", labelsize=SMALL, length=2, labelleft=i % n_cols == 0)
        # Times on the last row of panels: beside two columns, the input panel's scale is not theirs.
        ax.tick_params(axis="x", labelbottom=n_cols > 1 and i >= len(predictions) - n_cols, labelsize=SMALL)
    axes[0].legend(loc="lower right", fontsize=7, ncols=2, framealpha=0.85)
    actions_ax = axes[-1]
    actions_ax.scatter(seconds, actions, s=4, marker="|", linewidths=0.8, color="0.3")
    actions_ax.set_ylim(-0.6, task.n_actions - 0.4)
    actions_ax.set_yticks(np.arange(task.n_actions), task.action_names)
    actions_ax.set(xlabel="time (s)", xlim=(0, seconds[-1]))
    actions_ax.set_title("input action per frame", fontsize=8, loc="left")
    actions_ax.tick_params(axis="y", labelsize=SMALL, length=2)
    actions_ax.grid(alpha=0.25, axis="y")
    figure.supylabel("step (index: action)", fontsize=8)
    figure.suptitle(title, fontsize=9.5)
    return figure


def save_figure(figure: Figure, path: str | Path) -> Path:
    """Write a figure as a PNG (creating its folder) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=DPI)
    return path
