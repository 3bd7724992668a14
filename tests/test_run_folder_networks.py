"""The run's note on its networks says where they were loaded from, and claims "saved in" only for what was saved."""

import re
from pathlib import Path

import pytest

from stagetrack.experiments import networks_note

# How benchmarks/readme_tables.py reads the note into the README's Performance table.
README_PATTERN = r"networks: (\d+) trained, (\d+) loaded"


@pytest.mark.parametrize(
    ("trained", "loaded_from", "models_dir", "note"),
    [
        (0, [Path("shipped")] * 9, Path("runs/models"), "networks: 0 trained, 9 loaded from shipped"),
        (3, [], Path("runs/models"), "networks: 3 trained, 0 loaded; saved in runs/models"),
        (2, [Path("runs/models"), Path("shipped"), Path("runs/models")], Path("runs/models"),
         "networks: 2 trained, 3 loaded (2 from runs/models, 1 from shipped); saved in runs/models"),
        (2, [], None, "networks: 2 trained, 0 loaded"),
    ],
)
def test_the_note_names_where_networks_came_from_and_went(trained, loaded_from, models_dir, note):
    assert networks_note(trained, loaded_from, models_dir) == note
    assert re.match(README_PATTERN, note).groups() == (str(trained), str(len(loaded_from)))


def test_a_folder_inside_the_working_folder_is_shown_relative_to_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert networks_note(0, [tmp_path / "models"], tmp_path / "models") == "networks: 0 trained, 1 loaded from models"


@pytest.mark.nn
def test_networks_found_among_the_shipped_ones_are_said_to_come_from_there(tmp_path):
    pytest.importorskip("torch")
    from stagetrack.config import BenchConfig
    from stagetrack.experiments import fit_trackers, load_trials
    from stagetrack.nn.store import SHIPPED_MODELS
    from stagetrack.splits import split_tasks

    # The synthetic default's task-lstm networks ship with the package; an empty models folder has none.
    config = BenchConfig(methods=["task-lstm"], tasks=["synthetic_lack_side_table"], models_dir=tmp_path, n_jobs=1)
    trials, _ = load_trials(config)
    notes: list[str] = []
    fit_trackers(config, {0: split_tasks(trials, config.split, 0)}, notes=notes)
    assert notes[-1].startswith("networks: 0 trained, 1 loaded from ") and notes[-1].endswith(SHIPPED_MODELS.name)
    assert "saved in" not in notes[-1] and not list(tmp_path.iterdir())
