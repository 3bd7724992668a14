"""Skeleton layouts, the ST-GCN spatial partitioning, skeleton checks and the causal normalisation."""

import numpy as np
import pytest

from stagetrack.errors import DataError
from stagetrack.skeletons import LAYOUTS, get_layout, make_skeleton, normalised_features, spatial_adjacency
from stagetrack.skeletons.graph import CENTRIFUGAL, CENTRIPETAL, ROOT, bone_matrix, centre_distance, partition_labels
from stagetrack.skeletons.sequence import Normaliser

JOINTS = {"ha4m-upskel": 23, "ha4m-armskel": 14, "azure-kinect": 32, "openpose-coco18": 18, "openpose-body25": 25}


@pytest.mark.parametrize("name", list(LAYOUTS))
def test_every_layout_is_a_tree_linked_to_its_centre(name):
    layout = get_layout(name)
    assert layout.n_joints == JOINTS[name]
    bones = bone_matrix(layout)
    np.testing.assert_array_equal(bones, bones.T)
    assert np.isfinite(centre_distance(layout)).all()
    # A skeleton is a tree: one bone fewer than joints, once the layout is connected.
    assert len(layout.edges) == layout.n_joints - 1 == len(set(layout.edges))


@pytest.mark.parametrize("name", list(LAYOUTS))
def test_spatial_adjacency_partitions_and_normalises_each_neighbourhood(name):
    layout = get_layout(name)
    adjacency = spatial_adjacency(layout)
    assert adjacency.shape == (3, layout.n_joints, layout.n_joints)
    neighbourhood = adjacency.sum(axis=0) > 0
    # The neighbourhood is symmetric (bones both ways, plus the joint itself) ...
    np.testing.assert_array_equal(neighbourhood, neighbourhood.T)
    np.testing.assert_array_equal(neighbourhood, bone_matrix(layout) + np.eye(layout.n_joints) > 0)
    # ... each pair falls in exactly one subset, and each joint's output is a mean over its neighbourhood.
    assert ((adjacency > 0).sum(axis=0) <= 1).all()
    np.testing.assert_allclose(adjacency.sum(axis=(0, 1)), 1.0)
    np.testing.assert_allclose(adjacency[ROOT], np.diag(1 / neighbourhood.sum(axis=0)))
    # Centripetal neighbours are closer to the centre than the root; centrifugal ones are not.
    distance = centre_distance(layout)
    i, j = np.nonzero(adjacency[CENTRIPETAL])
    assert (distance[i] < distance[j]).all()
    i, j = np.nonzero(adjacency[CENTRIFUGAL])
    assert (distance[i] >= distance[j]).all()


def test_partition_of_named_joints():
    layout = get_layout("ha4m-upskel")
    labels = partition_labels(layout)
    elbow, shoulder, wrist = (layout.index(j) for j in ("ELBOW_LEFT", "SHOULDER_LEFT", "WRIST_LEFT"))
    assert labels[elbow, elbow] == ROOT
    assert labels[shoulder, elbow] == CENTRIPETAL and labels[wrist, elbow] == CENTRIFUGAL
    assert labels[elbow, shoulder] == CENTRIFUGAL and labels[wrist, shoulder] == -1
    chest = layout.index("SPINE_CHEST")
    assert layout.centre == (chest,) and (labels[:, chest][labels[:, chest] >= 0] != CENTRIPETAL).all()


def test_arm_layout_joins_the_clavicles_where_the_chest_was():
    arms, upper = get_layout("ha4m-armskel"), get_layout("ha4m-upskel")
    assert arms.joints == upper.joints[3:17]
    left, right = arms.index("CLAVICLE_LEFT"), arms.index("CLAVICLE_RIGHT")
    assert (left, right) in arms.edges and arms.centre == (left, right)
    labels = partition_labels(arms)
    # Both clavicles are the centre: to each other they are equally far, so centrifugal.
    assert labels[left, right] == labels[right, left] == CENTRIFUGAL
    assert labels[arms.index("SHOULDER_LEFT"), left] == CENTRIFUGAL
    assert labels[left, arms.index("SHOULDER_LEFT")] == CENTRIPETAL


def test_unknown_layout_lists_the_known_ones():
    with pytest.raises(DataError, match="unknown skeleton layout 'kinect2'.*ha4m-upskel, ha4m-armskel"):
        get_layout("kinect2")


def test_skeleton_with_wrong_joint_count_or_nan_is_a_clear_error():
    layout = get_layout("ha4m-upskel")
    with pytest.raises(DataError, match=r"f\.npy: skeleton of shape \(5, 14, 3\), expected \(frames, 23, 3\)"):
        make_skeleton(np.ones((5, 14, 3)), None, layout, "f.npy")
    positions = np.ones((5, 23, 3))
    positions[3, 7, 1] = np.nan
    with pytest.raises(DataError, match=r"f\.npy: frame 3, joint 7 \(HAND_LEFT\): coordinates \[1\.0, nan, 1\.0\]"):
        make_skeleton(positions, None, layout, "f.npy")


def _walking_skeleton(layout, n_frames=40, seed=0):
    rng = np.random.default_rng(seed)
    positions = rng.normal(0, 100, (1, layout.n_joints, layout.dims)) + rng.normal(0, 5, (n_frames, layout.n_joints, layout.dims))
    positions += np.linspace(0, 500, n_frames)[:, None, None]
    return positions


def test_features_are_centred_scaled_and_masked():
    layout = get_layout("ha4m-upskel")
    positions = _walking_skeleton(layout)
    positions[10, 5] = 0.0  # a missing joint, as the feature release would hold it
    features = normalised_features(make_skeleton(positions, None, layout, "x"), layout)
    assert features.shape == (40, 23, 4) and features.dtype == np.float32
    np.testing.assert_allclose(features[:, layout.centre[0], :3], 0.0, atol=1e-6)
    assert features[10, 5].tolist() == [0.0, 0.0, 0.0, 0.0]
    assert features[:, :, 3].sum() == 40 * 23 - 1
    left, right = layout.scale
    widths = np.linalg.norm(positions[:, left] - positions[:, right], axis=1)
    expected = (positions[20, 0] - positions[20, layout.centre[0]]) / widths[:21].mean()
    np.testing.assert_allclose(features[20, 0, :3], expected, rtol=1e-5)


def test_low_confidence_joints_are_masked_and_frames_without_centre_keep_the_last_one():
    layout = get_layout("openpose-coco18")
    positions = _walking_skeleton(layout, 6)
    confidence = np.full((6, 18), 0.9)
    confidence[2, 4] = 0.05  # below the layout's 0.1
    confidence[3, layout.centre[0]] = 0.0
    features = normalised_features(make_skeleton(positions, confidence, layout, "x"), layout)
    assert features[2, 4].tolist() == [0.0, 0.0, 0.0]
    assert features[3, layout.centre[0], 2] == 0.0
    shifted = (positions[3, 0] - positions[2, layout.centre[0]])
    assert np.sign(features[3, 0, :2]).tolist() == np.sign(shifted).tolist()
    strict = normalised_features(make_skeleton(positions, confidence, layout, "x"), layout, min_confidence=0.95)
    assert strict[..., 2].sum() == 0


def test_frames_before_any_centre_or_scale_are_masked_whole():
    layout = get_layout("ha4m-armskel")
    positions = _walking_skeleton(layout, 5)
    positions[:2, layout.scale[0]] = 0.0
    features = normalised_features(make_skeleton(positions, None, layout, "x"), layout)
    assert not features[:2].any() and features[2:, :, 3].all()


def test_normalisation_is_causal_and_streams():
    layout = get_layout("ha4m-upskel")
    positions = _walking_skeleton(layout, 30)
    whole = normalised_features(make_skeleton(positions, None, layout, "x"), layout)
    changed = positions.copy()
    changed[20:] *= 3
    later_changed = normalised_features(make_skeleton(changed, None, layout, "x"), layout)
    np.testing.assert_array_equal(whole[:20], later_changed[:20])
    stream = Normaliser(layout)
    frames = [stream.transform(positions[i : i + 1], np.ones((1, 23))) for i in range(30)]
    np.testing.assert_allclose(np.concatenate(frames), whole, atol=1e-6)
