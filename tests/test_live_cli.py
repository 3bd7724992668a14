"""The live commands' bad input: one line naming the file or field, exit status 2, before anything is served."""

import socket
from contextlib import contextmanager

import pytest
from typer.testing import CliRunner

from stagetrack.cli import app

pytest.importorskip("zenoh", reason="the live extra (eclipse-zenoh) is not installed")


def fails(*args: str) -> str:
    result = CliRunner().invoke(app, [str(a) for a in args])
    assert result.exit_code == 2, result.output
    assert len(result.output.strip().splitlines()) == 1 and "Traceback" not in result.output, result.output
    return " ".join(result.output.split())


@pytest.fixture
def fitted(tmp_path):
    """Durations of the Lack Side Table fitted on synthetic trials."""
    from stagetrack.datasets.synthetic import builtin_profiles, synthetic_trials
    from stagetrack.durations import fit_durations

    trials = synthetic_trials(builtin_profiles()["lack_side_table"], 4)
    fit_durations(trials[0].task, trials).save(tmp_path / "fitted.json")
    return tmp_path / "fitted.json"


def test_serve_reports_bad_configuration_in_one_line(tmp_path):
    assert "--stations: not station names" in fails("serve", "--stations", "bad-name", "--fitted", tmp_path / "f.json")
    assert "f.json: cannot read fitted task" in fails("serve", "--stations", "s1", "--fitted", tmp_path / "f.json")
    assert "give 'fitted'" in fails("serve", "--stations", "s1")
    plant = tmp_path / "plant.yaml"
    plant.write_text("stations: [{name: s1}]\nrate_hz: -1\n")
    assert "rate_hz" in fails("serve", "--config", plant)
    assert "matches none of the stations" in fails("serve", "--stations", "s1", "--fitted", plant, "--select", "x$*")
    for select in ("a/b", "x#", "$*", ""):
        assert fails("serve", "--stations", "s1", "--select", select).startswith("error: --select must be '*', '**' or a station name")
    plant.write_text("stations: [{name: s1}]\nselect: a$*$*\n")
    assert "select: must be '*'" in fails("serve", "--config", plant)


@pytest.mark.realdata
def test_serve_refuses_offline_decoders_and_unknown_trials(shared_data):
    assert "offline decoder" in fails("serve", "--stations", "s1", "--method", "hmm-viterbi", "--task", "lack_tv_bench",
                                      "--train-data", shared_data)
    assert "no trial 'nope'" in fails("replay", "--data", shared_data, "--trial", "nope")
    assert "unknown method" in fails("serve", "--stations", "s1", "--method", "nope", "--task", "lack_tv_bench",
                                     "--train-data", shared_data)


def test_a_taken_dashboard_port_is_one_line_and_the_process_exits(fitted):
    from livetools import endpoint

    with taken_port() as port:
        message = fails("serve", "--stations", "s1", "--fitted", fitted, "--listen", endpoint(),
                        "--no-scouting", "--dashboard", f"127.0.0.1:{port}")
    assert message.startswith(f"error: dashboard 127.0.0.1:{port}: cannot listen: Address already in use")


@contextmanager
def taken_port():
    """A loopback TCP port that another socket listens on meanwhile."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        yield taken.getsockname()[1]


@pytest.mark.parametrize("flag, value, message", [
    ("--rate", "0", "--rate must be greater than 0 (got 0)"),
    ("--stale-after", "0", "--stale-after must be greater than 0 (got 0)"),
    ("--publish", "always", "--publish must be 'change' or 'frame' (got 'always')"),
    ("--mode", "banana", "--mode must be 'peer', 'client' or 'router' (got 'banana')"),
    ("--listen", "nonsense", "--listen: expected PROTOCOL/ADDRESS, e.g. tcp/127.0.0.1:7447 (got 'nonsense')"),
    ("--connect", "tcp/127.0.0.1:70000", "--connect: port must be 0..65535 (got 'tcp/127.0.0.1:70000')"),
    ("--dashboard", "localhost:99999", "--dashboard: port must be 0..65535 (got 'localhost:99999')"),
    ("--dashboard", "8000", "--dashboard: expected HOST:PORT, e.g. 127.0.0.1:8000 (got '8000')"),
])
def test_a_bad_serve_flag_is_named_as_typed(flag, value, message):
    assert fails("serve", flag, value) == f"error: {message}"


def test_a_bad_value_of_the_plant_file_names_the_file_and_the_field(tmp_path):
    plant = tmp_path / "plant.yaml"
    for line, field in [("rate_hz: 0", "rate_hz"), ("dashboard: 'x:99999'", "dashboard"), ("zenoh: {listen: [nonsense]}", "zenoh.listen")]:
        plant.write_text(f"stations: [{{name: s1}}]\n{line}\n")
        assert f"{plant}: invalid service configuration: {field}: " in fails("serve", "--config", plant)


def test_serve_without_stations_names_the_flags_to_give():
    assert fails("serve") == "error: give --stations NAMES (comma-separated) or --config FILE (a plant file with its stations)"


@pytest.mark.parametrize("command", [["replay", "--synthetic", "lack_side_table"], ["serve", "--stations", "s1"]])
def test_a_listen_port_in_use_is_one_line_without_zenoh_s_source_paths(command, fitted):
    with taken_port() as port:
        message = fails(*command, "--fitted", fitted, "--no-scouting", "--listen", f"tcp/127.0.0.1:{port}")
    assert message.startswith("error: cannot open a Zenoh session: ") and "Address already in use" in message
    assert ".rs:" not in message and ".cargo" not in message


def test_a_dashboard_address_may_be_an_ipv6_host_in_brackets():
    from stagetrack.live.config import host_port

    assert host_port("[::1]:8000") == ("::1", 8000)
    assert host_port("127.0.0.1:0") == ("127.0.0.1", 0)
    with pytest.raises(ValueError, match="port must be 0..65535"):
        host_port("[::1]:70000")
