"""The ST-GCN spatial partitioning of a layout's graph (Yan et al., AAAI 2018, §3.3).

Each joint's neighbourhood (itself and the joints one bone away) is split into K = 3 subsets by
hop distance to the centre: the **root** (the joint itself), the **centripetal** neighbours (closer
to the centre than the root) and the **centrifugal** ones (the rest: farther, or as far). The
distance to the centre is the hop distance to the nearest centre joint, so a layout may have a
centre of two joints (the clavicles of an arms-only skeleton). As in the reference
implementation, every entry is divided by the size of the receiving joint's whole neighbourhood:
``A[k, i, j]`` weighs joint ``i``'s features in joint ``j``'s output, and each column of
``A.sum(0)`` sums to 1 (a mean over the neighbourhood).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import shortest_path

from stagetrack.skeletons.layouts import Layout

ROOT, CENTRIPETAL, CENTRIFUGAL = range(3)
PARTITIONS = ("root", "centripetal", "centrifugal")


def bone_matrix(layout: Layout) -> np.ndarray:
    """Symmetric 0/1 matrix of the layout's bones, without self-loops."""
    bones = np.zeros((layout.n_joints, layout.n_joints))
    for i, j in layout.edges:
        bones[i, j] = bones[j, i] = 1
    return bones


def centre_distance(layout: Layout) -> np.ndarray:
    """Hop distance of every joint to the nearest centre joint (inf in a part not linked to the centre)."""
    hops = shortest_path(bone_matrix(layout), unweighted=True, directed=False)
    return hops[list(layout.centre)].min(axis=0)


def partition_labels(layout: Layout) -> np.ndarray:
    """``labels[i, j]``: the subset (ROOT, CENTRIPETAL, CENTRIFUGAL) joint ``i`` is in for root ``j``; -1 if not a neighbour."""
    bones = bone_matrix(layout)
    distance = centre_distance(layout)
    labels = np.full(bones.shape, -1)
    i, j = np.nonzero(bones)
    labels[i, j] = np.where(distance[i] < distance[j], CENTRIPETAL, CENTRIFUGAL)
    np.fill_diagonal(labels, ROOT)
    return labels


def spatial_adjacency(layout: Layout) -> np.ndarray:
    """The normalised adjacency of the spatial partitioning, shape ``(3, joints, joints)``."""
    labels = partition_labels(layout)
    neighbourhood = labels >= 0
    weights = neighbourhood / neighbourhood.sum(axis=0, keepdims=True)
    return np.stack([np.where(labels == k, weights, 0.0) for k in range(len(PARTITIONS))])
