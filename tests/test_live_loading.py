"""Where a served tracker comes from: fitted durations, a saved model (any class with ``load``), a start-up fit."""

import numpy as np
import pytest

from stagetrack.datasets import open_data
from stagetrack.durations import fit_durations
from stagetrack.errors import DataError
from stagetrack.live.config import TrackerSpec
from stagetrack.live.loading import build_tracker, build_trackers
from stagetrack.observations import simulated_input
from stagetrack.trackers import make_tracker


@pytest.mark.nn
def test_a_saved_network_is_loaded_through_its_class_load(nn_toy, tmp_path):
    pytest.importorskip("torch")
    task, trials = nn_toy
    fitted = fit_durations(task, trials[:40])
    fitted.save(tmp_path / "fitted.json")
    trained = make_tracker("task-lstm", fitted, hidden=8, fc=8, epochs=1, window_s=4.0).fit(trials[:8])
    path = trained.save(tmp_path / "toy.pt")
    served = build_tracker(TrackerSpec(method="task-lstm", model=path, fitted=tmp_path / "fitted.json"))
    observations = simulated_input(trials[45], 0.1, 0)
    assert np.array_equal(served.predict(observations), trained.predict(observations))


@pytest.mark.realdata
def test_a_start_up_fit_leaves_out_the_excluded_trials(shared_data):
    trials = open_data(shared_data).trials()
    side = [t for t in trials if t.task.name == "lack_side_table"]
    spec = TrackerSpec(method="baseline-prob", task="lack_side_table", train_data=shared_data, exclude=(side[0].name,))
    served = build_trackers({"a": spec, "b": spec})
    expected = make_tracker("baseline-prob", fit_durations(side[0].task, side[1:]))
    assert served["a"].fitted.mean_s == expected.fitted.mean_s and served["a"] is not served["b"]
    assert side[0].name not in served["a"].fitted.trained_on


@pytest.fixture
def saved_hsmm(tmp_path):
    """An hsmm fitted on synthetic Lack Side Table trials, saved with its fitted durations."""
    from stagetrack.datasets.synthetic import builtin_profiles, synthetic_trials

    trials = synthetic_trials(builtin_profiles()["lack_side_table"], 4)
    fitted = fit_durations(trials[0].task, trials)
    fitted.save(tmp_path / "fitted.json")
    make_tracker("hsmm", fitted).fit(trials).save(tmp_path / "hsmm.json")
    return tmp_path


def test_a_saved_hsmm_is_served_and_refuses_what_would_change_its_fit(saved_hsmm):
    spec = {"method": "hsmm", "model": saved_hsmm / "hsmm.json", "fitted": saved_hsmm / "fitted.json"}
    assert build_tracker(TrackerSpec(**spec)).update(0) == 0
    with pytest.raises(DataError, match=r"hsmm.json: \['short_step_bias'\] cannot be changed on loading a saved hsmm: "
                                         r"they are its fit's \(loading can change: none\)"):
        build_tracker(TrackerSpec(**spec, params={"short_step_bias": 0}))


def test_a_lagged_hsmm_is_not_served(saved_hsmm):
    spec = TrackerSpec(method="hsmm", fitted=saved_hsmm / "fitted.json", params={"lag_s": 1.0})
    with pytest.raises(DataError, match="'hsmm' is an offline decoder .* or looks ahead"):
        build_tracker(spec)
