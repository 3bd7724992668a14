"""Skeleton layouts: each a small declared graph of named joints, edges and a centre.

A layout says how many joints a skeleton file holds and in which order, which pairs are bones
(the graph the ST-GCN convolves over), which joint(s) form the centre (the origin of the
normalised coordinates and the root of the spatial partition), which two joints measure the body's
scale (the shoulders in every layout here), and whether positions are 3D (camera coordinates) or
2D (image pixels). Layouts that keep only some joints of another (HA4M's ``UpSkel`` and ``ArmSkel``
are subsets of the Azure Kinect body) are derived with :meth:`Layout.subset`, which keeps the
bones between kept joints and joins two kept joints that a chain of dropped joints linked.
"""

from __future__ import annotations

from dataclasses import dataclass

from stagetrack.errors import DataError


@dataclass(frozen=True)
class Layout:
    """A skeleton's joints (in file order), bones, centre joint(s), scale joints and dimensionality."""

    name: str
    joints: tuple[str, ...]
    edges: tuple[tuple[int, int], ...]
    centre: tuple[int, ...]
    scale: tuple[int, int]
    dims: int
    description: str = ""
    #: Joints whose confidence is below this are masked (missing); the files' own confidence scale.
    min_confidence: float = 0.5

    def __post_init__(self) -> None:
        n = len(self.joints)
        used = {j for edge in self.edges for j in edge} | set(self.centre) | set(self.scale)
        if any(not 0 <= j < n for j in used):
            raise ValueError(f"layout {self.name!r}: joint index out of 0..{n - 1}")
        if any(i == j for i, j in self.edges):
            raise ValueError(f"layout {self.name!r}: an edge joins a joint to itself")

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return len(self.joints)

    @property
    def n_channels(self) -> int:
        """Network input channels per joint: the normalised coordinates and a visibility flag."""
        return self.dims + 1

    def index(self, joint: str) -> int:
        """Position of a joint by name."""
        return self.joints.index(joint)

    def subset(self, name: str, joints: tuple[str, ...], centre: tuple[str, ...], description: str = "") -> Layout:
        """A layout of some of this layout's joints, in the given order.

        Two kept joints are joined when a bone links them or a chain of dropped joints does (so the
        two clavicles of an arms-only skeleton meet where the dropped chest joint was).
        """
        keep = [self.index(j) for j in joints]
        position = {old: new for new, old in enumerate(keep)}
        neighbours: dict[int, set[int]] = {j: set() for j in range(self.n_joints)}
        for i, j in self.edges:
            neighbours[i].add(j)
            neighbours[j].add(i)
        edges = set()
        for start in keep:
            # Walk through dropped joints only; every kept joint reached is a neighbour.
            seen, frontier = {start}, [start]
            while frontier:
                joint = frontier.pop()
                for other in neighbours[joint] - seen:
                    seen.add(other)
                    if other in position:
                        edges.add(tuple(sorted((position[start], position[other]))))
                    else:
                        frontier.append(other)
        return Layout(
            name=name,
            joints=tuple(joints),
            edges=tuple(sorted(edges)),
            centre=tuple(position[self.index(j)] for j in centre),
            scale=(position[self.scale[0]], position[self.scale[1]]),
            dims=self.dims,
            description=description,
            min_confidence=self.min_confidence,
        )


def _layout(
    name: str, joints: str, bones: str, centre: str, scale: str, dims: int, description: str, min_confidence: float
) -> Layout:
    """A layout from joint names and ``a-b`` bones written as text (names, not numbers, to stay readable)."""
    names = tuple(joints.split())
    index = {joint: i for i, joint in enumerate(names)}
    edges = tuple(tuple(sorted((index[a], index[b]))) for a, b in (bone.split("-") for bone in bones.split()))
    left, right = scale.split("-")
    centres = tuple(index[c] for c in centre.split())
    return Layout(name, names, edges, centres, (index[left], index[right]), dims, description, min_confidence)


AZURE_KINECT = _layout(
    "azure-kinect",
    "PELVIS SPINE_NAVEL SPINE_CHEST NECK CLAVICLE_LEFT SHOULDER_LEFT ELBOW_LEFT WRIST_LEFT HAND_LEFT "
    "HANDTIP_LEFT THUMB_LEFT CLAVICLE_RIGHT SHOULDER_RIGHT ELBOW_RIGHT WRIST_RIGHT HAND_RIGHT HANDTIP_RIGHT "
    "THUMB_RIGHT HIP_LEFT KNEE_LEFT ANKLE_LEFT FOOT_LEFT HIP_RIGHT KNEE_RIGHT ANKLE_RIGHT FOOT_RIGHT HEAD NOSE "
    "EYE_LEFT EAR_LEFT EYE_RIGHT EAR_RIGHT",
    # Azure Kinect Body Tracking's joint hierarchy: each bone joins a joint to its parent.
    "PELVIS-SPINE_NAVEL SPINE_NAVEL-SPINE_CHEST SPINE_CHEST-NECK SPINE_CHEST-CLAVICLE_LEFT "
    "CLAVICLE_LEFT-SHOULDER_LEFT SHOULDER_LEFT-ELBOW_LEFT ELBOW_LEFT-WRIST_LEFT WRIST_LEFT-HAND_LEFT "
    "HAND_LEFT-HANDTIP_LEFT WRIST_LEFT-THUMB_LEFT SPINE_CHEST-CLAVICLE_RIGHT CLAVICLE_RIGHT-SHOULDER_RIGHT "
    "SHOULDER_RIGHT-ELBOW_RIGHT ELBOW_RIGHT-WRIST_RIGHT WRIST_RIGHT-HAND_RIGHT HAND_RIGHT-HANDTIP_RIGHT "
    "WRIST_RIGHT-THUMB_RIGHT PELVIS-HIP_LEFT HIP_LEFT-KNEE_LEFT KNEE_LEFT-ANKLE_LEFT ANKLE_LEFT-FOOT_LEFT "
    "PELVIS-HIP_RIGHT HIP_RIGHT-KNEE_RIGHT KNEE_RIGHT-ANKLE_RIGHT ANKLE_RIGHT-FOOT_RIGHT NECK-HEAD HEAD-NOSE "
    "HEAD-EYE_LEFT HEAD-EAR_LEFT HEAD-EYE_RIGHT HEAD-EAR_RIGHT",
    "SPINE_CHEST",
    "SHOULDER_LEFT-SHOULDER_RIGHT",
    3,
    "Azure Kinect Body Tracking, 32 joints in mm (camera coordinates): the raw per-frame files of the full HA4M release",
    # Confidence levels 0 none (out of view), 1 low (occluded, predicted), 2 medium, 3 high: mask only 'none'.
    1.0,
)

HA4M_UPPER = AZURE_KINECT.subset(
    "ha4m-upskel",
    AZURE_KINECT.joints[1:18] + AZURE_KINECT.joints[26:32],
    ("SPINE_CHEST",),
    "HA4M UpSkel: Azure Kinect joints 1-17 and 26-31 (spine navel ... thumb right, head, nose, eyes, ears), 69 x frames",
)

HA4M_ARMS = AZURE_KINECT.subset(
    "ha4m-armskel",
    AZURE_KINECT.joints[4:18],
    ("CLAVICLE_LEFT", "CLAVICLE_RIGHT"),
    "HA4M ArmSkel: Azure Kinect joints 4-17 (clavicles to thumbs of both arms), 42 x frames",
)

OPENPOSE_COCO18 = _layout(
    "openpose-coco18",
    "Nose Neck RShoulder RElbow RWrist LShoulder LElbow LWrist RHip RKnee RAnkle LHip LKnee LAnkle "
    "REye LEye REar LEar",
    "Neck-Nose Neck-RShoulder RShoulder-RElbow RElbow-RWrist Neck-LShoulder LShoulder-LElbow LElbow-LWrist "
    "RShoulder-RHip RHip-RKnee RKnee-RAnkle LShoulder-LHip LHip-LKnee LKnee-LAnkle Nose-REye REye-REar "
    "Nose-LEye LEye-LEar",
    "Neck",
    "RShoulder-LShoulder",
    2,
    "OpenPose COCO-18 keypoints (pose_keypoints_2d, pixels), as ST-GCN's 'openpose' layout",
    # OpenPose writes (0, 0, 0) for a joint it did not find and scores in (0, 1] otherwise.
    0.1,
)

OPENPOSE_BODY25 = _layout(
    "openpose-body25",
    "Nose Neck RShoulder RElbow RWrist LShoulder LElbow LWrist MidHip RHip RKnee RAnkle LHip LKnee LAnkle "
    "REye LEye REar LEar LBigToe LSmallToe LHeel RBigToe RSmallToe RHeel",
    "Neck-MidHip Neck-RShoulder Neck-LShoulder RShoulder-RElbow RElbow-RWrist LShoulder-LElbow LElbow-LWrist "
    "MidHip-RHip RHip-RKnee RKnee-RAnkle MidHip-LHip LHip-LKnee LKnee-LAnkle Neck-Nose Nose-REye REye-REar "
    "Nose-LEye LEye-LEar LAnkle-LBigToe LBigToe-LSmallToe LAnkle-LHeel RAnkle-RBigToe RBigToe-RSmallToe "
    "RAnkle-RHeel",
    "Neck",
    "RShoulder-LShoulder",
    2,
    "OpenPose BODY_25 keypoints (pose_keypoints_2d, pixels), OpenPose's default model",
    0.1,
)

LAYOUTS = {layout.name: layout for layout in (HA4M_UPPER, HA4M_ARMS, AZURE_KINECT, OPENPOSE_COCO18, OPENPOSE_BODY25)}


def get_layout(name: str) -> Layout:
    """A built-in layout by name."""
    if name not in LAYOUTS:
        raise DataError(f"unknown skeleton layout {name!r}: expected one of {', '.join(LAYOUTS)}")
    return LAYOUTS[name]
