"""Progress: bars in a terminal, timed plain lines in a log, relayed from worker processes."""

import io
import re
import time

import pytest
from joblib import Parallel, delayed
from rich.console import Console
from typer.testing import CliRunner

from stagetrack.cli import app
from stagetrack.durations import fit_durations
from stagetrack.progress import Progress
from stagetrack.trackers import make_tracker

TINY = {"hidden": 4, "layers": 1, "fc": 4, "epochs": 1, "batch_size": 16}


def log_console() -> tuple[Console, io.StringIO]:
    stream = io.StringIO()
    return Console(file=stream, force_terminal=False, width=200), stream


def test_without_a_terminal_tasks_write_start_end_and_timed_status_lines():
    console, stream = log_console()
    with Progress(console, interval_s=0.05) as progress:
        task = progress.add("training task-lstm", total=4)
        progress.update(task, completed=1, status="epoch 1/4")
        time.sleep(0.3)
        progress.update(task, advance=3)
    lines = stream.getvalue().splitlines()
    assert re.fullmatch(r"\[\d\d:\d\d:\d\d\] training task-lstm: started", lines[0])
    status = [line for line in lines if "1/4 (epoch 1/4)" in line]
    assert len(status) >= 2, lines  # one every interval while the task runs
    assert re.search(r"training task-lstm: done in \d+ s$", lines[-1])


def test_a_queued_task_starts_at_its_first_update_and_stays_out_of_status_lines_until_then():
    console, stream = log_console()
    with Progress(console, interval_s=0.05) as progress:
        later = progress.add("scoring noise 0.5", total=2, queued=True)
        time.sleep(0.2)
        assert "noise 0.5" not in stream.getvalue()
        progress.update(later, advance=1)
        time.sleep(0.2)
        progress.update(later, advance=1)
    lines = stream.getvalue().splitlines()
    assert lines[0].endswith("scoring noise 0.5: started") and "scoring noise 0.5: 1/2" in lines[1]
    assert lines[-1].endswith("done in 0 s")


def test_disabled_progress_writes_nothing():
    console, stream = log_console()
    with Progress(console, enabled=False, interval_s=0.01) as progress:
        progress.update(progress.add("x", total=1), advance=1)
        with progress.relays() as hub:
            hub.relay("k", "y")(1, 1)
    assert stream.getvalue() == ""


def test_in_a_terminal_bars_go_and_no_log_lines_stay():
    stream = io.StringIO()
    console = Console(file=stream, force_terminal=True, width=120)
    with Progress(console, interval_s=0.01) as progress:
        progress.update(progress.add("scoring noise 0.3", total=2), advance=2)
    assert "scoring noise 0.3" in stream.getvalue()
    assert "started" not in stream.getvalue() and "done in" not in stream.getvalue()


def _work(relay, n):
    for i in range(1, n + 1):
        relay(i, n, f"step {i}")
    return n


def test_relays_carry_progress_from_worker_processes():
    console, stream = log_console()
    with Progress(console, interval_s=60) as progress:
        with progress.relays() as hub:
            relays = [hub.relay(k, f"job {k}") for k in range(3)]
            done = Parallel(n_jobs=2)(delayed(_work)(relay, 5) for relay in relays)
    assert done == [5, 5, 5]
    text = stream.getvalue()
    for k in range(3):
        assert f"job {k}: started" in text and re.search(rf"job {k}: done in \d+ s", text)


@pytest.mark.nn
def test_training_reports_every_optimiser_step_while_asked(nn_toy):
    pytest.importorskip("torch")
    from stagetrack.nn.training import reporting_steps

    task, trials = nn_toy
    fitted = fit_durations(task, trials[:8])
    calls = []
    with reporting_steps(lambda *args: calls.append(args)):
        trained = make_tracker("task-lstm", fitted, **(TINY | {"epochs": 3})).fit(trials[:8])
    total = calls[-1][1]
    # Every step, planned totals ahead of it, and a last call that closes the training.
    assert [step for step, _, _ in calls] == [*range(1, total + 1), total]
    assert all(planned > step for step, planned, _ in calls[:-1])
    assert total == trained.steps_ and calls[-1][2] == len(trained.history_)
    make_tracker("task-lstm", fitted, **TINY).fit(trials[:8])
    assert len(calls) == total + 1  # no hook outside the block


@pytest.mark.nn
def test_a_run_logs_every_training_and_condition_and_a_rerun_loads_the_saved_networks(tmp_path, monkeypatch):
    pytest.importorskip("torch")
    monkeypatch.chdir(tmp_path)  # the default models folder, runs/models, is relative to it
    config = tmp_path / "tiny.yaml"
    config.write_text(f"method_params:\n  task-lstm: {TINY}\n  action-lstm: {TINY}\nsynthetic_trials: 3\n")
    args = ["bench", "noise", "--config", config, "--methods", "task-lstm,action-lstm", "--noise", "0,0.5",
            "--jobs", 1, "--tasks", "lack_side_table,ha4m_gear_train"]
    first = CliRunner().invoke(app, [str(a) for a in [*args, "--out", tmp_path / "a"]])
    assert first.exit_code == 0, first.output
    for line in [
        "training task-lstm · Lack Side Table (synthetic) · split 0: started",
        "training task-lstm · HA4M Gear Train (synthetic) · split 0: done in",
        "training action-lstm · 2 tasks · split 0: done in",
        "scoring noise 0.0: done in", "scoring noise 0.5: done in",
        "networks: 3 trained, 0 loaded; saved in runs/models",
    ]:
        assert line in first.output, line
    # The generic network is trained once and saved for each task; a rerun loads all of them.
    saved = sorted(p.name.split("__")[0] for p in (tmp_path / "runs" / "models").glob("*.pt"))
    assert saved == ["action-lstm", "action-lstm", "task-lstm", "task-lstm"]
    again = CliRunner().invoke(app, [str(a) for a in [*args, "--out", tmp_path / "b"]])
    assert "networks: 0 trained, 3 loaded" in again.output and "training task-lstm" not in again.output
