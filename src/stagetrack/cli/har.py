"""Recognizer commands: ``har train``, ``har predict``, ``har crossval``, ``har layouts``, ``har params``.

The ST-GCN recognizer turns skeletons into per-frame action probabilities, written in the layout
of the released IKEA ASM outputs so that ``bench har --predictions <path>`` reads them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from stagetrack.cli.common import (
    SeedOption,
    SplitOption,
    TasksOption,
    check_tasks,
    checked_by,
    command_line,
    console,
    csv_list,
    existing_folder,
    output_folder,
    reports_data_errors,
)

har_app = typer.Typer(no_args_is_help=True, help="The ST-GCN recognizer: skeletons to per-frame action probabilities.")

DataDirOption = Annotated[Path, typer.Option("--data", help="dataset folder", callback=existing_folder)]


def _layout(name: str):
    """The built-in skeleton layout ``name`` (the skeletons are imported when a command runs, not at start-up)."""
    from stagetrack.skeletons import get_layout

    return get_layout(name)


LayoutOption = Annotated[
    str, typer.Option("--layout", help="skeleton layout (see `stagetrack har layouts`)", callback=checked_by(_layout))
]
ParamOption = Annotated[
    Optional[list[str]],
    typer.Option("--param", help="recognizer parameter NAME=VALUE, repeatable (see `har params`)", show_default="none"),
]
ParamsFileOption = Annotated[
    Optional[Path], typer.Option("--params", help="YAML file of recognizer parameters", show_default="none")
]
PoseRootOption = Annotated[
    Optional[Path],
    typer.Option(
        "--pose-root", help="folder below which OpenPose files lie", show_default="the IKEA ASM folder",
        callback=existing_folder,
    ),
]
QuietOption = Annotated[bool, typer.Option("--quiet", help="no progress output", show_default="off")]


@har_app.command("layouts")
def har_layouts() -> None:
    """The skeleton layouts: joints, bones, centre."""
    from stagetrack.skeletons import LAYOUTS

    for layout in LAYOUTS.values():
        centre = ", ".join(layout.joints[j] for j in layout.centre)
        print(f"{layout.name:16s} {layout.n_joints:2d} joints {len(layout.edges):2d} bones  {layout.dims}D  centre {centre}")
        print(f"{'':16s} {layout.description}")


@har_app.command("params")
def har_params() -> None:
    """The recognizer's parameters, their defaults and ranges, as a YAML file that `--params` reads."""
    from stagetrack.recognition import SkeletonRecognizer

    ranges = SkeletonRecognizer.param_ranges
    for name, value in SkeletonRecognizer().get_params().items():
        # The layout is --layout's: shown, but commented out, so that the output reads back as --params.
        line = f"# {name}: {json.dumps(value)}  (set with --layout)" if name == "layout" else f"{name}: {json.dumps(value)}"
        print(f"{line}  # {ranges[name].words}" if name in ranges else line)


@har_app.command("train")
@reports_data_errors
def har_train(
    data: DataDirOption,
    layout: LayoutOption = "ha4m-upskel",
    tasks: TasksOption = None,
    split: SplitOption = "random",
    seed: SeedOption = 0,
    validation_share: Annotated[
        float,
        typer.Option(
            "--validation-share", help="share of training trials held out when the split has no validation trials",
            min=0.0, max=1.0,
        ),
    ] = 0.1,
    param: ParamOption = None,
    params: ParamsFileOption = None,
    pose_root: PoseRootOption = None,
    out: Annotated[Path, typer.Option("--out", help="folder of saved recognizers")] = Path("models"),
    quiet: QuietOption = False,
) -> None:
    """Train on a split's training trials, stop early on its validation trials; save checkpoint + JSON sidecar.

    A split without validation trials (HA4M's bundles) lends `--validation-share` of its training trials, drawn with the split seed.
    """
    from stagetrack.recognition.crossval import load_or_fit
    from stagetrack.recognition.recognizer import SkeletonRecognizer
    from stagetrack.splits import split_tasks

    output_folder(out, "--out")
    folder, trials, classes = _open(data, layout, tasks)
    splits = split_tasks(trials, split, seed)
    train = [t for s in splits.values() for t in s.train]
    validation = [t for s in splits.values() for t in s.validation]
    if not validation:
        train, validation = _hold_out(train, validation_share, seed)
    chosen = set(_names(train)) | set(_names(validation))
    skeletons = _read_skeletons(folder, [t for t in trials if t.name in chosen], layout, pose_root)
    recognizer = SkeletonRecognizer(**_recognizer_params(layout, param, params))
    notes = {"split": split, "split_seed": seed, "command": command_line(), "test_trials": sorted(
        t.name for s in splits.values() for t in s.test
    )}
    console.print(f"training on {len(train)} trials, validating on {len(validation)} ({split} split, seed {seed})")
    fitted, path, loaded = load_or_fit(
        recognizer, [skeletons[t.name] for t in train], classes, out,
        validation=[skeletons[t.name] for t in validation], data_dir=data, progress=not quiet, notes=notes,
    )
    console.print(f"[green]{'found' if loaded else 'saved'}[/green] {path}", highlight=False)
    if fitted.validation_:
        v = fitted.validation_
        console.print(f"validation: accuracy {v['val_accuracy']:.1f} %, macro F1 {v['val_f1']:.1f} % (epoch {v['epoch']})")


@har_app.command("predict")
@reports_data_errors
def har_predict(
    model: Annotated[Path, typer.Option("--model", help="a recognizer checkpoint (.pt) from `har train`")],
    data: DataDirOption,
    tasks: TasksOption = None,
    trials: Annotated[Optional[str], typer.Option("--trials", help="comma-separated trial names", show_default="all")] = None,
    pose_root: PoseRootOption = None,
    out: Annotated[Path, typer.Option("--out", help="folder to write <name>.probs.npz and <name>.json")] = Path("predictions"),
    name: Annotated[
        Optional[str], typer.Option("--name", help="recognizer name", show_default="stgcn-<layout>, the checkpoint's layout")
    ] = None,
) -> None:
    """Per-frame class probabilities of every trial, as `<name>.probs.npz` and the top-1 results `<name>.json`."""
    from stagetrack.datasets.recognizers import write_outputs
    from stagetrack.errors import DataError
    from stagetrack.recognition.recognizer import SkeletonRecognizer

    output_folder(out, "--out")
    recognizer = SkeletonRecognizer.load(model)
    folder, found, classes = _open(data, recognizer.layout, tasks)
    wanted = csv_list(trials)
    if wanted is not None:
        missing = sorted(set(wanted) - set(_names(found)))
        if missing:
            raise DataError(f"{data}: no trial(s) {', '.join(missing)} (of {len(found)} trials found)")
        found = [t for t in found if t.name in wanted]
    if set(classes) != set(recognizer.classes_):
        raise DataError(f"{model}: trained on {len(recognizer.classes_)} classes, the data's dataset has {len(classes)}")
    skeletons = _read_skeletons(folder, found, recognizer.layout, pose_root)
    probabilities = {t.name: recognizer.predict_proba(skeletons[t.name], progress=True) for t in found}
    name = name or f"stgcn-{recognizer.layout}"
    details = f"stagetrack ST-GCN {model.name}, layout {recognizer.layout}, causal={recognizer.causal}"
    for path in write_outputs(out, name, probabilities, recognizer.classes_, details):
        console.print(f"[green]wrote[/green] {path}", highlight=False)


@har_app.command("crossval")
@reports_data_errors
def har_crossval(
    data: DataDirOption,
    layout: LayoutOption = "ha4m-upskel",
    tasks: TasksOption = None,
    param: ParamOption = None,
    params: ParamsFileOption = None,
    pose_root: PoseRootOption = None,
    out: Annotated[Path, typer.Option("--out", help="run folder")] = Path("runs/har-crossval"),
    name: Annotated[str, typer.Option("--name", help="name of the out-of-fold recognizer output")] = "stgcn-loto",
    quiet: QuietOption = False,
) -> None:
    """Leave one trial out: train on the others, predict it, for every trial; write all out-of-fold predictions."""
    from stagetrack.datasets.recognizers import write_outputs
    from stagetrack.recognition.crossval import leave_one_trial_out
    from stagetrack.run_folder import write_measurements

    output_folder(out, "--out")
    folder, trials, classes = _open(data, layout, tasks)
    skeletons = _read_skeletons(folder, trials, layout, pose_root)
    settings = _recognizer_params(layout, param, params)
    result = leave_one_trial_out(
        list(skeletons.values()), classes, settings, models_dir=out / "models", data_dir=data, progress=not quiet
    )
    details = f"stagetrack ST-GCN, leave-one-trial-out over {len(trials)} trials, layout {layout}"
    write_outputs(out / "predictions", name, result.probabilities, classes, details)
    table = result.table()
    (out / "crossval.md").write_text(f"```\n{command_line()}\n```\n\n{table}")
    notes = [f"leave one trial out over {len(trials)} trials: each rotation trains on the others and scores the "
             "held-out trial's frames (macro F1 over the classes in its truth or prediction); the mean is over rotations"]
    write_measurements(out / "scores", result.scores(), command_line(), notes, data=data, layout=layout,
                       params=settings, rotations=result.rotations)
    print(table)
    written = f"{out / 'predictions' / name}.{{json,probs.npz}}, crossval.md, scores/results.csv, scores/config.json"
    console.print(f"[green]wrote[/green] {written}", highlight=False)
    console.print(f"next: stagetrack bench har --data {data} --predictions {out / 'predictions' / name}", highlight=False)


def _open(data: Path, layout: str, tasks: Optional[str]):
    """The data folder, its trials of the layout's dataset (or of ``tasks``) and that dataset's classes."""
    from stagetrack.datasets import open_data
    from stagetrack.errors import DataError
    from stagetrack.recognition.data import LAYOUT_DATASETS
    from stagetrack.skeletons import get_layout
    from stagetrack.task import builtin_tasks

    dataset = LAYOUT_DATASETS[get_layout(layout).name]
    check_tasks(csv_list(tasks), False, "--tasks")
    folder = open_data(data)
    names = csv_list(tasks) or [t.name for t in builtin_tasks(dataset)]
    trials = folder.trials(names)
    other = sorted({t.task.dataset for t in trials} - {dataset})
    if other:
        raise DataError(f"layout {layout!r} reads {dataset} skeletons, but the tasks include {', '.join(other)} trials")
    if not trials:
        raise DataError(f"{data}: no {dataset} trials for layout {layout!r}")
    return folder, trials, folder.classes(dataset)


def _read_skeletons(folder, trials, layout: str, pose_root: Optional[Path]) -> dict:
    from stagetrack.recognition.data import skeleton_trials
    from stagetrack.skeletons import get_layout

    root = pose_root or folder.ikea
    return {t.name: t for t in skeleton_trials(trials, get_layout(layout), root)}


def _recognizer_params(layout: str, pairs: Optional[list[str]], path: Optional[Path]) -> dict[str, Any]:
    """Recognizer parameters from a YAML file and ``NAME=VALUE`` options (which win), checked by name."""
    import yaml

    from stagetrack.errors import DataError
    from stagetrack.recognition import SkeletonRecognizer
    from stagetrack.yaml_files import read_yaml

    settings: dict[str, Any] = {}
    if path is not None:
        settings = read_yaml(path, "recognizer parameters") or {}
        if not isinstance(settings, dict):
            raise DataError(f"{path}: expected a mapping of parameter: value")
    known = SkeletonRecognizer().get_params()
    for name, value in settings.items():
        _check_param(name, value, known, str(path))
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep:
            raise DataError(f"--param {pair!r}: expected NAME=VALUE")
        settings[key.strip()] = _check_param(key.strip(), yaml.safe_load(value), known, "--param")
    if "layout" in settings:
        # --layout also chooses which skeletons are read: a second spelling of it could only disagree.
        raise DataError(f"layout: give the skeleton layout with --layout, not as a parameter (got {settings['layout']!r})")
    if "lr_steps" in settings:
        settings["lr_steps"] = tuple(settings["lr_steps"])
    return settings | {"layout": layout}


def _check_param(name: str, value: Any, known: dict[str, Any], where: str) -> Any:
    """``value``, if ``name`` is a recognizer parameter and ``value`` has the type of its default; else a DataError."""
    from stagetrack.errors import DataError

    if name not in known:
        raise DataError(f"{where}: unknown recognizer parameter {name!r}; expected one of {', '.join(known)}")
    default = known[name]
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    expected, ok = {
        bool: ("true or false", isinstance(value, bool)),
        int: ("an integer", number and isinstance(value, int)),
        float: ("a number", number),
        str: ("a string", isinstance(value, str)),
        list: ("a list of numbers", isinstance(value, list) and all(isinstance(v, (int, float)) for v in value)),
        type(None): ("a number or null", value is None or number),
    }[type(default)]
    if not ok:
        raise DataError(f"{where}: recognizer parameter {name!r} must be {expected} (got {value!r})")
    return value


def _hold_out(trials: list, share: float, seed: int) -> tuple[list, list]:
    """``trials`` split into (kept, held out), ``round(share * n)`` held out at random (seeded)."""
    import numpy as np

    order = np.random.default_rng(seed).permutation(len(trials))
    n = min(round(share * len(trials)), len(trials) - 1)
    return [trials[i] for i in sorted(order[n:])], [trials[i] for i in sorted(order[:n])]


def _names(trials) -> list[str]:
    return [t.name for t in trials]

