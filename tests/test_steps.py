"""Step ground truth: the alignment of action runs to the step sequence, and frame labels."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stagetrack.steps import action_runs, align, label_steps
from stagetrack.task import Task, load_task

GEAR = load_task("ha4m_gear_train")
SIDE = load_task("lack_side_table")
TOY = Task(name="toy", actions={0: "null", 1: "a", 2: "b"}, steps=[0, 1, 2, 1, 0])


def frames(*runs: tuple[int, int]) -> np.ndarray:
    """Per-frame action indices from (action index, length) pairs."""
    return np.concatenate([np.full(n, a) for a, n in runs])


def test_runs_are_maximal_and_skip_null():
    runs = action_runs(frames((0, 2), (1, 3), (1, 1), (0, 2), (2, 2)))
    assert [(r.action, r.start, r.end) for r in runs] == [(1, 2, 6), (2, 8, 10)]


def test_script_followed_exactly_gives_each_run_its_step_and_gaps_to_the_earlier_step():
    actions = frames((0, 3), (1, 4), (0, 2), (2, 5), (1, 3), (0, 4))
    labels = label_steps(TOY, actions)
    assert align(TOY, actions).follows_script
    assert labels.tolist() == [0] * 3 + [1] * 6 + [2] * 5 + [3] * 3 + [4] * 4


def test_one_run_over_consecutive_equal_steps_is_split_equally():
    # HA4M labels 2,2,2 as one run: steps 2, 3 and 4 share it in equal parts.
    gear_ids = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]
    actions = frames((0, 5), (1, 6), (2, 9), *[(GEAR.action_ids.index(a), 6) for a in gear_ids[3:]], (0, 5))
    labels = label_steps(GEAR, actions)
    assert align(GEAR, actions).follows_script
    assert labels[11:20].tolist() == [2, 2, 2, 3, 3, 3, 4, 4, 4]


def test_extra_run_stays_in_the_current_step():
    a, b = 1, 2
    actions = frames((0, 2), (a, 3), (0, 1), (a, 2), (b, 3), (a, 2), (0, 2))
    alignment = align(TOY, actions)
    assert len(alignment.extra_runs) == 1 and not alignment.skipped
    assert label_steps(TOY, actions).tolist() == [0, 0] + [1] * 6 + [2] * 3 + [3] * 2 + [4, 4]


def test_a_missing_step_is_reported_as_skipped():
    side = {name: i for i, name in enumerate(SIDE.action_names)}
    pick, spin, flip = side["pick up leg"], side["spin leg"], side["flip table"]
    # Three legs instead of four: one pick-up/spin pair is skipped.
    actions = frames((0, 2), (pick, 2), (spin, 2), (pick, 2), (spin, 2), (pick, 2), (spin, 2), (flip, 2), (0, 2))
    alignment = align(SIDE, actions)
    assert len(alignment.skipped) == 2 and not alignment.extra_runs
    assert label_steps(SIDE, actions)[-1] == SIDE.n_steps - 1


def test_no_action_at_all_stays_in_the_first_step():
    assert label_steps(TOY, np.zeros(7, dtype=int)).tolist() == [0] * 7


@st.composite
def natural_trials(draw):
    """Random action sequences: the script with random durations, gaps, skips and extra runs."""
    task = draw(st.sampled_from([GEAR, SIDE, TOY]))
    actions = [0] * draw(st.integers(0, 5))
    for step in range(1, task.n_steps - 1):
        if draw(st.floats(0, 1)) < 0.15:
            continue
        actions += [int(task.step_actions[step])] * draw(st.integers(1, 6))
        actions += [0] * draw(st.integers(0, 3))
        if draw(st.floats(0, 1)) < 0.15:
            actions += [draw(st.integers(1, task.n_actions - 1))] * draw(st.integers(1, 4))
    actions += [0] * draw(st.integers(0, 5))
    return task, np.array(actions or [0], dtype=np.int64)


@settings(max_examples=200, deadline=None)
@given(natural_trials())
def test_labels_are_monotone_and_within_the_task(case):
    task, actions = case
    labels = label_steps(task, actions)
    assert len(labels) == len(actions)
    assert np.all(np.diff(labels) >= 0)
    assert labels.min() >= 0 and labels.max() < task.n_steps


@settings(max_examples=200, deadline=None)
@given(natural_trials())
def test_matched_runs_carry_their_steps_and_the_ends_are_null_steps(case):
    task, actions = case
    labels = label_steps(task, actions)
    alignment = align(task, actions)
    for run, steps in zip(alignment.runs, alignment.matched):
        if steps:
            assert set(labels[run.start : run.end].tolist()) == set(steps)
            assert all(task.step_actions[s] == run.action for s in steps)
    if alignment.runs:
        assert np.all(labels[: alignment.runs[0].start] == 0)
        assert np.all(labels[alignment.runs[-1].end :] == task.n_steps - 1)


@settings(max_examples=100, deadline=None)
@given(natural_trials())
def test_alignment_accounts_for_every_core_step_once(case):
    task, actions = case
    alignment = align(task, actions)
    matched = [s for steps in alignment.matched for s in steps]
    assert sorted(matched + list(alignment.skipped)) == list(range(1, task.n_steps - 1))
    assert matched == sorted(matched)
