"""The service over loopback Zenoh, in this process: a real IKEA ASM trial end to end, bad messages, queries, staleness."""

import json
import time

import numpy as np
import pytest

from livetools import (
    StateLog, client, endpoint, network, observation_publisher, steps_per_frame, wait_alive, wait_for_states, wait_until, zenoh,
)
from stagetrack.datasets import open_data
from stagetrack.datasets.synthetic import builtin_profiles, synthetic_trials
from stagetrack.durations import fit_durations
from stagetrack.live.config import ServeConfig
from stagetrack.live.replay import Recording, replay
from stagetrack.live.service import Service
from stagetrack.trackers import make_tracker

pytestmark = pytest.mark.live


@pytest.fixture(scope="module")
def side_tables(shared_data):
    """Real Lack Side Table trials of IKEA ASM with the released ST-GCN's top-1 and probabilities."""
    folder = open_data(shared_data)
    trials = folder.trials(["lack_side_table"])
    return trials, folder.recognizer("stgcn", trials), folder.recognizer("stgcn", trials, soft=True)


@pytest.fixture(scope="module")
def synthetic_side_table():
    """The Lack Side Table fitted on synthetic trials: the tests of message handling need no real data."""
    trials = synthetic_trials(builtin_profiles()["lack_side_table"], 5, seed=2)
    return fit_durations(trials[0].task, trials)


def serve(stations, trackers, **settings):
    where = endpoint()
    config = ServeConfig.model_validate({"stations": [{"name": s} for s in stations], "zenoh": network(listen=[where])} | settings)
    return Service(config, trackers), where


@pytest.mark.realdata
@pytest.mark.parametrize("method, soft, publish", [("baseline-prob", False, "change"), ("hmm", True, "frame")])
def test_published_steps_equal_predict_frame_for_frame(side_tables, method, soft, publish):
    trials, hard, probs = side_tables
    trial, train = trials[0], trials[1:]
    observations = (probs if soft else hard).observations(trial)
    tracker = make_tracker(method, fit_durations(trial.task, train)).fit(train)
    expected = tracker.predict_estimates(observations)
    service, where = serve(["s1"], {"s1": tracker}, publish=publish)
    with service, client(where) as session:
        log = StateLog(session)
        wait_alive(session, "s1")
        assert replay(session, "s1", Recording(trial, observations, "stgcn"), speed=0) == trial.n_frames
        last = trial.n_frames - 1
        wait_until(lambda: log.has("s1", last), what="a state of the last frame")
        published = log.of("s1", publish)
    if publish == "frame":
        assert [s.frame for s in published] == list(range(trial.n_frames))
        assert [s.step for s in published] == expected.steps.tolist()
        np.testing.assert_allclose([s.confidence for s in published], expected.confidence)
    else:
        assert np.array_equal(steps_per_frame(published, range(trial.n_frames)), expected.steps)
    assert {s.tracker for s in published} == {method} and published[-1].step_name == trial.task.step_name(expected.steps[-1])
    assert [s.seq for s in published] == sorted({s.seq for s in published})


def test_bad_messages_are_counted_and_never_stop_the_service(synthetic_side_table, caplog):
    fitted = synthetic_side_table
    service, where = serve(["s1", "s2"], {s: make_tracker("hmm", fitted) for s in ("s1", "s2")})
    n_actions = fitted.task.n_actions
    good = lambda frame, **extra: json.dumps({"timestamp": time.time(), "frame": frame, "action": 0} | extra)  # noqa: E731
    with service, client(where) as session:
        wait_alive(session, "s2")
        sent = [
            ("s1", b"{not json"),
            ("s1", b'{"timestamp": 1.0, "frame": 2}'),
            ("s1", json.dumps({"timestamp": 1.0, "frame": 0, "probs": [0.5, 0.5]})),
            ("s1", json.dumps({"timestamp": 1.0, "frame": 1, "probs": [float("nan")] * n_actions})),
            ("nobody", good(0)),
            ("s1", good(5)),
            ("s1", good(5)),
            ("s1", good(3)),
            ("s2", json.dumps({"timestamp": 1.0, "frame": 0, "probs": [1.0 / n_actions] * n_actions})),
            ("s1", good(6)),
        ]
        publisher = {}
        for station, payload in sent:
            if station not in publisher:
                publisher[station] = session.declare_publisher(f"stagetrack/{station}/obs")
                wait_until(lambda: station == "nobody" or publisher[station].matching_status.matching, what="a subscriber")
            publisher[station].put(payload)
        wait_until(lambda: service.stats()["stations"]["s1"].get("processed") == 2, what="the last good frame")
        states = wait_for_states(session, ["s1", "s2"], timeout_s=5)
        replies = list(session.get("stagetrack/@stats/*", timeout=2))
    counts = json.loads(replies[0].ok.payload.to_bytes())
    assert counts["counts"]["malformed"] == 3 and counts["counts"]["unknown_station"] == 1 and counts["counts"]["invalid"] == 1
    s1 = counts["stations"]["s1"]
    assert (s1["duplicate"], s1["out_of_order"], s1["invalid"], s1["malformed"], s1["processed"]) == (1, 1, 1, 3, 2)
    logged = [r.getMessage() for r in caplog.records if r.name == "stagetrack.live.service"]
    for kind, n in (("malformed", 3), ("unknown_station", 1), ("invalid", 1), ("duplicate", 1), ("out_of_order", 1)):
        assert sum(m.startswith(f"[{kind} #") for m in logged) == n, logged
    assert any("NaN" in m for m in logged), logged
    assert states["s1"].frame == 6 and states["s1"].reason == "query" and states["s2"].frame == 0


def test_a_flood_of_bad_messages_logs_the_first_ten_then_one_in_a_thousand(synthetic_side_table, caplog):
    service, _ = serve(["s1"], {"s1": make_tracker("baseline", synthetic_side_table)})
    for _ in range(2000):
        service._take("stagetrack/s1/obs", b"{not json")
    logged = [r.getMessage() for r in caplog.records if r.name == "stagetrack.live.service"]
    assert [m.split("]")[0] for m in logged] == [f"[malformed #{n}" for n in (*range(1, 11), 1000, 2000)]
    assert service.counts["malformed"] == 2000 and service.stations["s1"].counts["malformed"] == 2000


def test_silent_station_is_reported_stale_and_fresh_again(synthetic_side_table):
    fitted = synthetic_side_table
    service, where = serve(["s1"], {"s1": make_tracker("baseline", fitted)}, stale_after_s=0.3, rate_hz=20)
    with service, client(where) as session:
        log = StateLog(session)
        publisher = observation_publisher(session, "s1")
        publisher.put(json.dumps({"timestamp": time.time(), "frame": 0, "action": 0}))
        wait_until(lambda: log.has("s1", 0, "change"), what="the first state")
        wait_until(lambda: log.of("s1", "stale"), what="a stale state")
        stale_seq = log.of("s1", "stale")[0].seq
        # Rate states go on while the station is silent (20 Hz): wait for a few, then check them.
        wait_until(lambda: len([s for s in log.of("s1", "rate") if s.seq > stale_seq]) >= 3, what="rate states after the stale one")
        assert all(s.stale for s in log.of("s1", "rate") if s.seq > stale_seq)
        publisher.put(json.dumps({"timestamp": time.time(), "frame": 1, "action": 0}))
        wait_until(lambda: log.has("s1", 1, "change"), what="the state after the pause")
        assert not log.of("s1", "change")[-1].stale


def test_only_a_station_whose_input_stopped_is_warned_about(synthetic_side_table, caplog):
    fitted = synthetic_side_table
    service, where = serve(["fed", "idle"], {s: make_tracker("baseline", fitted) for s in ("fed", "idle")},
                           stale_after_s=0.3, rate_hz=20)
    with service, client(where) as session:
        log = StateLog(session)
        publisher = observation_publisher(session, "fed")
        publisher.put(json.dumps({"timestamp": time.time(), "frame": 0, "action": 0}))
        wait_until(lambda: log.of("fed", "stale"), what="the fed station stale")
        # Waiting is still no input: its state says stale (as the dashboard shows it), without a warning.
        wait_until(lambda: any(s.stale and s.frame is None for s in log.of("idle")), what="the idle station's stale state")
    warned = [r.getMessage() for r in caplog.records if r.name == "stagetrack.live.service" and r.levelname == "WARNING"]
    assert [m for m in warned if "stale" in m] == ["station fed is stale: no observation for 0.3 s"]


def test_shutdown_publishes_the_final_state_of_every_station(side_tables):
    trials = side_tables[0]
    fitted = fit_durations(trials[0].task, trials)
    service, where = serve(["s1", "s2"], {s: make_tracker("baseline", fitted) for s in ("s1", "s2")}, rate_hz=0.5)
    with client(where) as session:
        service.start()
        log = StateLog(session)
        wait_alive(session, "s2")
        publisher = observation_publisher(session, "s1", congestion_control=zenoh.CongestionControl.BLOCK)
        for frame in range(200):
            publisher.put(json.dumps({"timestamp": time.time(), "frame": frame, "action": 0}))
        wait_until(lambda: service.stats()["stations"]["s1"].get("processed") == 200, what="every frame")
        service.stop()
        wait_until(lambda: len(log.of("s1", "final")) == 1 and len(log.of("s2", "final")) == 1, what="the final states")
    assert log.of("s1", "final")[0].frame == 199 and log.of("s2", "final")[0].frame is None


def test_replay_keeps_the_requested_speed(side_tables):
    trials, hard, _ = side_tables
    trial = trials[0]
    fitted = fit_durations(trial.task, trials[1:])
    service, where = serve(["s1"], {"s1": make_tracker("baseline", fitted)}, publish="frame")
    with service, client(where) as session:
        log = StateLog(session)
        wait_alive(session, "s1")
        replay(session, "s1", Recording(trial, hard.observations(trial), "stgcn"), speed=10, frames=51)
        wait_until(lambda: log.has("s1", 50, "frame"), what="the 51st frame's state")
    stamps = [s.obs_timestamp for s in log.of("s1", "frame")]
    # 50 frame periods at 25 fps x 10: 0.2 s; never sooner, and not much later.
    assert 0.2 - 1e-3 <= stamps[-1] - stamps[0] < 2.0
