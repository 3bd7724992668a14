"""The skeletons of a data folder's trials, read in a layout, and the class labels a recognizer learns.

Where a layout's files are, relative to a trial's ground truth: HA4M's feature release keeps
``UpSkel/<trial>.npy`` and ``ArmSkel/<trial>.npy`` beside ``GroundTruth/``; the raw release keeps
one Azure Kinect file per frame in ``<trial>/Skeletons/``; IKEA ASM keeps OpenPose's keypoint files
in ``<Furniture>/<scan>/dev3/predictions/pose2d/openpose/`` below the dataset root (the pose root,
by default the folder holding ``gt_segments.json``). Labels are the dataset's class ids (HA4M's
label ids 0..12; for IKEA ASM the task's classes, every other class read as null, as the trials
hold them).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stagetrack.datasets.ha4m import read_arm_skeleton, read_raw_body, read_upper_skeleton
from stagetrack.datasets.openpose import read_openpose_folder
from stagetrack.errors import DataError
from stagetrack.skeletons import Layout, Skeleton, make_skeleton
from stagetrack.trial import Trial

#: The dataset whose files each layout reads.
LAYOUT_DATASETS = {
    "ha4m-upskel": "ha4m",
    "ha4m-armskel": "ha4m",
    "azure-kinect": "ha4m",
    "openpose-coco18": "ikea_asm",
    "openpose-body25": "ikea_asm",
}

#: Where IKEA ASM keeps a scan's OpenPose files, below the pose root; ``{trial}`` is ``<Furniture>/<scan>``.
IKEA_POSE_DIR = "{trial}/dev3/predictions/pose2d/openpose"


@dataclass(frozen=True, eq=False)
class SkeletonTrial:
    """One recording for the recognizer: its skeleton, frame rate and (if known) per-frame class ids."""

    name: str
    skeleton: Skeleton
    fps: float
    labels: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return self.skeleton.n_frames


def trial_labels(trial: Trial) -> np.ndarray:
    """The trial's per-frame actions as dataset class ids."""
    return np.asarray(trial.task.action_ids)[trial.actions]


def skeleton_trials(
    trials: Sequence[Trial], layout: Layout, pose_root: Path | None = None, pose_dir: str = IKEA_POSE_DIR
) -> list[SkeletonTrial]:
    """The trials' skeletons in ``layout``, labelled with their dataset class ids.

    ``pose_root`` (OpenPose layouts only) is the folder below which ``pose_dir`` names each
    trial's keypoint folder.
    """
    skeletons = [_checked_length(read_trial_skeleton(t, layout, pose_root, pose_dir), t) for t in trials]
    return [SkeletonTrial(t.name, s, t.fps, trial_labels(t)) for t, s in zip(trials, skeletons)]


def read_trial_skeleton(
    trial: Trial, layout: Layout, pose_root: Path | None = None, pose_dir: str = IKEA_POSE_DIR
) -> Skeleton:
    """The skeleton of one trial in ``layout``, from the files its dataset keeps beside the ground truth."""
    if layout.name.startswith("openpose"):
        if pose_root is None:
            where = trial.source or trial.name
            raise DataError(f"{where}: layout {layout.name!r} needs the folder of the OpenPose files (--pose-root)")
        return read_openpose_folder(Path(pose_root) / pose_dir.format(trial=trial.name), layout)
    if layout.name not in _HA4M_READERS:
        raise DataError(f"{trial.name}: no reader of layout {layout.name!r} for this dataset")
    return _HA4M_READERS[layout.name](Path(trial.source), trial.name, layout)


def _feature_array(folder: str, read: Callable[[Path], np.ndarray]) -> Callable[[Path, str, Layout], Skeleton]:
    def reader(ground_truth: Path, name: str, layout: Layout) -> Skeleton:
        path = ground_truth.parent.parent / folder / f"{name}.npy"
        if not path.is_file():
            raise DataError(
                f"{path}: no {folder} skeleton for trial {name!r} (layout {layout.name!r}; the raw release needs azure-kinect)"
            )
        return make_skeleton(read(path), None, layout, str(path))

    return reader


def _raw_frames(ground_truth: Path, name: str, layout: Layout) -> Skeleton:
    folder = ground_truth.parent / "Skeletons"
    positions, confidence = read_raw_body(folder)
    # Joints of confidence 0 (frames without a body among them, NaN from the reader) are masked
    # anyway; a NaN anywhere else is bad data, which make_skeleton reports.
    positions = np.where((confidence == 0)[..., None], np.nan_to_num(positions), positions)
    return make_skeleton(positions, confidence, layout, str(folder))


_HA4M_READERS = {
    "ha4m-upskel": _feature_array("UpSkel", read_upper_skeleton),
    "ha4m-armskel": _feature_array("ArmSkel", read_arm_skeleton),
    "azure-kinect": _raw_frames,
}


def _checked_length(skeleton: Skeleton, trial: Trial) -> Skeleton:
    if skeleton.n_frames != trial.n_frames:
        raise DataError(
            f"{skeleton.source}: {skeleton.n_frames} skeleton frames, but the ground truth of {trial.name!r} "
            f"({trial.source or 'trial'}) has {trial.n_frames}"
        )
    return skeleton
