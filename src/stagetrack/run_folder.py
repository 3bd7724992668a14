"""A benchmark run's folder: configuration, versions, tables (Markdown, CSV) and plots.

Layout::

    config.json        resolved configuration, command line, package versions, notes, wall time
    per_trial.csv      one row per test trial, condition, method, split seed and noise seed
    results.csv        one row per task, condition and method (stagetrack.reports.summarise)
    table.md/.csv      accuracy and F1 in the paper's layout
    segments.md        edit score, F1@{10,25,50}, start delay, backward jumps
    forecasts.md/.csv  (trackers with a confidence) time-left errors and calibration
    ablations.md       (runs with hsmm variants) every variant's F1 beside the full hsmm
    errors.md          (runs with hsmm) its weakest steps and largest confusions, per task and condition
    reliability.png    (trackers with a confidence) accuracy against confidence, per condition
    f1_vs_lag.png      (runs with lagged hsmm variants) F1 against the fixed lag
    report.md          all of the above with the plots
    fitted/*.json      the step durations fitted on each split's training trials (FittedTask)
    f1_vs_noise.png    (noise runs) F1 against the noise level, per task
    confusion/*.png    pooled confusion matrices, one file per task and condition
    examples/*.png     one test trial per task and condition: true and estimated step over time
"""

from __future__ import annotations

import json
import os
import platform
import shlex
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import NamedTuple

import pandas as pd
from joblib import Parallel, delayed
from rich.console import Console
from threadpoolctl import threadpool_info

from stagetrack.config import BenchConfig
from stagetrack.experiments import BenchResult
from stagetrack.progress import Progress
from stagetrack.reports import (
    paper_table,
    paper_table_frame,
    confusion_figure,
    example_trial_figure,
    f1_vs_noise_figure,
    save_figure,
    segment_table,
    summarise,
)
from stagetrack.reports.forecasts import f1_vs_lag_figure, lag_variants, reliability_figure, write_forecast_sections
from stagetrack.reports.tables import condition_title, method_label

VERSIONED_PACKAGES = ("stagetrack", "numpy", "numba", "scipy", "scikit-learn", "hmmlearn", "pandas", "torch")


class RunStart(NamedTuple):
    """When a command began (a :func:`time.monotonic` reading) and the machine's 1-minute load then."""

    monotonic: float
    load_average_1min: float | None

    @classmethod
    def now(cls) -> RunStart:
        """The reading at this moment: taken before any work, so the load is other work's, not the run's."""
        return cls(time.monotonic(), load_average())


def write_measurements(
    out: Path, rows: list[dict] | pd.DataFrame, command: str, notes: list[str] = (), started: RunStart | None = None,
    **meta,
) -> Path:
    """Write a benchmark script's measurements as a small run folder: ``results.csv`` and ``config.json``.

    ``command`` reruns the script from the repository root; ``config.json`` also records ``notes``,
    package versions, the cores, the machine's load when the script ``started`` (if given) and as
    the folder is written (the script's own processes included), and any other ``meta``. This is
    the format ``benchmarks/readme_tables.py`` renders into the README.
    """
    out.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(out / "results.csv", index=False)
    at_start = {} if started is None else {"load_average_1min_at_start": started.load_average_1min}
    record = {"command": command, "notes": list(notes), "versions": package_versions(), "cpu_count": os.cpu_count(),
              **at_start, "load_average_1min": load_average(), **meta}
    (out / "config.json").write_text(json.dumps(record, indent=2, default=str) + "\n")
    return out


def load_average() -> float | None:
    """The machine's load average over the last minute (None where the platform has none)."""
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else None


def script_command(script: str, argv: list[str]) -> str:
    """How to rerun a benchmark script from the repository root: ``python benchmarks/NAME.py ARGS``."""
    return shlex.join(["python", f"benchmarks/{Path(script).name}", *argv])


def package_versions() -> dict[str, str]:
    """Installed versions of stagetrack and what its results depend on."""
    versions = {"python": platform.python_version(), "platform": platform.platform(), **processor()}
    for package in VERSIONED_PACKAGES:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return versions


def processor() -> dict[str, str]:
    """The processor's model and the instruction set its numerical kernels run on.

    The same seeded training gives other networks on another processor, since BLAS and PyTorch
    pick kernels by instruction set and those round differently: a run folder says where it ran.
    """
    found = {"cpu": _cpu_model() or platform.processor() or "unknown"}
    blas = [i.get("architecture") for i in threadpool_info() if i.get("internal_api") == "openblas"]
    if blas and blas[0]:
        found["blas_architecture"] = blas[0]
    if "torch" in sys.modules:  # only where the run used it: importing torch takes seconds
        found["torch_cpu_capability"] = sys.modules["torch"].backends.cpu.get_cpu_capability()
    return found


def _cpu_model() -> str | None:
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return None
    return next((line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")), None)


SYNTHETIC_BANNER = (
    "> **Synthetic trials.** Every trial of this run was generated from profiles calibrated on the "
    "real data (`stagetrack.datasets.synthetic`): a demo of the pipeline, not a result. Give "
    "`--data DIR` for the real datasets."
)


def write_run(
    result: BenchResult, config: BenchConfig, command: str, started: RunStart | None = None,
    progress: Progress | None = None,
) -> Path:
    """Write every output of a run into ``config.out`` and return that folder; ``progress`` shows the figures drawn.

    ``started`` is when the command began; ``config.json`` then records the wall time up to the
    written folder, the workers, the machine's load when the command began and when the folder is
    written (the latter includes the run's own workers), and the CPU seconds of each phase
    (:attr:`BenchResult.cpu_s`).
    """
    load_at_end = load_average()
    out = config.out
    (out / "confusion").mkdir(parents=True, exist_ok=True)
    (out / "examples").mkdir(exist_ok=True)
    (out / "fitted").mkdir(exist_ok=True)
    for (split_seed, task), fitted in result.fitted.items():
        fitted.save(out / "fitted" / f"{task}__split{split_seed}.json")
    summary = summarise(result.per_trial)
    result.per_trial.to_csv(out / "per_trial.csv", index=False)
    summary.to_csv(out / "results.csv", index=False)
    paper_table_frame(summary).to_csv(out / "table.csv", index=False)
    table, segments = paper_table(summary), segment_table(summary)
    (out / "table.md").write_text(table + "\n")
    (out / "segments.md").write_text(segments + "\n")
    sections = write_forecast_sections(
        out, summary, result.per_trial, result.calibration, result.confusions, _tasks(result)
    )
    figures, figures_cpu_s = _plots(result, summary, config, out, progress)
    (out / "report.md").write_text(_report(config, command, result.notes, table, segments, figures, sections))
    meta = {"command": command, "config": config.model_dump(mode="json"), "versions": package_versions(),
            "notes": result.notes,
            "timing": _timing(started, config, load_at_end) | {"cpu_s": result.cpu_s | {"figures": figures_cpu_s}}}
    (out / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
    return out


def _timing(started: RunStart | None, config: BenchConfig, load_at_end: float | None) -> dict:
    """Wall time, workers and cores; ``load_average_1min`` is the load when the folder is written."""
    elapsed = None if started is None else round(time.monotonic() - started.monotonic, 1)
    return {"elapsed_s": elapsed, "workers": config.n_jobs, "cpu_count": os.cpu_count(),
            "load_average_1min_at_start": None if started is None else started.load_average_1min,
            "load_average_1min": load_at_end}


def _plots(
    result: BenchResult, summary, config: BenchConfig, out: Path, progress: Progress | None
) -> tuple[list[str], float]:
    """Draw every figure of the run, in parallel (matplotlib takes ~0.4 s a figure); their names and CPU seconds."""
    jobs: list[tuple[str, object, tuple]] = []
    noise, tasks = config.kind == "noise", _tasks(result)
    if noise:
        jobs.append(("f1_vs_noise.png", f1_vs_noise_figure, (summary, config.seeds)))
    if result.calibration:
        pooled = ", ".join(task.title or name for name, task in tasks.items())
        title = f"Calibration over the test frames of {pooled}"
        jobs.append(("reliability.png", reliability_figure, (result.calibration, noise, title)))
    if lag_variants(summary):
        jobs.append(("f1_vs_lag.png", f1_vs_lag_figure, (summary, noise)))
    online = dict(zip(summary["method"], summary["online"]))
    by_panel: dict[tuple[str, str], dict] = {}
    for (task, condition, method), matrix in result.confusions.items():
        by_panel.setdefault((task, condition), {})[method_label(method, online[method])] = matrix
    for (task, condition), matrices in sorted(by_panel.items()):
        title = f"{tasks[task].title or task}, {condition_title(condition, noise)}: confusion pooled over the test trials"
        jobs.append((f"confusion/{task}__{condition}.png", confusion_figure, (matrices, tasks[task], title)))
    shown = _example_conditions({condition for _, condition in result.examples})
    for (task, condition), e in sorted(result.examples.items()):
        if condition not in shown:
            continue
        title = f"{e.trial.task.title or task}: test trial {e.trial.name}, {condition_title(condition, noise)}"
        predictions = {method_label(m, online[m]): steps for m, steps in e.predictions.items()}
        args = (e.trial.task, e.trial.steps, predictions, e.observations, e.trial.fps, title)
        jobs.append((f"examples/{task}__{condition}.png", example_trial_figure, args))
    progress = progress or Progress(Console(stderr=True), enabled=False)
    bar = progress.add("drawing figures", total=len(jobs))
    seconds = 0.0
    calls = (delayed(_draw)(figure, args, out / name) for name, figure, args in jobs)
    for spent in Parallel(n_jobs=config.n_jobs, return_as="generator_unordered")(calls):
        seconds += spent
        progress.update(bar, advance=1)
    return [name for name, _, _ in jobs], round(seconds, 1)


def _draw(figure, args: tuple, path: Path) -> float:
    """Make a figure and save it (in a worker process); the CPU seconds it took."""
    started = time.process_time()
    save_figure(figure(*args), path)
    return time.process_time() - started


def _tasks(result: BenchResult) -> dict:
    """The run's tasks by name (every task has an example trial)."""
    return {e.trial.task.name: e.trial.task for e in result.examples.values()}


def _example_conditions(conditions: set[str]) -> set[str]:
    """The paper's example inputs: noise 0.0 and 0.3 (or the lowest and highest level), or the recognizer."""
    levels = {c: float(c) for c in conditions if c.replace(".", "", 1).isdigit()}
    if not levels:
        return conditions
    return {min(levels, key=levels.get), "0.3" if "0.3" in levels else max(levels, key=levels.get)}


def _report(
    config: BenchConfig, command: str, notes: list[str], table: str, segments: str, figures: list[str],
    sections: dict[str, str],
) -> str:
    what = "simulated noisy input" if config.kind == "noise" else f"recognizer outputs ({config.predictions})"
    lines = [
        f"# stagetrack benchmark: {what}" + (" on synthetic trials" if config.data is None else ""),
        "",
        *([SYNTHETIC_BANNER, ""] if config.data is None else []),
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
        *[line for title, text in sections.items() for line in (f"## {title}", "", text, "")],
        "## Figures",
        "",
        *[f"![{name}]({name})" for name in figures],
        "",
    ]
    return "\n".join(lines)
