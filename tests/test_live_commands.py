"""``stagetrack replay``, ``state`` and ``serve`` in this process: the synthetic loop, up-front checks, who did not answer, --help."""

import re
import time

import pytest
from typer.main import get_command
from typer.testing import CliRunner

from livetools import client, endpoint, network, wait_alive
from stagetrack.cli import app
from stagetrack.datasets.synthetic import builtin_profiles, synthetic_trials
from stagetrack.durations import fit_durations
from stagetrack.live.config import ServeConfig
from stagetrack.live.service import Service
from stagetrack.task import load_task
from stagetrack.trackers import make_tracker

pytestmark = pytest.mark.live


def run(*args, env=None):
    return CliRunner(env=env).invoke(app, [str(a) for a in args])


def one_line_failure(*args) -> str:
    result = run(*args)
    assert result.exit_code == 2, result.output
    assert len(result.output.strip().splitlines()) == 1 and "Traceback" not in result.output, result.output
    return result.output


@pytest.fixture(scope="module")
def fitted_files(tmp_path_factory):
    """Durations of two built-in tasks fitted on synthetic trials, saved under the built-in task's name, as a real run saves them."""
    folder = tmp_path_factory.mktemp("fitted")
    paths = {}
    for name in ("lack_side_table", "lack_tv_bench"):
        paths[name] = folder / f"{name}__split0.json"
        fit_durations(load_task(name), synthetic_trials(builtin_profiles()[name], 5, seed=3)).save(paths[name])
    return paths


def test_synthetic_replay_runs_the_whole_loop_as_fast_as_possible():
    result = run("replay", "--synthetic", "lack_side_table", "--serve", "--speed", "0", "--station", "s1")
    assert result.exit_code == 0, result.output
    output = " ".join(result.output.split())
    assert "as fast as possible" in output and "× 0" not in output
    frames = int(re.search(r"(\d+) frames as fast as possible", output).group(1))
    assert f"sent {frames} frames" in output
    steps = [int(step) for step in re.findall(r"frame \d+: step (\d+):", output)]
    assert steps[-1] == load_task("lack_side_table").n_steps - 1, "the tracker did not follow the trial to its end"


def test_synthetic_replay_takes_a_fitted_file_of_its_task_and_refuses_another(fitted_files):
    args = ("replay", "--synthetic", "lack_side_table", "--serve", "--speed", "0", "--station", "s1", "--method", "hmm")
    result = run(*args, "--fitted", fitted_files["lack_side_table"])
    assert result.exit_code == 0, result.output
    assert "sent" in result.output
    message = one_line_failure(*args, "--fitted", fitted_files["lack_tv_bench"])
    assert "fitted for task 'lack_tv_bench', but the station's task is 'lack_side_table'" in message


@pytest.mark.parametrize("serve", [True, False])
def test_a_bad_station_name_is_refused_at_once(serve):
    start = time.monotonic()
    message = one_line_failure("replay", "--synthetic", "lack_side_table", "--station", "bad-name", *(["--serve"] if serve else []))
    assert time.monotonic() - start < 5
    assert "--station must be a station name" in message and "'bad-name'" in message


def test_an_unknown_trial_is_refused_with_the_closest_names(shared_data):
    message = one_line_failure("replay", "--data", shared_data, "--trial", "Lack_TV_Bench/0006_oak_table")
    closest = message.split("the closest: ")[1].split(", ")
    assert len(closest) == 3 and all(name.startswith("Lack_TV_Bench/") for name in closest), message


@pytest.mark.parametrize("flag, value", [("--speed", "-1"), ("--speed", "nan"), ("--linger", "-2")])
def test_a_negative_speed_or_linger_is_refused(flag, value):
    assert f"{flag} must be a finite number ≥ 0" in one_line_failure("replay", "--synthetic", "lack_side_table", flag, value)


def test_state_exits_1_naming_who_did_not_answer(fitted_files):
    from stagetrack.durations import FittedTask

    fitted = FittedTask.load(fitted_files["lack_side_table"])
    where = endpoint()
    config = ServeConfig.model_validate({"stations": [{"name": "s1"}], "zenoh": network(listen=[where])})
    with Service(config, {"s1": make_tracker("baseline", fitted)}):
        with client(where) as session:
            wait_alive(session, "s1")
        answered = run("state", "s1", "--connect", where, "--no-scouting", "--timeout", "1")
        partly = run("state", "s1,nope", "--connect", where, "--no-scouting", "--timeout", "1")
    assert answered.exit_code == 0 and '"station":"s1"' in answered.stdout and answered.stderr == ""
    assert partly.exit_code == 1 and '"station":"s1"' in partly.stdout
    assert "no answer within 1 s from station nope" in partly.stderr
    nobody = endpoint()
    for args in ((), ("--stats",)):
        silent = run("state", *args, "--connect", nobody, "--no-scouting", "--timeout", "0.5")
        assert silent.exit_code == 1 and silent.stdout == "" and "no answer within 0.5 s from any service" in silent.stderr
    assert "stations: not station names (a letter, then letters, digits or underscores): 'bad-name'" in one_line_failure("state", "s1,bad-name")


def test_serve_counts_its_stations_in_words(fitted_files):
    result = run("serve", "--stations", "s1", "--fitted", fitted_files["lack_side_table"], "--listen", endpoint(),
                 "--no-scouting", "--duration", "0.5")
    assert result.exit_code == 0, result.output
    assert "serving 1 station as" in result.output


@pytest.mark.parametrize("command", ["serve", "replay", "state"])
def test_help_shows_every_option_s_default(command):
    params = [p for p in get_command(app).commands[command].params if p.name != "help"]
    text = run(command, "--help", env={"COLUMNS": "400", "TERM": "dumb"}).output
    rows = {line.split()[1]: line for line in text.splitlines() if line.startswith("│ ") and len(line.split()) > 1}
    for param in params:
        name = param.opts[0] if param.param_type_name == "option" else param.name
        assert "[default: " in rows[name], f"{command} {name}: {rows[name]}"
        assert not re.search(r"\(default[ :]", rows[name]), f"{command} {name} writes its default inline: {rows[name]}"
