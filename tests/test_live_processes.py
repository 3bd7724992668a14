"""``stagetrack serve`` as separate processes: a restart resumes every station; two processes share a plant's stations."""

import json

import numpy as np
import pytest

from livetools import StateLog, client, endpoint, service_process, steps_per_frame, stop, wait_alive, wait_for_states, wait_until
from stagetrack.live.replay import Recording, replay
from stagetrack.trackers import make_tracker

pytestmark = [pytest.mark.live, pytest.mark.realdata]


def test_restarted_service_resumes_each_station_at_its_step(tv_bench, tmp_path):
    trial, observations, fitted, fitted_path = tv_bench
    expected = make_tracker("baseline-prob", fitted).predict(observations)
    recording = Recording(trial, observations, "stgcn")
    where, half = endpoint(), trial.n_frames // 2
    args = ["--stations", "s1,s2", "--method", "baseline-prob", "--fitted", str(fitted_path), "--state-dir", str(tmp_path),
            "--listen", where, "--no-scouting", "--rate", "5"]
    with client(where) as session:
        log = StateLog(session)
        with service_process(*args) as first:
            wait_alive(session, "s1")
            replay(session, "s1", recording, speed=0, frames=half)
            wait_until(lambda: log.has("s1", half - 1), what="the state of the last frame sent")
            out, err = stop(first)
        assert first.returncode == 0, err
        final = log.of("s1", "final")
        assert len(final) == 1 and final[0].frame == half - 1 and final[0].step == expected[half - 1]
        snapshot = json.loads((tmp_path / "s1.json").read_text())
        assert snapshot["frame"] == half - 1 and snapshot["seq"] == final[0].seq
        with service_process(*args) as second:
            wait_alive(session, "s1")
            resumed = wait_for_states(session, ["s1", "s2"], timeout_s=10)
            assert resumed["s1"].step == expected[half - 1] and resumed["s1"].frame == half - 1
            assert resumed["s2"].frame is None and resumed["s1"].seq > final[0].seq
            replay(session, "s1", recording, speed=0, start_frame=half)
            wait_until(lambda: log.has("s1", trial.n_frames - 1), what="the state of the trial's last frame")
            stop(second)
        assert second.returncode == 0
    after = [resumed["s1"]] + [s for s in log.of("s1", "change") if s.seq > final[0].seq]
    assert np.array_equal(steps_per_frame(after, range(half - 1, trial.n_frames)), expected[half - 1:])


def test_two_services_share_the_stations_of_a_plant(tv_bench, tmp_path):
    trial, observations, fitted, fitted_path = tv_bench
    plant = tmp_path / "plant.yaml"
    plant.write_text(
        f"tracker: {{method: baseline, fitted: {fitted_path}}}\n"
        "zenoh: {scouting: false}\n"
        "stations: [{name: line_a1}, {name: line_a2}, {name: line_b1}, {name: line_b2}]\n"
    )
    first, second = endpoint(), endpoint()
    recording = Recording(trial, observations[:300], "stgcn")
    expected = make_tracker("baseline", fitted).predict(observations[:300])[-1]
    stations = ["line_a1", "line_a2", "line_b1", "line_b2"]
    with (
        service_process("--config", str(plant), "--select", "line_a$*", "--listen", first) as a,
        service_process("--config", str(plant), "--select", "line_b$*", "--listen", second, "--connect", first) as b,
        client(first, second) as session,
    ):
        for station in stations:
            wait_alive(session, station)
        overlapping = service_process("--config", str(plant), "--select", "line_a1", "--connect", first)
        with overlapping as third:
            third.wait(timeout=20)
            assert third.returncode == 2 and "already served" in third.stderr.read()
        log = StateLog(session)
        for station in stations:
            replay(session, station, recording, speed=0)
        wait_until(lambda: all(log.has(s, 299) for s in stations), what="every station's last state")
        services = [json.loads(r.ok.payload.to_bytes()) for r in session.get("stagetrack/@stats/*", timeout=2)]
    assert sorted(sorted(s["stations"]) for s in services) == [["line_a1", "line_a2"], ["line_b1", "line_b2"]]
    assert all(s["counts"].get("unknown_station", 0) == 0 for s in services)
    assert all(log.of(s)[-1].step == expected for s in stations)
    for process in (a, b):
        stop(process)
        assert process.returncode == 0
