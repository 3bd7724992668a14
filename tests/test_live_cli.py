"""The live commands' bad input: one line naming the file or field, exit status 2, before anything is served."""

import pytest
from typer.testing import CliRunner

from stagetrack.cli import app

pytest.importorskip("zenoh", reason="the live extra (eclipse-zenoh) is not installed")


def fails(*args: str) -> str:
    result = CliRunner().invoke(app, [str(a) for a in args])
    assert result.exit_code == 2, result.output
    return " ".join(result.output.split())


def test_serve_reports_bad_configuration_in_one_line(tmp_path):
    assert "stations.0.name" in fails("serve", "--stations", "bad-name", "--fitted", tmp_path / "f.json")
    assert "f.json: cannot read fitted task" in fails("serve", "--stations", "s1", "--fitted", tmp_path / "f.json")
    assert "give 'fitted'" in fails("serve", "--stations", "s1")
    plant = tmp_path / "plant.yaml"
    plant.write_text("stations: [{name: s1}]\nrate_hz: -1\n")
    assert "rate_hz" in fails("serve", "--config", plant)
    assert "matches none of the stations" in fails("serve", "--stations", "s1", "--fitted", plant, "--select", "x$*")


@pytest.mark.realdata
def test_serve_refuses_offline_decoders_and_unknown_trials(shared_data):
    assert "offline decoder" in fails("serve", "--stations", "s1", "--method", "hmm-viterbi", "--task", "lack_tv_bench",
                                      "--train-data", shared_data)
    assert "no trial 'nope'" in fails("replay", "--data", shared_data, "--trial", "nope")
    assert "unknown method" in fails("serve", "--stations", "s1", "--method", "nope", "--task", "lack_tv_bench",
                                     "--train-data", shared_data)
