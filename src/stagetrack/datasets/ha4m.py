"""HA4M readers: per-frame ground truth, split bundles and skeletons, in both released layouts.

The feature release (``HA4Mfeatures``) has ``GroundTruth/IDU###V###.txt`` (one label id per line,
30 fps) beside ``UpSkel/`` and ``ArmSkel/`` skeleton arrays; the full release has one folder per
trial with a raw ``Labels.txt`` and one Azure Kinect skeleton file per frame under ``Skeletons/``.
Label ids are HA4M's: 0 = idle/null, 1-12 = the actions of the epicyclic gear train.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from stagetrack.datasets._io import frame_order, load_array, read_text
from stagetrack.errors import DataError
from stagetrack.task import Task
from stagetrack.trial import Trial, make_trial

MAX_LABEL_ID = 12
UPPER_JOINTS = 23
ARM_JOINTS = 14
RAW_JOINTS = 32
RAW_COLUMNS = "BodyID JointID Confidence X Y Z Qw Qx Qy Qz X2DColor Y2DColor X2DDepth Y2DDepth"
_CONFIDENCE = 2
_XYZ = slice(3, 6)
# Ground truth of the feature release and of the raw release.
_PATTERNS = ("**/GroundTruth/*.txt", "**/IDU*/Labels.txt")


def read_ground_truth_file(
    path: Path, task: Task, subset: str | None = None, skeleton: np.ndarray | None = None
) -> Trial:
    """A trial from a feature-release ``GroundTruth/IDU###V###.txt``: one label id per line and frame."""
    path = Path(path)
    labels = _read_int_table(path, 1, "one HA4M label id per line")[:, 0]
    return _trial(path, path.stem, labels, task, subset, skeleton)


def read_labels_txt(
    path: Path, task: Task, subset: str | None = None, skeleton: np.ndarray | None = None
) -> Trial:
    """A trial from a full-release ``IDU###V###/Labels.txt`` of ``frame step sub_label`` rows.

    Assumption (the format is documented by third parties only): the ``step`` column holds the
    HA4M action label id of the frame and ``sub_label`` is ignored. Frames may be numbered from 0
    or from 1 but must follow each other one by one.
    """
    path = Path(path)
    table = _read_int_table(path, 3, "'frame step sub_label' (three integers)")
    frames = table[:, 0]
    if frames[0] not in (0, 1):
        raise DataError(f"{path}: line 1: first frame is {frames[0]}, expected 0 or 1")
    jumps = np.flatnonzero(np.diff(frames) != 1)
    if jumps.size:
        row = jumps[0] + 1
        raise DataError(
            f"{path}: line {row + 1}: frame {frames[row]} follows frame {frames[row - 1]}, expected consecutive frames"
        )
    return _trial(path, path.parent.name, table[:, 1], task, subset, skeleton)


def read_bundle(path: Path) -> list[str]:
    """Trial names listed in a split bundle (one ``IDU###V###.txt`` per line), without ``.txt``."""
    lines = read_text(path, "HA4M split bundle").splitlines()
    return [line.strip().removesuffix(".txt") for line in lines if line.strip()]


def read_upper_skeleton(path: Path) -> np.ndarray:
    """(frames, 23, 3) upper-body joints in mm from an ``UpSkel`` array of shape (69, frames)."""
    return _read_coordinate_blocks(path, UPPER_JOINTS, "UpSkel")


def read_arm_skeleton(path: Path) -> np.ndarray:
    """(frames, 14, 3) arm joints in mm from an ``ArmSkel`` array of shape (42, frames)."""
    return _read_coordinate_blocks(path, ARM_JOINTS, "ArmSkel")


def read_raw_skeletons(folder: Path) -> np.ndarray:
    """(frames, 32, 3) joint positions of the first body, from one Azure Kinect file per frame.

    Files are ordered by the last number in their name. Each holds tab-separated rows with the
    columns ``BodyID JointID Confidence X Y Z ...`` (a header row is allowed); the first body is
    the one of the first row. A frame without any body is all NaN.
    """
    return read_raw_body(folder)[0]


def read_raw_body(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``(frames, 32, 3)`` and confidence levels ``(frames, 32)`` of the first body, per frame file.

    As :func:`read_raw_skeletons`; the ``Confidence`` column holds Azure Kinect's levels (0 none,
    1 low, 2 medium, 3 high). A frame without any body has NaN positions and confidence 0.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: no such folder of Azure Kinect skeleton files")
    files = sorted((p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")), key=frame_order)
    if not files:
        raise DataError(f"{folder}: no skeleton files (expected one tab-separated file per frame)")
    frames = np.stack([_read_skeleton_frame(path) for path in files])
    return frames[..., :3], np.nan_to_num(frames[..., 3])


def read_ha4m(folder: Path, task: Task, split: str | None = "split1", with_skeleton: bool = True) -> list[Trial]:
    """All trials below ``folder``, from the feature release, the raw release or both.

    A trial found in both layouts is read from the feature release. ``subset`` comes from the
    folder's ``train.<split>.bundle`` / ``test.<split>.bundle`` ("training" / "testing"), None for
    trials in neither or when the folder has no bundles.
    """
    folder = Path(folder)
    subsets = _read_subsets(folder, split)
    trials: dict[str, Trial] = {}
    for source in _trial_sources(folder):
        if source.name in trials:
            continue
        has_skeleton = with_skeleton and source.skeleton_path.exists()
        skeleton = source.read_skeleton(source.skeleton_path) if has_skeleton else None
        trials[source.name] = source.read_labels(source.path, task, subsets.get(source.name), skeleton)
    if not trials:
        raise DataError(f"{folder}: no HA4M trials (looked for **/GroundTruth/*.txt and **/IDU*/Labels.txt)")
    return [trials[name] for name in sorted(trials)]


def holds_ha4m(folder: Path) -> bool:
    """True when HA4M ground truth of either layout lies somewhere below ``folder``."""
    return any(next(Path(folder).glob(pattern), None) for pattern in _PATTERNS)


class _TrialSource(NamedTuple):
    name: str
    path: Path
    read_labels: Callable[..., Trial]
    skeleton_path: Path
    read_skeleton: Callable[[Path], np.ndarray]



def _trial_sources(folder: Path) -> list[_TrialSource]:
    """Feature-release trials first, so that they win over raw copies of the same trial."""
    features, raw = (sorted(folder.glob(pattern)) for pattern in _PATTERNS)
    return [_feature_source(path) for path in features] + [_raw_source(path) for path in raw]


def _feature_source(path: Path) -> _TrialSource:
    skeleton = path.parent.parent / "UpSkel" / f"{path.stem}.npy"
    return _TrialSource(path.stem, path, read_ground_truth_file, skeleton, read_upper_skeleton)


def _raw_source(path: Path) -> _TrialSource:
    return _TrialSource(path.parent.name, path, read_labels_txt, path.parent / "Skeletons", read_raw_skeletons)


def _read_subsets(folder: Path, split: str | None) -> dict[str, str]:
    bundles = sorted(folder.glob("**/*.bundle"))
    if split is None or not bundles:
        return {}
    wanted = {"training": f"train.{split}.bundle", "testing": f"test.{split}.bundle"}
    if not any(b.name in wanted.values() for b in bundles):
        available = sorted({b.name.split(".")[1] for b in bundles if b.name.count(".") == 2})
        raise DataError(
            f"{folder}: no {wanted['training']} or {wanted['testing']}; splits available: {', '.join(available)}"
        )
    subsets: dict[str, str] = {}
    for subset, file_name in wanted.items():
        for bundle in (b for b in bundles if b.name == file_name):
            for name in read_bundle(bundle):
                if subsets.setdefault(name, subset) != subset:
                    raise DataError(f"{bundle}: trial {name!r} is also in the {subsets[name]} bundle of {split}")
    return subsets


def _trial(
    path: Path, name: str, labels: np.ndarray, task: Task, subset: str | None, skeleton: np.ndarray | None
) -> Trial:
    unknown = np.flatnonzero((labels < 0) | (labels > MAX_LABEL_ID))
    if unknown.size:
        row = unknown[0]
        raise DataError(
            f"{path}: line {row + 1}: label id {labels[row]}, expected an HA4M label id 0..{MAX_LABEL_ID}"
        )
    actions = task.action_index(labels)
    return make_trial(task, name, actions, task.fps, source=str(path), subset=subset, skeleton=skeleton)


def _read_int_table(path: Path, n_columns: int, expected: str) -> np.ndarray:
    """Rows of ``n_columns`` whitespace-separated integers; any other line is an error naming it."""
    lines = read_text(path, "HA4M labels").rstrip().splitlines()
    if not lines:
        raise DataError(f"{path}: empty file, expected {expected}")
    try:
        table = np.loadtxt(lines, dtype=np.int64, ndmin=2, comments=None)
    except ValueError:
        table = None
    if table is None or table.shape != (len(lines), n_columns):
        # The fast parser's messages count rows inconsistently; find the offending line ourselves.
        row = re.compile(r"\s*[+-]?\d+" + r"\s+[+-]?\d+" * (n_columns - 1) + r"\s*")
        number, line = next((
            (n, l) for n, l in enumerate(lines, start=1)
            if not row.fullmatch(l) or any(abs(int(v)) >= 2**63 for v in l.split())  # beyond int64
        ), (None, ""))
        where = f"line {number}: got {line!r}" if number else "cannot read it as a table of integers"
        raise DataError(f"{path}: {where}; expected {expected}")
    return table


def _read_coordinate_blocks(path: Path, n_joints: int, what: str) -> np.ndarray:
    array = load_array(path, f"{what} skeleton (.npy)")
    if not isinstance(array, np.ndarray) or array.ndim != 2 or array.shape[0] != 3 * n_joints:
        shape = getattr(array, "shape", "an .npz archive")
        raise DataError(f"{path}: {what} array has shape {shape}, expected ({3 * n_joints}, frames)")
    # Rows are a block of x, then of y, then of z: (3, joints, frames) -> (frames, joints, 3).
    return np.ascontiguousarray(array.astype(np.float64).reshape(3, n_joints, -1).transpose(2, 1, 0))


def _read_skeleton_frame(path: Path) -> np.ndarray:
    lines = [line for line in read_text(path, "Azure Kinect skeleton frame").splitlines() if line.strip()]
    if lines and not re.fullmatch(r"\s*[+-]?\d+", lines[0].split("\t")[0]):
        lines = lines[1:]  # the header row
    if not lines:
        return np.full((RAW_JOINTS, 4), np.nan)
    try:
        table = np.loadtxt(lines, delimiter="\t", ndmin=2, comments=None)
    except ValueError as error:
        raise DataError(f"{path}: expected tab-separated numeric columns {RAW_COLUMNS} ({error})") from error
    if table.shape[1] < _XYZ.stop:
        raise DataError(f"{path}: {table.shape[1]} columns, expected {RAW_COLUMNS}")
    body = table[table[:, 0] == table[0, 0]]
    joints = body[:, 1].astype(np.int64)
    if sorted(joints) != list(range(RAW_JOINTS)):
        raise DataError(f"{path}: body {int(table[0, 0])} has JointIDs {sorted(set(joints))}, expected 0..31 once each")
    skeleton = np.empty((RAW_JOINTS, 4))
    skeleton[joints, :3] = body[:, _XYZ]
    skeleton[joints, 3] = body[:, _CONFIDENCE]
    return skeleton
