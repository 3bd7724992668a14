"""A benchmark run's folder: configuration, versions, tables (Markdown, CSV) and plots.

Layout::

    config.json        resolved configuration, command line, package versions, notes
    per_trial.csv      one row per test trial, condition, method, split seed and noise seed
    results.csv        one row per task, condition and method (stagetrack.reports.summarise)
    table.md/.csv      accuracy and F1 in the paper's layout
    segments.md        edit score, F1@{10,25,50}, start delay, backward jumps
    report.md          all of the above with the plots
    f1_vs_noise.png    (noise runs) F1 against the noise level, per task
    confusion/*.png    pooled confusion matrices, one file per task and condition
    examples/*.png     one test trial per task and condition: true and estimated step over time
"""

from __future__ import annotations

import json
import platform
from importlib import metadata
from pathlib import Path

from stagetrack.config import BenchConfig
from stagetrack.experiments import BenchResult
from stagetrack.reports import (
    paper_table,
    paper_table_frame,
    plot_confusions,
    plot_example_trial,
    plot_f1_vs_noise,
    segment_table,
    summarise,
)

VERSIONED_PACKAGES = ("stagetrack", "numpy", "scipy", "scikit-learn", "hmmlearn", "pandas", "torch")


def package_versions() -> dict[str, str]:
    """Installed versions of stagetrack and what its results depend on."""
    versions = {"python": platform.python_version(), "platform": platform.platform()}
    for package in VERSIONED_PACKAGES:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return versions


def write_run(result: BenchResult, config: BenchConfig, command: str) -> Path:
    """Write every output of a run into ``config.out`` and return that folder."""
    out = config.out
    (out / "confusion").mkdir(parents=True, exist_ok=True)
    (out / "examples").mkdir(exist_ok=True)
    summary = summarise(result.per_trial)
    meta = {"command": command, "config": config.model_dump(mode="json"), "versions": package_versions(),
            "notes": result.notes}
    (out / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
    result.per_trial.to_csv(out / "per_trial.csv", index=False)
    summary.to_csv(out / "results.csv", index=False)
    paper_table_frame(summary).to_csv(out / "table.csv", index=False)
    table, segments = paper_table(summary), segment_table(summary)
    (out / "table.md").write_text(table + "\n")
    (out / "segments.md").write_text(segments + "\n")
    figures = _plots(result, summary, config, out)
    (out / "report.md").write_text(_report(config, command, result.notes, table, segments, figures))
    return out


def _plots(result: BenchResult, summary, config: BenchConfig, out: Path) -> list[str]:
    figures = []
    if config.kind == "noise":
        plot_f1_vs_noise(summary, out / "f1_vs_noise.png")
        figures.append("f1_vs_noise.png")
    by_panel: dict[tuple[str, str], dict] = {}
    for (task, condition, method), matrix in result.confusions.items():
        by_panel.setdefault((task, condition), {})[method] = matrix
    for (task, condition), matrices in sorted(by_panel.items()):
        name = f"confusion/{task}__{condition}.png"
        plot_confusions(matrices, _task(result, task), f"{task}, input {condition}", out / name)
        figures.append(name)
    for (task, condition), example in sorted(result.examples.items()):
        name = f"examples/{task}__{condition}.png"
        plot_example_trial(
            example.trial.task, example.trial.steps, example.predictions, example.observations,
            example.trial.fps, f"{example.trial.name}, input {condition}", out / name,
        )
        figures.append(name)
    return figures


def _task(result: BenchResult, name: str):
    return next(e.trial.task for (task, _), e in result.examples.items() if task == name)


def _report(config: BenchConfig, command: str, notes: list[str], table: str, segments: str, figures: list[str]) -> str:
    what = "simulated noisy input" if config.kind == "noise" else f"recognizer outputs ({config.predictions})"
    lines = [
        f"# stagetrack benchmark: {what}",
        "",
        f"Command: `{command}`",
        "",
        *[f"- {note}" for note in notes],
        "",
        "Scores are percentages, the mean over test trials (and noise seeds); with several split seeds, "
        "mean ± std over the splits. Methods marked (offline) look at the whole trial.",
        "",
        "## Frame accuracy and F1",
        "",
        table,
        "",
        "## Segment and online metrics",
        "",
        segments,
        "",
        "## Figures",
        "",
        *[f"![{name}]({name})" for name in figures],
        "",
    ]
    return "\n".join(lines)
