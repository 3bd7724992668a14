"""Figures of a run, drawn on Agg canvases without pyplot: nothing is displayed or left open."""

from __future__ import annotations

from itertools import cycle
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib import colormaps
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from mpl_toolkits.axes_grid1 import ImageGrid

from stagetrack.reports.tables import method_label, task_title
from stagetrack.task import Task

DPI = 110
# Confusion matrices label every step up to this many, else every other one (or fewer).
MAX_TICKS = 15


def plot_f1_vs_noise(summary: pd.DataFrame, path: str | Path) -> Path:
    """F1 against the noise level, one subplot per task and one line per method (offline dashed)."""
    noisy = summary[summary["noise"].notna()]
    if noisy.empty:
        raise ValueError("the summary has no noise-level conditions to plot F1 against")
    tasks = list(dict.fromkeys(noisy["task"]))
    methods = list(dict.fromkeys(noisy["method"]))
    colours = dict(zip(methods, cycle(colormaps["tab10"].colors)))
    n_cols = min(len(tasks), 4)
    n_rows = -(-len(tasks) // n_cols)
    figure = Figure(figsize=(4.2 * n_cols, 3.4 * n_rows + 0.6), layout="constrained")
    axes = figure.subplots(n_rows, n_cols, squeeze=False, sharey=True).ravel()
    for ax, task in zip(axes, tasks):
        for method, rows in noisy[noisy["task"] == task].groupby("method", sort=False):
            rows = rows.sort_values("noise")
            spread = rows["f1_std"].fillna(0.0)
            ax.errorbar(
                rows["noise"], rows["f1"], yerr=spread if (spread > 0).any() else None,
                color=colours[method], linestyle="-" if rows["online"].iloc[0] else "--",
                marker="o", markersize=4, capsize=3, label=method_label(method, rows["online"].iloc[0]),
            )
        ax.set(title=task_title(task), xlabel="noise level", ylim=(0, 102), xticks=np.unique(noisy["noise"]))
        ax.grid(alpha=0.3)
    for ax in axes[len(tasks):]:
        ax.set_visible(False)
    for ax in axes[::n_cols]:
        ax.set_ylabel("F1 (%)")
    # One entry per method, also for methods missing from the first task.
    legend = {label: handle for ax in axes for handle, label in zip(*ax.get_legend_handles_labels())}
    columns = min(len(legend), 2 * n_cols)
    figure.legend(legend.values(), legend.keys(), loc="outside lower center", ncols=columns, frameon=False)
    return _save(figure, path)


def plot_confusions(confusions: dict[str, np.ndarray], task: Task, title: str, path: str | Path) -> Path:
    """One row of row-normalised confusion matrices, one per method: true step down, predicted across."""
    for method, counts in confusions.items():
        if np.shape(counts) != (task.n_steps, task.n_steps):
            raise ValueError(
                f"{method}: confusion matrix of shape {np.shape(counts)}, expected "
                f"({task.n_steps}, {task.n_steps}) for task {task.name!r}"
            )
    # An ImageGrid places the square panels and their colour bar directly: a layout engine would
    # measure every tick label and take several times as long.
    figure = Figure(figsize=(2.55 * len(confusions) + 1.4, 3.6))
    figure.subplots_adjust(left=0.02, right=0.98, bottom=0.14, top=0.82)
    grid = ImageGrid(
        figure, 111, nrows_ncols=(1, len(confusions)), axes_pad=0.15, share_all=True,
        cbar_mode="single", cbar_location="right", cbar_pad=0.12, cbar_size="4%",
    )
    ticks = np.arange(0, task.n_steps, -(-task.n_steps // MAX_TICKS))
    for ax, (method, counts) in zip(grid, confusions.items()):
        totals = counts.sum(axis=1, keepdims=True)
        # A step with no true frames gets an empty row rather than 0/0.
        shares = np.divide(counts, totals, out=np.zeros(counts.shape), where=totals > 0)
        image = ax.imshow(shares, cmap="Blues", vmin=0.0, vmax=1.0)
        ax.set(title=method, xlabel="predicted step", xticks=ticks, yticks=ticks)
        ax.tick_params(labelsize=7)
    grid[0].set_ylabel("true step")
    grid.cbar_axes[0].colorbar(image, label="share of the true step's frames")
    figure.suptitle(title)
    return _save(figure, path)


def plot_example_trial(
    task: Task,
    true_steps: np.ndarray,
    predictions: dict[str, np.ndarray],
    observations: np.ndarray,
    fps: float,
    title: str,
    path: str | Path,
) -> Path:
    """One trial over time: true and estimated steps above, the input action of each frame below."""
    observations = np.asarray(observations)
    actions = observations.argmax(axis=1) if observations.ndim == 2 else observations
    for name, values in {"observations": actions, **predictions}.items():
        if len(values) != len(true_steps):
            raise ValueError(f"{name}: {len(values)} frames, but the true steps have {len(true_steps)}")
    seconds = np.arange(len(true_steps)) / fps
    figure = Figure(figsize=(11, 6.5), layout="constrained")
    steps_ax, actions_ax = figure.subplots(
        2, 1, sharex=True, height_ratios=[3, max(1.2, 0.22 * task.n_actions)]
    )
    steps_ax.step(seconds, true_steps, where="post", color="black", alpha=0.3, linewidth=5, label="true step")
    for name, predicted in predictions.items():
        steps_ax.step(seconds, predicted, where="post", linewidth=1.2, label=name)
    steps_ax.set(ylabel="step", ylim=(-0.5, task.n_steps - 0.5), title=title)
    steps_ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    steps_ax.grid(alpha=0.3)
    steps_ax.legend(loc="lower right", fontsize=8)
    actions_ax.scatter(seconds, actions, s=6, marker="|", linewidths=1, color="tab:gray")
    actions_ax.set(
        xlabel="time (s)", ylabel="input action", ylim=(-0.5, task.n_actions - 0.5),
        yticks=np.arange(task.n_actions), yticklabels=task.action_names, xlim=(0, seconds[-1]),
    )
    actions_ax.tick_params(axis="y", labelsize=7)
    actions_ax.grid(alpha=0.3, axis="y")
    return _save(figure, path)


def _save(figure: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=DPI)
    return path
