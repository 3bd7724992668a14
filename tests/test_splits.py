"""Splits per task: seeded 70:10:20 by trial, or the dataset's own."""

import numpy as np
import pytest

from stagetrack.errors import DataError
from stagetrack.splits import file_split, random_split, split_tasks
from stagetrack.task import load_task
from stagetrack.trial import make_trial

TASK = load_task("lack_side_table")


def trials(n, subsets=None):
    subsets = subsets or [None] * n
    return [make_trial(TASK, f"t{i}", np.zeros(5, int), 25, subset=s) for i, s in enumerate(subsets)]


@pytest.mark.parametrize("n, sizes", [(15, (10, 2, 3)), (14, (10, 1, 3)), (3, (2, 0, 1)), (2, (1, 0, 1))])
def test_random_split_sizes_and_disjointness(n, sizes):
    split = random_split(trials(n), seed=0)
    assert (len(split.train), len(split.validation), len(split.test)) == sizes
    names = [t.name for t in split.train + split.validation + split.test]
    assert sorted(names) == sorted(t.name for t in trials(n))


def test_random_split_is_seeded():
    a, b, c = (random_split(trials(15), s).test for s in (0, 0, 1))
    assert [t.name for t in a] == [t.name for t in b] != [t.name for t in c]


def test_file_split_uses_the_subsets_and_says_when_one_is_missing():
    split = file_split(trials(4, ["training", "training", "validation", "testing"]))
    assert (len(split.train), len(split.validation), len(split.test)) == (2, 1, 1)
    with pytest.raises(DataError, match="no train trials.*testing.*--split random"):
        file_split(trials(3, ["testing"] * 3))


def test_split_tasks_groups_by_task():
    splits = split_tasks(trials(10), "random", 0)
    assert list(splits) == ["lack_side_table"]


def test_split_tasks_names_an_unknown_kind():
    with pytest.raises(DataError, match="split kind 'bogus': expected one of random, file"):
        split_tasks(trials(10), "bogus", 0)
