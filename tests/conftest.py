"""Shared fixtures: the real data lives beside the repository, in ../shared/data."""

from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark every test that reads the real data, through whichever fixture, so that ``-m "not realdata"`` leaves it out."""
    for item in items:
        if "shared_data" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.realdata)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real IKEA ASM and HA4M data; tests that need it skip when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real data not found at {SHARED_DATA} (expected shared/data beside the repository)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def tv_bench(shared_data, tmp_path_factory):
    """A real Lack TV Bench trial with the released ST-GCN's top-1, and durations fitted on the other trials."""
    from stagetrack.datasets import open_data
    from stagetrack.durations import fit_durations

    folder = open_data(shared_data)
    trials = folder.trials(["lack_tv_bench"])
    trial, train = trials[0], trials[1:]
    fitted_path = tmp_path_factory.mktemp("fitted") / "lack_tv_bench.json"
    fitted = fit_durations(trial.task, train)
    fitted.save(fitted_path)
    return trial, folder.recognizer("stgcn", [trial]).observations(trial), fitted, fitted_path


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


@pytest.fixture(scope="session")
def motion_trials():
    """Synthetic skeleton trials (labelled synthetic) of the ``ha4m-armskel`` layout at 15 fps, two motion classes.

    Class 1: the right hand swings left-right; class 2: it swings up-down; 1.5-3 s segments in a
    random order. Returns a function ``make(seed, n_frames=300) -> SkeletonTrial``.
    """
    import numpy as np

    from stagetrack.recognition import SkeletonTrial
    from stagetrack.skeletons import get_layout, make_skeleton

    layout = get_layout("ha4m-armskel")
    base = np.random.default_rng(42).normal(0, 60, (layout.n_joints, 3))
    base[layout.scale[0]] += [-180, 0, 0]
    base[layout.scale[1]] += [180, 0, 0]
    right_hand = [layout.index(j) for j in ("WRIST_RIGHT", "HAND_RIGHT", "HANDTIP_RIGHT", "THUMB_RIGHT")]

    def make(seed: int, n_frames: int = 300) -> SkeletonTrial:
        rng = np.random.default_rng(seed)
        labels = np.concatenate([np.full(rng.integers(22, 45), rng.integers(1, 3)) for _ in range(n_frames // 20)])[:n_frames]
        phase = 2 * np.pi * 1.2 * np.arange(n_frames) / 15
        swing = 150 * np.sin(phase)
        positions = base + rng.normal(0, 5, (n_frames, layout.n_joints, 3))
        positions[:, right_hand, 0] += np.where(labels == 1, swing, 0)[:, None]
        positions[:, right_hand, 1] += np.where(labels == 2, swing, 0)[:, None]
        skeleton = make_skeleton(positions + [0, 0, 2000], None, layout, f"synthetic-motion-{seed}")
        return SkeletonTrial(f"synthetic-motion-{seed}", skeleton, 15.0, labels)

    return make


@pytest.fixture
def one_torch_thread():
    """Run torch on one thread: pytest-xdist already runs a worker per core, and spare threads only spin."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
