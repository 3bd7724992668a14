"""benchmarks/speed.py on a tiny input: what it writes for the README's speed table."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
SPEC = importlib.util.spec_from_file_location("speed", ROOT / "benchmarks" / "speed.py")
speed = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(speed)


def test_online_trackers_get_speeds_and_offline_ones_no_check_share(tmp_path):
    speed.main(["--methods", "baseline", "hmm-viterbi", "--frames", "3000", "--repeats", "3", "--out", str(tmp_path)])
    results = pd.read_csv(tmp_path / "results.csv").set_index(["method", "input"])
    online = results.loc["baseline"]
    assert (online["frames_per_s"] > 0).all() and (online["unchecked_frames_per_s"] > 0).all()
    assert online[["check_share", "check_share_min", "check_share_max"]].notna().all().all()
    # An offline tracker has no update to check: no share, rather than a share of zero.
    assert results.loc["hmm-viterbi"][["check_share", "check_share_min", "check_share_max"]].isna().all().all()


def test_the_check_share_pools_the_time_of_every_round(monkeypatch):
    task = speed.load_task("ha4m_gear_train")
    rng = np.random.default_rng(0)
    trials = [speed.walk_trial(task, f"speed-{i}", rng) for i in range(2)]
    tracker = speed.make_tracker("baseline", speed.fit_durations(task, trials))
    # Seconds per trial of the (checked, unchecked) copy: a fast round with share 0.5, a slow one with 0.1.
    seconds = [(1.0, 0.5), (3.0, 2.7)]
    calls = []

    def fake_cpu_seconds(copy, observations):
        round_ = len(calls) // (2 * len(trials))
        calls.append(round_)
        return seconds[round_][copy._observe.__func__ is speed._count_run]

    monkeypatch.setattr(speed, "cpu_seconds", fake_cpu_seconds)
    [row] = speed.timed(tracker, {"hard": [t.ideal_actions.tolist() for t in trials]}, repeats=2)
    # The slow round weighs three times as much as the fast one, not the same: 0.2, not 0.3.
    assert row["check_share"] == pytest.approx(1 - (0.5 + 2.7) / (1.0 + 3.0))
    assert (row["check_share_min"], row["check_share_max"]) == pytest.approx((0.1, 0.5))
    frames = 2 * sum(t.n_frames for t in trials)
    assert row["frames_per_s"] == pytest.approx(frames / (2 * (1.0 + 3.0)))
    assert row["unchecked_frames_per_s"] == pytest.approx(frames / (2 * (0.5 + 2.7)))


def test_the_script_runs_as_the_readme_runs_it_after_the_tests_have_imported_it(tmp_path):
    # The tests load speed.py as a nameless module; nothing they leave behind may break the script.
    speed.main(["--methods", "baseline", "--frames", "300", "--repeats", "1"])
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "speed.py"), "--methods", "baseline", "--frames", "300",
         "--repeats", "1", "--out", str(tmp_path)],
        capture_output=True, text=True, check=False,
    )
    assert done.returncode == 0, done.stderr
    assert set(pd.read_csv(tmp_path / "results.csv")["input"]) == {"hard", "soft"}
