"""The README's live-service section: its plant file parses and resolves, and every fitted file it names comes from a command it quotes."""

import re
from pathlib import Path

import pytest
import yaml

from stagetrack.datasets.synthetic import builtin_profiles, synthetic_trials
from stagetrack.durations import fit_durations
from stagetrack.live.config import load_serve_config
from stagetrack.task import load_task

README = Path(__file__).resolve().parents[1] / "README.md"


def live_section() -> str:
    return re.search(r"\n## Live tracking for robot cells\n(.*?)(?=\n## |\Z)", README.read_text(), re.S).group(1)


def plant_yaml() -> str:
    return re.search(r"```yaml\n(.*?)```", live_section(), re.S).group(1)


@pytest.fixture
def plant(tmp_path, monkeypatch):
    """The README's plant file in a project folder of its own, its default's fitted file written where it points."""
    project = tmp_path / "project"
    project.mkdir()
    (project / "plant.yaml").write_text(plant_yaml())
    fitted = project / yaml.safe_load(plant_yaml())["tracker"]["fitted"]
    fitted.parent.mkdir(parents=True)
    task = load_task(fitted.name.split("__")[0])
    fit_durations(task, synthetic_trials(builtin_profiles()[task.name], 5, seed=4)).save(fitted)
    monkeypatch.chdir(project)
    return project


def test_the_plant_file_resolves_each_station_s_tracker(plant):
    config = load_serve_config(Path("plant.yaml"))
    specs = {s.name: config.tracker_spec(s) for s in config.stations}
    assert specs["cell_1"].fitted is not None and specs["cell_1"].method == "baseline-prob"
    # cell_2 names another task: it is fitted at start-up on its own, not given the default's durations.
    assert (specs["cell_2"].task, specs["cell_2"].fitted, specs["cell_2"].method) == ("lack_side_table", None, "hmm")


def test_the_plant_file_builds_its_trackers_on_the_real_data(plant, shared_data):
    from stagetrack.live.service import Service

    (plant.parent / "shared").mkdir()
    (plant.parent / "shared" / "data").symlink_to(shared_data)
    service = Service(load_serve_config(Path("plant.yaml")))
    assert {name: s.task.name for name, s in service.stations.items()} == {"cell_1": "lack_tv_bench", "cell_2": "lack_side_table"}


def test_every_fitted_file_named_comes_from_a_quoted_command():
    section = live_section()
    folders = {Path(path).parents[1] for path in re.findall(r"(runs/\S+/fitted/\S+\.json)", section)}
    assert folders, "the live section names no fitted files"
    for folder in folders:
        assert f"--out {folder}`" in section, f"no command in the live section writes {folder}"
