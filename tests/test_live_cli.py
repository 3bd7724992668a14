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


def test_a_taken_dashboard_port_is_one_line_and_the_process_exits(tmp_path):
    import socket

    from livetools import endpoint
    from stagetrack.datasets.synthetic import builtin_profiles, synthetic_trials
    from stagetrack.durations import fit_durations

    trials = synthetic_trials(builtin_profiles()["lack_side_table"], 4)
    fit_durations(trials[0].task, trials).save(tmp_path / "fitted.json")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        message = fails("serve", "--stations", "s1", "--fitted", tmp_path / "fitted.json", "--listen", endpoint(),
                        "--no-scouting", "--dashboard", f"127.0.0.1:{taken.getsockname()[1]}")
    assert "the web server did not start" in message
