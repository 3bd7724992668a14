"""Shared fixtures: the real data lives beside the repository, in ../shared/data."""

from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real IKEA ASM and HA4M data; tests that need it skip when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real data not found at {SHARED_DATA} (expected shared/data beside the repository)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def nn_toy():
    """A tiny task for the neural trackers (null, a, b; steps 0 a b a 0; 5 fps) and 48 scripted trials.

    Returns ``(task, trials)``; every step lasts 6-15 frames, so a trial has 30-75 frames.
    """
    import numpy as np

    from stagetrack.task import Task
    from stagetrack.trial import make_trial

    task = Task(name="toy_nn", fps=5, actions={0: "null", 1: "a", 2: "b"}, steps=[0, 1, 2, 1, 0])
    rng = np.random.default_rng(0)
    def scripted() -> np.ndarray:
        return np.concatenate([np.full(rng.integers(6, 16), a) for a in task.step_actions])

    return task, [make_trial(task, f"toy-{i}", scripted(), fps=task.fps) for i in range(48)]


@pytest.fixture(scope="session")
def ikea(shared_data) -> Path:
    """The real IKEA ASM folder."""
    return shared_data / "ikea_asm"


@pytest.fixture(scope="session")
def trials(ikea):
    """Every real trial of the built-in IKEA ASM tasks."""
    from stagetrack.datasets.ikea_asm import read_classes, read_ground_truth
    from stagetrack.task import builtin_tasks

    return read_ground_truth(ikea / "gt_segments.json", read_classes(ikea / "classes.txt"), builtin_tasks("ikea_asm"))
