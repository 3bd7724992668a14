"""A station without transport: frame order, counters, trial resets, snapshots, staleness, message validation."""

import json
import time

import pytest

from stagetrack.datasets.synthetic import builtin_profiles, synthetic_trials
from stagetrack.durations import fit_durations
from stagetrack.errors import DataError
from stagetrack.live.config import load_serve_config
from stagetrack.live.schema import ObsMessage, parse_obs, parse_state
from stagetrack.live.station import LateFrame, Station
from stagetrack.observations import simulated_input
from stagetrack.trackers import make_tracker


@pytest.fixture(scope="module")
def side_table():
    trials = synthetic_trials(builtin_profiles()["lack_side_table"], 6, seed=3)
    return trials[0], fit_durations(trials[0].task, trials[1:])


def obs(frame, action=None, probs=None, trial="t"):
    return ObsMessage(timestamp=time.time(), frame=frame, action=action, probs=probs, trial=trial)


def test_parse_rejects_bad_messages_with_one_line_naming_the_field():
    assert parse_obs(b'{"timestamp": 1.5, "frame": 3, "action": 7}', "k").action == 7
    for payload, field in [
        (b"not json", "Invalid JSON"),
        (b'{"timestamp": 1, "frame": -1, "action": 1}', "frame"),
        (b'{"timestamp": 1, "frame": 1}', "exactly one of"),
        (b'{"timestamp": 1, "frame": 1, "action": 1, "probs": [1]}', "exactly one of"),
        (b'{"timestamp": 1, "frame": 1, "action": 1, "colour": 2}', "colour"),
        (b'{"timestamp": 1, "frame": 1, "probs": [0.5, NaN]}', "probs"),
        (b'{"timestamp": 1, "frame": 1, "probs": [-1, 2, 0, 0]}', "'probs' must be non-negative with a positive sum"),
        (b'{"timestamp": 1, "frame": 1, "probs": [0, 0, 0, 0]}', "'probs' must be non-negative with a positive sum"),
        (b'{"timestamp": 1, "frame": 1, "action": true}', "action: Input should be a valid integer"),
        (b'{"timestamp": 1, "frame": 1, "action": "21"}', "action: Input should be a valid integer"),
        (b'{"timestamp": 1, "frame": "2", "action": 1}', "frame: Input should be a valid integer"),
        (b'{"timestamp": NaN, "frame": 1, "action": 1}', "timestamp: Input should be a finite number"),
    ]:
        with pytest.raises(DataError, match=field) as caught:
            parse_obs(payload, "stagetrack/s1/obs")
        assert "stagetrack/s1/obs" in str(caught.value) and "\n" not in str(caught.value)
    with pytest.raises(DataError, match="seq"):
        parse_state(b'{"station": "s1"}', "k")


def test_station_follows_the_tracker_and_drops_late_frames(side_table):
    trial, fitted = side_table
    observations = simulated_input(trial, 0.1, 0)
    expected = make_tracker("hmm", fitted).predict(observations)
    station = Station("s1", make_tracker("hmm", fitted), publish_every_frame=True)
    task = trial.task
    steps = []
    for frame, action in enumerate(observations):
        state = station.observe(obs(frame, action=task.action_ids[action]))
        steps.append(state.step)
        assert state.frame == frame and state.seq == frame + 1 and state.confidence is not None
    assert steps == expected.tolist()
    last = len(observations) - 1
    for frame, kind in ((last, "duplicate"), (last - 5, "out_of_order")):
        with pytest.raises(LateFrame, match=f"frame {frame} is not after the latest, frame {last}; dropped") as late:
            station.observe(obs(frame, action=0))
        assert late.value.kind == kind
    assert station.observe(obs(last + 3, action=0)).frame == last + 3
    assert station.counts["duplicate"] == 1 and station.counts["out_of_order"] == 1
    assert station.counts["missed_frames"] == 2 and station.counts["processed"] == len(observations) + 1


def test_wrong_vector_length_is_an_error_that_leaves_the_state_alone(side_table):
    trial, fitted = side_table
    station = Station("s1", make_tracker("hmm", fitted))
    station.observe(obs(0, probs=[1.0] + [0.0] * (trial.task.n_actions - 1)))
    before = station.tracker.get_state()
    with pytest.raises(DataError, match=f"expected {trial.task.n_actions}"):
        station.observe(obs(1, probs=[0.5, 0.5]))
    assert station.counts["invalid"] == 1 and station.tracker.get_state() == before and station.frame == 0
    # Nor does it begin the new trial it names.
    with pytest.raises(DataError, match=f"expected {trial.task.n_actions}"):
        station.observe(obs(0, probs=[0.5, 0.5], trial="next"))
    assert station.trial == "t" and station.tracker.get_state() == before and station.frame == 0


def test_a_frame_number_a_day_ahead_is_invalid_and_later_frames_still_count(side_table):
    trial, fitted = side_table
    station = Station("s1", make_tracker("baseline", fitted))
    station.observe(obs(0, action=0))
    with pytest.raises(DataError, match="frame 1000000000000 is more than a day of frames after frame 0"):
        station.observe(obs(10**12, action=0))
    station.observe(obs(1, action=0))
    assert station.frame == 1 and station.counts["invalid"] == 1 and station.counts["out_of_order"] == 0


def test_publishes_on_change_only_and_a_new_trial_resets(side_table):
    trial, fitted = side_table
    station = Station("s1", make_tracker("baseline", fitted))
    ids = trial.task.action_ids
    published = [station.observe(obs(f, action=ids[a])) for f, a in enumerate(trial.ideal_actions)]
    changes = [p for p in published if p is not None]
    assert changes[0].frame == 0 and all(b.step != a.step for a, b in zip(changes, changes[1:]))
    assert station.tracker.step_ > 0
    restarted = station.observe(obs(0, action=0, trial="next"))
    assert restarted.trial == "next" and restarted.step == 0 and restarted.frames == 1


def test_class_ids_outside_the_task_count_as_null(side_table):
    trial, fitted = side_table
    station = Station("s1", make_tracker("baseline", fitted), publish_every_frame=True)
    assert station.observe(obs(0, action=999)).action == 0
    assert station.counts["outside_task"] == 1 and station.counts["processed"] == 1
    with pytest.raises(LateFrame):
        station.observe(obs(0, action=999))  # dropped, so not counted as taken
    assert station.counts["outside_task"] == 1


def test_snapshot_resumes_at_the_same_step_and_continues_as_one_run(side_table):
    trial, fitted = side_table
    observations = simulated_input(trial, 0.2, 1)
    ids = trial.task.action_ids
    for method in ("baseline", "baseline-prob", "hmm"):
        expected = make_tracker(method, fitted).predict(observations)
        first = Station("s1", make_tracker(method, fitted))
        half = len(observations) // 2
        for f in range(half):
            first.observe(obs(f, action=ids[observations[f]]))
        snapshot = json.loads(json.dumps(first.snapshot()))
        second = Station("s1", make_tracker(method, fitted), publish_every_frame=True)
        second.restore(snapshot, "snap.json")
        assert second.tracker.step_ == expected[half - 1] and second.frame == half - 1
        rest = [second.observe(obs(f, action=ids[observations[f]])).step for f in range(half, len(observations))]
        assert rest == expected[half:].tolist()
        with pytest.raises(DataError, match="snap.json: snapshot field 'tracker'"):
            Station("s1", make_tracker("baseline" if method != "baseline" else "hmm", fitted)).restore(snapshot, "snap.json")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"seq": "x"}, r"snap.json: snapshot seq: Input should be a valid integer"),
        ({"frame": "abc"}, r"snap.json: snapshot frame: Input should be a valid integer"),
        ({"frames": -1}, r"snap.json: snapshot frames: Input should be greater than or equal to 0"),
        ({"action": 99}, r"snap.json: snapshot field 'action' is 99, expected 0..3"),
        ({"tracker_state": {"step_": 500}}, r"baseline: state's step_ is 500, expected an int 0..10"),
    ],
)
def test_a_damaged_snapshot_is_one_line_naming_the_field_and_restores_nothing(side_table, change, message):
    trial, fitted = side_table
    first = Station("s1", make_tracker("baseline", fitted))
    for f in range(20):
        first.observe(obs(f, action=0))
    snapshot = json.loads(json.dumps(first.snapshot()))
    if "tracker_state" in change:
        change = {"tracker_state": snapshot["tracker_state"] | change["tracker_state"]}
    fresh = Station("s1", make_tracker("baseline", fitted))
    with pytest.raises(DataError, match=message):
        fresh.restore(snapshot | change, "snap.json")
    assert fresh.seq == 0 and fresh.frame is None and fresh.tracker.step_ == 0


def test_a_silent_station_is_reported_stale_once_then_fresh_again(side_table):
    trial, fitted = side_table
    station = Station("s1", make_tracker("baseline", fitted))
    station.observe(obs(0, action=0))
    assert station.check_stale(after_s=10.0) is None
    stale = station.check_stale(after_s=0.0)
    assert stale.stale and stale.reason == "stale" and station.check_stale(after_s=0.0) is None
    fresh = station.observe(obs(1, action=0))
    assert fresh is not None and not fresh.stale


def test_a_station_waits_until_its_first_input_even_when_resumed_not(side_table):
    trial, fitted = side_table
    station = Station("s1", make_tracker("baseline", fitted))
    assert station.waiting()
    station.observe(obs(0, action=0))
    assert not station.waiting()
    resumed = Station("s1", make_tracker("baseline", fitted))
    resumed.restore(json.loads(json.dumps(station.snapshot())), "snap.json")
    assert not resumed.waiting()


def test_a_station_of_another_task_inherits_neither_fitted_nor_model(tmp_path, side_table):
    from stagetrack.task import load_task

    trials = synthetic_trials(builtin_profiles()["lack_tv_bench"], 4, seed=1)
    fit_durations(load_task("lack_tv_bench"), trials).save(tmp_path / "tv.json")
    plant = tmp_path / "plant.yaml"
    plant.write_text(
        f"tracker: {{method: baseline-prob, fitted: {tmp_path / 'tv.json'}, model: tv.pt}}\n"
        "stations:\n"
        "  - {name: same}\n"
        "  - {name: named_same, tracker: {task: lack_tv_bench, method: hmm}}\n"
        "  - {name: other, tracker: {task: lack_side_table, method: hmm, train_data: data}}\n"
        "  - {name: own_file, tracker: {task: lack_side_table, fitted: side.json}}\n"
        "  - {name: nothing, tracker: {task: lack_side_table}}\n"
    )
    config = load_serve_config(plant)
    spec = {s.name: s for s in config.stations}
    for name in ("same", "named_same"):
        assert config.tracker_spec(spec[name]).fitted == tmp_path / "tv.json"
        assert str(config.tracker_spec(spec[name]).model) == "tv.pt"
    other = config.tracker_spec(spec["other"])
    assert (other.task, other.fitted, other.model, other.method) == ("lack_side_table", None, None, "hmm")
    assert str(config.tracker_spec(spec["own_file"]).fitted) == "side.json"
    with pytest.raises(DataError, match="station nothing: invalid tracker: .*give 'fitted'.*"
                       r"\(the default tracker's fitted and model are of task 'lack_tv_bench': not inherited\)"):
        config.tracker_spec(spec["nothing"])
    named = load_serve_config(None, tracker={"task": "lack_tv_bench", "train_data": "data", "fitted": "tv.json"},
                              stations=[{"name": "s", "tracker": {"task": "lack_side_table"}}])
    kept = named.tracker_spec(named.stations[0])
    assert (kept.task, kept.fitted, str(kept.train_data)) == ("lack_side_table", None, "data")
    unknown = load_serve_config(None, tracker={"fitted": str(tmp_path / "tv.json")},
                                stations=[{"name": "s", "tracker": {"task": "nope"}}])
    with pytest.raises(DataError, match="station s: unknown task 'nope'"):
        unknown.tracker_spec(unknown.stations[0])


def test_serve_config_from_yaml_and_flags(tmp_path):
    path = tmp_path / "plant.yaml"
    path.write_text("tracker: {method: hmm, task: lack_side_table, train_data: data}\n"
                    "stations: [{name: a1}, {name: b1, tracker: {method: baseline}}]\n")
    config = load_serve_config(path, tracker={"method": "baseline-prob", "fitted": None}, rate_hz=5)
    specs = {s.name: config.tracker_spec(s) for s in config.stations}
    assert specs["a1"].method == "baseline-prob" and specs["b1"].method == "baseline" and config.rate_hz == 5
    with pytest.raises(DataError, match="stations.0.name"):
        load_serve_config(None, stations=[{"name": "bad-name"}])
    untracked = load_serve_config(None, stations=[{"name": "a1"}])
    with pytest.raises(DataError, match="station a1: invalid tracker.*'fitted'"):
        untracked.tracker_spec(untracked.stations[0])
