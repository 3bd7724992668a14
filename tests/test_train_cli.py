"""``stagetrack train``: says when it runs on synthetic trials, names the network file and how to serve it."""

import re
import shlex

import pytest
from typer.testing import CliRunner

from stagetrack.cli import app

TINY = "method_params:\n  task-lstm: {hidden: 8, layers: 1, fc: 8, epochs: 1, min_steps: 0}\nsynthetic_trials: 5\n"


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        ([], "lack_coffee_table, lack_side_table, lack_tv_bench, ha4m_gear_train"),
        (["--data", "{tmp}"], "ha4m_gear_train, lack_coffee_table, lack_side_table, lack_tv_bench"),
    ],
)
def test_an_unknown_task_is_one_line_naming_tasks(tmp_path, args, expected):
    result = run("train", "--method", "task-lstm", "--tasks", "nope,lack_side_table", "--models", tmp_path / "models",
                 *[a.format(tmp=tmp_path) for a in args])
    assert result.exit_code == 2, result.output
    assert result.output == f"error: --tasks: unknown task 'nope'; expected one of {expected}\n"


def test_an_unknown_task_in_the_config_file_names_the_file(tmp_path):
    path = tmp_path / "train.yaml"
    path.write_text("tasks: [nope, also_not]\n")
    result = run("train", "--method", "task-lstm", "--config", path, "--models", tmp_path / "models")
    assert result.exit_code == 2 and result.output.startswith(f"error: {path}: tasks: unknown tasks 'nope', 'also_not'; "), result.output


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny task-lstm trained twice (trained, then loaded) on synthetic Lack Side Table trials, in a fresh folder."""
    pytest.importorskip("torch")
    folder = tmp_path_factory.mktemp("train")
    config = folder / "tiny.yaml"
    config.write_text(TINY)
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(folder)
        args = ["train", "--method", "task-lstm", "--config", "tiny.yaml", "--tasks", "lack_side_table", "--jobs", "1"]
        first, again = run(*args), run(*args)
    assert first.exit_code == 0 and again.exit_code == 0, first.output + again.output
    return folder, first.output, again.output


@pytest.mark.nn
def test_train_without_data_says_first_that_it_runs_on_synthetic_trials(trained):
    _, output, _ = trained
    assert output.splitlines()[0].startswith("Synthetic trials (5 per task, drawn from profiles calibrated on the real data)")
    assert "Give --data DIR" in output.splitlines()[0]


@pytest.mark.nn
def test_train_names_the_network_file_and_a_serve_command_that_works(trained):
    from stagetrack.config import load_config
    from stagetrack.durations import fit_durations
    from stagetrack.experiments import load_trials
    from stagetrack.live.config import TrackerSpec
    from stagetrack.live.loading import build_tracker
    from stagetrack.splits import split_tasks

    folder, first, again = trained
    checkpoints = sorted((folder / "runs" / "models").glob("*.pt"))
    assert len(checkpoints) == 1
    name = f"runs/models/{checkpoints[0].name}"
    sidecar = name.removesuffix(".pt") + ".json"
    assert f"task-lstm · synthetic_lack_side_table: trained and saved in {name} (description: {sidecar})" in first
    assert f"task-lstm · synthetic_lack_side_table: loaded from {name} (description: {sidecar})" in again
    serve = re.search(r"serve it: `([^`]+)`", first).group(1)
    assert "it serves only synthetic_lack_side_table" in first and "not the real lack_side_table" in first
    assert "stagetrack bench noise --tasks lack_side_table --methods baseline --noise 0 --config tiny.yaml" in first
    words = shlex.split(serve)
    options = dict(zip(words[2::2], words[3::2]))
    assert words[:2] == ["stagetrack", "serve"] and options["--model"] == name
    # The fitted file that bench noise would write: durations fitted on the same split's training trials.
    settings = load_config(folder / "tiny.yaml", tasks=["lack_side_table"])
    split = split_tasks(load_trials(settings)[0], settings.split, 0)["synthetic_lack_side_table"]
    fitted = folder / options["--fitted"]
    fitted.parent.mkdir(parents=True)
    fit_durations(split.train[0].task, split.train).save(fitted)
    tracker = build_tracker(TrackerSpec(method=options["--method"], model=folder / name, fitted=fitted))
    assert tracker.task.name == "synthetic_lack_side_table"


def test_a_network_loaded_from_the_shipped_models_is_named_by_its_file(tmp_path, monkeypatch):
    from stagetrack.nn.store import SHIPPED_MODELS

    pytest.importorskip("torch")
    monkeypatch.chdir(tmp_path)
    result = run("train", "--method", "trial-lstm", "--tasks", "lack_side_table", "--jobs", "1")
    assert result.exit_code == 0, result.output
    [shipped] = SHIPPED_MODELS.glob("trial-lstm__synthetic_lack_side_table__*.pt")
    assert f"trial-lstm · synthetic_lack_side_table: loaded from {shipped.as_posix()} (description: " in result.output
    assert f"--model {shipped.as_posix()} --fitted runs/synthetic-noise/fitted/synthetic_lack_side_table__split0.json" in result.output
