"""OpenPose keypoint files: one ``*_keypoints.json`` per frame, as IKEA ASM ships its 2D pose.

Each file is ``{"version": ..., "people": [{"pose_keypoints_2d": [x0, y0, c0, x1, y1, c1, ...]}, ...]}``
with 18 (COCO) or 25 (BODY_25) keypoints per person; a keypoint OpenPose did not find is
``0, 0, 0``. Files are ordered by the last number in their name (IKEA ASM:
``scan_video_000000000123_keypoints.json``). In a frame with several people the one with the
largest summed confidence is taken; a frame with nobody has every joint missing (confidence 0).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from stagetrack.datasets._io import frame_order, read_text
from stagetrack.errors import DataError
from stagetrack.skeletons.layouts import Layout
from stagetrack.skeletons.sequence import Skeleton, make_skeleton

SUFFIX = "_keypoints.json"
FIELD = "pose_keypoints_2d"


def read_openpose_folder(folder: Path, layout: Layout) -> Skeleton:
    """The skeleton ``(frames, joints, 2)`` with confidences, from a folder of per-frame keypoint files."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: no such folder of OpenPose keypoint files (*{SUFFIX})")
    files = sorted(folder.glob(f"*{SUFFIX}"), key=frame_order)
    if not files:
        raise DataError(f"{folder}: no OpenPose keypoint files (*{SUFFIX})")
    frames = np.stack([read_openpose_frame(path, layout) for path in files])
    return make_skeleton(frames[..., :2], frames[..., 2], layout, str(folder))


def read_openpose_frame(path: Path, layout: Layout) -> np.ndarray:
    """``(joints, 3)`` x, y, confidence of the most confident person in one keypoint file."""
    try:
        document = json.loads(read_text(path, "OpenPose keypoint file"))
    except json.JSONDecodeError as error:
        raise DataError(f"{path}: not valid JSON ({error})") from error
    people = document.get("people") if isinstance(document, dict) else None
    if not isinstance(people, list):
        raise DataError(f"{path}: expected a field 'people' holding a list of persons")
    best = np.zeros((layout.n_joints, 3))
    for i, person in enumerate(people):
        values = person.get(FIELD) if isinstance(person, dict) else None
        if not isinstance(values, list) or len(values) != 3 * layout.n_joints:
            found = len(values) // 3 if isinstance(values, list) else "no"
            raise DataError(
                f"{path}: people.{i}.{FIELD} holds {found} keypoints, expected {layout.n_joints} x (x, y, c) "
                f"for layout {layout.name!r}"
            )
        keypoints = np.asarray(values, dtype=np.float64).reshape(layout.n_joints, 3)
        if keypoints[:, 2].sum() > best[:, 2].sum():
            best = keypoints
    return best
