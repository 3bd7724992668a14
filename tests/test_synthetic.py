"""Synthetic trials: seeded, labelled by the same alignment as real trials, calibrated profiles."""

import numpy as np
import pytest

from stagetrack.datasets import load_dataset
from stagetrack.datasets.synthetic import (
    DeviationRates,
    SyntheticProfile,
    builtin_profiles,
    calibrate,
    synthetic_dataset,
    synthetic_trials,
)
from stagetrack.durations import fit_durations
from stagetrack.errors import DataError
from stagetrack.steps import align
from stagetrack.task import builtin_task_names, load_task


def test_builtin_profiles_cover_every_builtin_task_and_were_calibrated():
    profiles = builtin_profiles()
    assert sorted(profiles) == builtin_task_names()
    assert all(p.calibrated_on >= 3 for p in profiles.values())


def test_trials_are_seeded_and_follow_the_profile_durations():
    profile = builtin_profiles()["lack_side_table"]
    a, b = synthetic_trials(profile, 30, seed=3), synthetic_trials(profile, 30, seed=3)
    assert all(np.array_equal(x.actions, y.actions) for x, y in zip(a, b))
    assert not np.array_equal(a[0].actions, synthetic_trials(profile, 30, seed=4)[0].actions)
    fitted = fit_durations(a[0].task, a)
    total = sum(profile.mean_s)
    assert sum(fitted.mean_s) == pytest.approx(total, rel=0.15)


def test_without_deviations_every_trial_follows_the_script():
    base = builtin_profiles()["lack_coffee_table"]
    clean = base.model_copy(update={"rates": DeviationRates(skip=0, extra=0, swap=0, pause=0.5)})
    trials = synthetic_trials(clean, 20, seed=0)
    assert all(align(t.task, t.actions).follows_script for t in trials)
    assert all(np.all(np.diff(t.steps) >= 0) for t in trials)


@pytest.mark.parametrize("skip, extra", [(0.2, 0.0), (0.0, 0.3)])
def test_deviation_rates_show_up_in_the_alignment(skip, extra):
    # One kind at a time: together, an extra run can explain a skipped neighbour equally well.
    base = builtin_profiles()["lack_side_table"]
    rates = DeviationRates(skip=skip, extra=extra, swap=0, pause=0.5)
    trials = synthetic_trials(base.model_copy(update={"rates": rates}), 40, seed=0)
    n_core = (trials[0].task.n_steps - 2) * len(trials)
    extras = sum(len(align(t.task, t.actions).extra_runs) for t in trials) / n_core
    skips = sum(len(align(t.task, t.actions).skipped) for t in trials) / n_core
    assert skips == pytest.approx(skip, abs=0.07) and extras == pytest.approx(extra, abs=0.07)


def test_default_dataset_has_every_task_labelled_synthetic():
    trials = synthetic_dataset(n_trials=5)
    assert sorted({t.task.name for t in trials}) == [f"synthetic_{name}" for name in builtin_task_names()]
    assert len(trials) == 5 * len(builtin_task_names())
    side = next(t for t in trials if t.task.name == "synthetic_lack_side_table")
    assert side.task.title == "Lack Side Table (synthetic)" and side.task.dataset == "synthetic-ikea_asm"
    assert side.name.startswith("synthetic/lack_side_table/")
    # The renamed task keeps the built-in one's vocabulary and steps.
    assert side.task.steps == load_task("lack_side_table").steps and side.task.action_index(21) == 2


def test_tasks_are_chosen_by_built_in_name_with_or_without_the_prefix():
    by_name = synthetic_dataset(3, tasks=["lack_tv_bench"])
    prefixed = synthetic_dataset(3, tasks=["synthetic_lack_tv_bench"])
    assert [t.name for t in by_name] == [t.name for t in prefixed]
    with pytest.raises(DataError, match="no synthetic profile for task.*kallax"):
        synthetic_dataset(3, tasks=["kallax"])


@pytest.mark.realdata
def test_calibration_on_real_trials_measures_rates(shared_data):
    trials = [t for t in load_dataset(shared_data / "ikea_asm") if t.task.name == "lack_side_table"]
    profile = calibrate(trials[0].task, trials)
    assert isinstance(profile, SyntheticProfile) and profile.calibrated_on == 15
    # Measured on the shared data: 7 of 15 trials deviate by extra runs or skipped steps.
    assert profile.rates.extra > 0 and profile.rates.skip > 0 and 0 < profile.rates.pause < 1
