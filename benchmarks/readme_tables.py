"""The README's tables, written from run folders, so that its figures cannot drift from the runs.

    python benchmarks/readme_tables.py update [README.md]     rewrite every generated region
    python benchmarks/readme_tables.py check [README.md]      exit 1 if a region differs from its runs
    python benchmarks/readme_tables.py keep RUN_DIR NAME      copy a run's results.csv and config.json to docs/runs/NAME
    python benchmarks/readme_tables.py show SPEC              print what a region with this spec holds

A generated region of the README is the text between ``<!-- generated: SPEC -->`` and
``<!-- end generated -->``; SPEC is a kind and its arguments, paths relative to the README:

    paper RUN [--tasks a,b] [--methods a,b] [--conditions a,b]
        the command of the run and its accuracy/F1 table in the paper's layout (results.csv)
    timing RUN [RUN ...]
        each run's command, networks trained, workers, wall time, worker CPU time, machine load (config.json)
    speed RUN
        frames per second of every tracker and what the input check costs (benchmarks/speed.py --out)
    inspect DATA
        per task of a data folder: trials, how many follow the script, mean length
    versus GROUP RUN [RUN ...] [--methods a,b]
        per run and condition, F1 in the column group GROUP of table.md ("IKEA ASM", "HA4M Gear
        Train", ...): the best online paper method, each of ours with its error ratio
        (100 - ours) / (100 - best), and the offline hmm-viterbi
    ablations GROUP BASE RUN [RUN ...]
        F1 of BASE in GROUP per condition of the runs, and the change of each variant BASE[...] of it
    inputs GROUP RUN [RUN ...]
        F1 in GROUP of every method (no variants) with a column per condition of the runs (top-1 beside soft)
    forecasts GROUP RUN [RUN ...] [--methods a,b]
        per condition, the time-left errors and the calibration of every method that reports them,
        averaged over the tasks of GROUP (forecasts.csv)
    table RUN
        a benchmark script's measurements as they are (results.csv, written with --out)

The runs the README quotes are kept, small (``results.csv`` and ``config.json``), under
``docs/runs/<name>/``; ``tests/test_readme.py`` checks that every region equals what this script
writes from them, and that the prose of the results quotes only numbers those tables hold.
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import shutil
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pandas as pd

from stagetrack.config import OWN_METHODS, PAPER_METHODS
from stagetrack.reports import paper_table, paper_table_frame
from stagetrack.reports.tables import column_groups, method_label
from stagetrack.trackers import parse_method, tracker_class

OFFLINE = "hmm-viterbi"
ONLINE_PAPER_METHODS = [m for m in PAPER_METHODS if m != OFFLINE]

README = Path(__file__).resolve().parents[1] / "README.md"
REGION = re.compile(r"(<!-- generated: (?P<spec>.+?) -->\n)(?P<body>.*?)(<!-- end generated -->)", re.S)
KEPT = ("results.csv", "config.json")
#: Kept as well where a run wrote it.
KEPT_IF_PRESENT = ("forecasts.csv",)


def read_results(run: Path) -> pd.DataFrame:
    """A run's ``results.csv``, conditions kept as text ("0.0", "stgcn")."""
    return pd.read_csv(run / "results.csv", dtype={"condition": str})


def read_meta(run: Path) -> dict:
    """A run's ``config.json``."""
    return json.loads((run / "config.json").read_text())


def paper(root: Path, args: list[str]) -> str:
    """The run's command and its accuracy/F1 table, optionally for some tasks, methods or conditions."""
    parser = argparse.ArgumentParser(prog="paper")
    parser.add_argument("run", type=Path)
    for name in ("tasks", "methods", "conditions"):
        parser.add_argument(f"--{name}", type=lambda text: text.split(","))
    options = parser.parse_args(args)
    results = read_results(root / options.run)
    for column, wanted in (("task", options.tasks), ("method", options.methods), ("condition", options.conditions)):
        if wanted is not None:
            missing = sorted(set(wanted) - set(results[column]))
            if missing:
                raise SystemExit(f"{options.run}: no {column} {', '.join(missing)} in results.csv")
            results = results[results[column].isin(wanted)]
    return f"```bash\n{read_meta(root / options.run)['command']}\n```\n\n{paper_table(results)}\n"


def timing(root: Path, args: list[str]) -> str:
    """Each run's command, networks trained, worker processes, wall time and the machine's load at its start and end."""
    lines = [
        "| command | networks trained | workers | wall time | worker CPU s: fitting / scoring / figures | load (1 min): start / end |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for run in args:
        meta = read_meta(root / run)
        timed = meta.get("timing") or {}
        if timed.get("elapsed_s") is None:
            raise SystemExit(f"{run}/config.json: no wall time recorded (rerun it with this stagetrack)")
        # Runs older than the reading at the start have only the one taken as their folder was written.
        loads = " / ".join("–" if load is None else f"{load:.1f}" for load in
                           (timed.get("load_average_1min_at_start"), timed.get("load_average_1min")))
        lines.append(
            f"| `{meta['command']}` | {_networks_trained(meta['notes'])} | {timed['workers']} | "
            f"{_duration(timed['elapsed_s'])} | {_cpu(timed.get('cpu_s'))} | {loads} |"
        )
    return "\n".join(lines) + "\n"


def _cpu(phases: dict[str, float] | None) -> str:
    """CPU seconds of the worker processes: fitting (every method) / scoring / figures."""
    if not phases:
        return "–"
    fitting = sum(v for k, v in phases.items() if k.startswith("fitting "))
    return f"{fitting:.0f} / {phases.get('scoring', 0):.0f} / {phases.get('figures', 0):.0f}"


def _networks_trained(notes: list[str]) -> str:
    """From the run's note "networks: 5 trained, 0 loaded; ...": "5 of 5"; "–" without networks."""
    found = next((re.match(r"networks: (\d+) trained, (\d+) loaded", n) for n in notes if n.startswith("networks: ")), None)
    return "–" if found is None else f"{found[1]} of {int(found[1]) + int(found[2])}"


def _duration(seconds: float) -> str:
    minutes, rest = divmod(round(seconds), 60)
    return f"{minutes} min {rest:02d} s" if minutes else f"{seconds:.1f} s"


def speed(root: Path, args: list[str]) -> str:
    """The speed run's command, frames per second and the share of an update the input check takes."""
    (run,) = args
    results = pd.read_csv(root / run / "results.csv")
    meta = read_meta(root / run)
    lines = [
        f"```bash\n{meta['command']}\n```",
        "",
        "| method | hard input (frames/s) | soft input (frames/s) | input check, hard | input check, soft |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for method, rows in results.groupby("method", sort=False):
        by_input = rows.set_index("input")
        cells = [f"{by_input.at[kind, 'frames_per_s']:,.0f}" for kind in ("hard", "soft")]
        cells += [_share(by_input.loc[kind]) for kind in ("hard", "soft")]
        label = method if tracker_class(method).online else f"{method} (offline, whole trial)"
        lines.append(f"| {label} | {' | '.join(cells)} |")
    return "\n".join(lines) + "\n"


def _share(row: pd.Series) -> str:
    """The check's share of an update over all rounds, and its range over single rounds."""
    if pd.isna(row["check_share"]):
        return "–"
    return f"{100 * row['check_share']:.1f} % ({100 * row['check_share_min']:.1f} to {100 * row['check_share_max']:.1f})"


def inspect(root: Path, args: list[str]) -> str:
    """Per task of a data folder: trials, how many follow the script exactly, their mean length."""
    from stagetrack.datasets import open_data
    from stagetrack.datasets.deviations import deviation_report

    (data,) = args
    folder = open_data(root / data)
    lines = ["| task | trials | follow the script | mean length (s) |", "| --- | ---: | ---: | ---: |"]
    for task in deviation_report(folder.trials()):
        lines.append(f"| {task.title} | {task.n_trials} | {task.n_following} | {task.mean_length_s:.0f} |")
    skipped = folder.untracked_videos()
    note = "; ".join(f"{count} videos of {name} skipped (no task)" for name, count in skipped.items())
    return "\n".join(lines) + "\n" + (f"\n{note}.\n" if note else "")


def versus(root: Path, args: list[str]) -> str:
    """Per run and condition: the best online paper method, each of ours with its error ratio, and the offline reference."""
    parser = argparse.ArgumentParser(prog="versus")
    parser.add_argument("group")
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--methods", type=lambda text: text.split(","), default=list(OWN_METHODS))
    options = parser.parse_args(args)
    header = ["Input", "best online paper method"]
    for method in options.methods:
        header += [method, "error ratio"]
    header += [method_label(OFFLINE, online=False)]
    lines = [header, ["---", "---", *["---:"] * (len(header) - 2)]]
    for run in options.runs:
        f1, label = _group_f1(root / run, options.group), _input_label(root / run)
        for condition, by_method in f1.groupby(level="condition", sort=False):
            by_method = by_method.droplevel("condition")
            paper_online = by_method[by_method.index.isin(ONLINE_PAPER_METHODS)].dropna()
            best = paper_online.idxmax()
            cells = [label(condition), f"{best} {paper_online[best]:.1f}"]
            for method in options.methods:
                ours = by_method.get(method, np.nan)
                ratio = (100 - ours) / (100 - paper_online[best])
                cells += [_number(ours, bold=ours > paper_online[best]), _number(ratio, 2)]
            cells.append(_number(by_method.get(OFFLINE, np.nan)))
            lines.append(cells)
    return _markdown(lines)


def ablations(root: Path, args: list[str]) -> str:
    """F1 of a base method per condition of the runs, and the change that each variant of it makes."""
    group, base, *runs = args
    columns, rows = [], {}
    for column, by_method in _inputs_f1(root, group, runs):
        columns.append(column)
        for method in by_method.index:
            if parse_method(method)[0] == base:
                change = by_method[method] - (0 if method == base else by_method[base])
                rows.setdefault(method, {})[column] = change
    lines = [["Variant", *columns], ["---", *["---:"] * len(columns)]]
    for method, values in rows.items():
        shown = [values.get(c, np.nan) for c in columns]
        cells = [_number(v) if method == base else _change(v) for v in shown]
        lines.append([f"`{method}`", *cells])
    return _markdown(lines)


def inputs(root: Path, args: list[str]) -> str:
    """F1 of every method (variants left out) with a column per condition of the runs, e.g. top-1 beside soft."""
    group, *runs = args
    columns, rows = [], {}
    for column, by_method in _inputs_f1(root, group, runs):
        columns.append(column)
        for method, value in by_method.items():
            if parse_method(method)[1] == {}:
                rows.setdefault(method, {})[column] = value
    lines = [["Method", *columns], ["---", *["---:"] * len(columns)]]
    for method, values in rows.items():
        lines.append([method_label(method, tracker_class(method).online), *(_number(values.get(c, np.nan)) for c in columns)])
    return _markdown(lines)


def _inputs_f1(root: Path, group: str, runs: list[str]) -> Iterator[tuple[str, pd.Series]]:
    """Per run and condition, in order: the condition's label and the F1 of every method in the column group."""
    for run in runs:
        f1, label = _group_f1(root / run, group), _input_label(root / run)
        for condition, by_method in f1.groupby(level="condition", sort=False):
            yield label(condition), by_method.droplevel("condition")


def forecasts(root: Path, args: list[str]) -> str:
    """Per condition, the time-left errors and the ECE of each method that reports them, averaged over the group's tasks."""
    parser = argparse.ArgumentParser(prog="forecasts")
    parser.add_argument("group")
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--methods", type=lambda text: text.split(","))
    options = parser.parse_args(args)
    group, runs = options.group, options.runs
    header = ["Input", "Method", "step left: MAE (s)", "task left: MAE (s)", "ECE (%)"]
    lines = [header, ["---", "---", "---:", "---:", "---:"]]
    for run in runs:
        frame = pd.read_csv(root / run / "forecasts.csv", dtype={"condition": str})
        tasks = _group_tasks(root / run, read_results(root / run), group)
        frame = frame[frame["task"].isin(tasks) & frame["online"].astype(bool)]
        if options.methods is not None:
            frame = frame[frame["method"].isin(options.methods)]
        means = frame.groupby(["condition", "method"], sort=False)[["step_left_mae_s", "task_left_mae_s", "ece"]].mean()
        label = _input_label(root / run)
        for (condition, method), row in means.iterrows():
            lines.append([label(condition), method,
                          _number(row.step_left_mae_s), _number(row.task_left_mae_s), _number(row.ece)])
    return _markdown(lines)


def table(root: Path, args: list[str]) -> str:
    """A benchmark script's command and its measurements as they are (``results.csv`` of ``--out``).

    Runs that the script recorded as failed (notes that start with ``failed:``) are listed under the table.
    """
    (run,) = args
    frame = pd.read_csv(root / run / "results.csv")
    numeric = [pd.api.types.is_numeric_dtype(frame[c]) for c in frame.columns]
    lines = [list(frame.columns), ["---:" if n else "---" for n in numeric]]
    for _, row in frame.iterrows():
        lines.append([_measurement(v) if n else ("" if pd.isna(v) else str(v)) for v, n in zip(row, numeric)])
    meta = read_meta(root / run)
    failed = "".join(f"\n- {note}" for note in meta.get("notes", []) if note.startswith("failed:"))
    return f"```bash\n{meta['command']}\n```\n\n{_markdown(lines)}" + (f"\n{failed}" if failed else "")


def _group_f1(run: Path, group: str) -> pd.Series:
    """F1 of every (condition, method) in a column group of the run's paper table."""
    results = read_results(run)
    _group_tasks(run, results, group)
    return paper_table_frame(results).set_index(["condition", "method"])[f"{group} F1"]


def _group_tasks(run: Path, results: pd.DataFrame, group: str) -> list[str]:
    """The tasks that a column group of the run's paper table averages; exits when the run has no such group."""
    groups = column_groups(results)
    if group not in groups:
        raise SystemExit(f"{run}: no column group {group!r}; it has {', '.join(sorted(groups))}")
    return groups[group]


def _input_label(run: Path) -> Callable[[str], str]:
    """How the tables name a condition of the run: "noise 0.3", or the recognizer as the run names it ("stgcn (soft)")."""
    if read_meta(run)["config"]["kind"] == "noise":
        return lambda condition: f"noise {condition}"
    return str


def _markdown(lines: list[list[str]]) -> str:
    """A Markdown pipe table of the header, alignment and body rows."""
    return "\n".join("| " + " | ".join(line) + " |" for line in lines) + "\n"


def _number(value: float, decimals: int = 1, bold: bool = False) -> str:
    if value is None or np.isnan(value):
        return "–"
    text = f"{value:.{decimals}f}"
    return f"**{text}**" if bold else text


def _change(value: float) -> str:
    """A signed change to 1 decimal, with a true minus sign; one that rounds to zero is "0.0"."""
    if np.isnan(value):
        return "–"
    return "0.0" if round(value, 1) == 0 else f"{value:+.1f}".replace("-", "−")


def _measurement(value) -> str:
    """A measurement as a README shows it: integers and large values with thousands separators, others to 1 decimal."""
    if pd.isna(value):
        return "–"
    if float(value).is_integer() or abs(value) >= 1000:
        return f"{value:,.0f}"
    return f"{value:.2f}" if abs(value) < 1 else f"{value:.1f}"


RENDERERS: dict[str, Callable[[Path, list[str]], str]] = {
    "paper": paper, "timing": timing, "speed": speed, "inspect": inspect,
    "versus": versus, "ablations": ablations, "inputs": inputs, "forecasts": forecasts, "table": table,
}


def render(spec: str, root: Path) -> str:
    """What a region with ``spec`` holds, paths relative to ``root``."""
    kind, *args = shlex.split(spec)
    if kind not in RENDERERS:
        raise SystemExit(f"unknown region kind {kind!r}: expected one of {', '.join(RENDERERS)}")
    return RENDERERS[kind](root, args)


def regions(text: str) -> list[re.Match]:
    """Every generated region of a README's text."""
    return list(REGION.finditer(text))


def updated(text: str, root: Path) -> str:
    """The README's text with every generated region rewritten."""
    return REGION.sub(lambda m: m.group(1) + render(m.group("spec"), root) + m.group(4), text)


def keep(run: Path, name: str, root: Path) -> Path:
    """Copy a run's ``results.csv`` and ``config.json`` (and ``forecasts.csv``, if any) to ``docs/runs/<name>/``."""
    target = root / "docs" / "runs" / name
    target.mkdir(parents=True, exist_ok=True)
    for file in (*KEPT, *(f for f in KEPT_IF_PRESENT if (run / f).exists())):
        shutil.copyfile(run / file, target / file)
    return target


def main(argv: list[str] | None = None) -> int:
    """The command line; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    for name in ("update", "check"):
        commands.add_parser(name).add_argument("readme", type=Path, nargs="?", default=README)
    kept = commands.add_parser("keep")
    kept.add_argument("run", type=Path)
    kept.add_argument("name")
    commands.add_parser("show").add_argument("spec")
    args = parser.parse_args(argv)
    if args.command == "keep":
        print(keep(args.run, args.name, README.parent))
    elif args.command == "show":
        print(render(args.spec, README.parent), end="")
    else:
        text = args.readme.read_text()
        new = updated(text, args.readme.parent)
        if args.command == "update":
            args.readme.write_text(new)
            print(f"{args.readme}: {len(regions(text))} regions written")
        elif new != text:
            stale = [m.group("spec") for m in regions(text) if render(m.group("spec"), args.readme.parent) != m.group("body")]
            print(f"{args.readme}: regions differ from their runs: {'; '.join(stale)}", file=sys.stderr)
            return 1
        else:
            print(f"{args.readme}: all {len(regions(text))} regions agree with their runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
