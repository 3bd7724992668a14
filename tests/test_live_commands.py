"""``stagetrack replay``, ``state`` and ``serve`` in this process: the synthetic loop, up-front checks, who did not answer, --help."""

import re
import time

import pytest
from typer.main import get_command
from typer.testing import CliRunner

from livetools import client, endpoint, network, service_process, stop, wait_alive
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
    progress = " ".join(result.stderr.split())
    assert "as fast as possible" in progress and "× 0" not in progress
    frames = int(re.search(r"(\d+) frames as fast as possible", progress).group(1))
    # The results on stdout, the progress on stderr: `replay ... | grep step` sees every change of step.
    assert result.stdout.splitlines()[-1] == f"sent {frames} frames"
    steps = [int(step) for step in re.findall(r"^frame \d+: step (\d+):", result.stdout, re.M)]
    assert steps[-1] == load_task("lack_side_table").n_steps - 1, "the tracker did not follow the trial to its end"
    assert "frame " not in result.stderr and "replaying" not in result.stdout
    assert re.search(r"^service listening on (tcp/127\.0\.0\.1:\d+): stagetrack state --connect \1$", result.stderr, re.M), result.stderr


def test_replay_serve_listens_where_told_so_that_state_reaches_it():
    where = endpoint()
    args = ("--synthetic", "lack_side_table", "--serve", "--listen", where, "--station", "s1", "--linger", "30")
    with service_process(*args, command="replay") as process, client(where) as session:
        wait_alive(session, "s1", timeout_s=30)
        asked = run("state", "s1", "--connect", where, "--no-scouting", "--timeout", "2")
        out, err = stop(process)
    assert asked.exit_code == 0 and '"station":"s1"' in asked.stdout, asked.output
    assert f"service listening on {where}: stagetrack state --connect {where}" in err.splitlines()


@pytest.mark.parametrize("args, message", [
    (("--listen", "tcp/127.0.0.1:0"), "--listen: with --serve, give a port other than 0"),
    (("--listen", "tcp/127.0.0.1:00"), "--listen: with --serve, give a port other than 0"),
    (("--mode", "client"), "--mode client: with --serve the service must listen"),
    (("--model", "task-lstm.pt"), "--model: a synthetic trial has no data to fit step durations on; give --fitted too"),
])
def test_replay_serve_refuses_what_it_cannot_honour(args, message):
    failure = one_line_failure("replay", "--synthetic", "lack_side_table", "--serve", *args)
    assert failure.startswith(f"error: {message}") and "train_data" not in failure, failure


def test_a_dashboard_on_port_0_says_and_serves_the_port_it_took(fitted_files):
    import json
    import urllib.request

    from stagetrack.durations import FittedTask

    config = ServeConfig.model_validate({"stations": [{"name": "s1"}], "zenoh": network(listen=[endpoint()]),
                                         "dashboard": "127.0.0.1:0"})
    with Service(config, {"s1": make_tracker("baseline", FittedTask.load(fitted_files["lack_side_table"]))}) as service:
        url = service.dashboard_url
        with urllib.request.urlopen(f"{url}api/stations", timeout=5) as response:
            served = json.load(response)
    assert re.fullmatch(r"http://127\.0\.0\.1:\d+/", url) and not url.endswith(":0/"), url
    assert [s["station"] for s in served] == ["s1"]
    result = run("serve", "--stations", "s1", "--fitted", fitted_files["lack_side_table"], "--listen", endpoint(),
                 "--no-scouting", "--dashboard", "127.0.0.1:0", "--duration", "0.5")
    assert result.exit_code == 0, result.output
    assert re.search(r"dashboard http://127\.0\.0\.1:\d+/", result.output) and ":0/" not in result.output, result.output


def test_the_trial_of_replay_s_help_is_in_the_shared_data(shared_data):
    from stagetrack.datasets import open_data

    trial = next(p for p in get_command(app).commands["replay"].params if p.name == "trial")
    example = re.search(r"e\.g\. (\S+)", trial.help).group(1)
    assert example in {t.name for t in open_data(shared_data).trials()}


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
