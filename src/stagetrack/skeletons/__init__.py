"""Skeletons: declared layouts (joints, bones, centre), the ST-GCN spatial graph, sequences and their normalisation."""

from stagetrack.skeletons.graph import spatial_adjacency
from stagetrack.skeletons.layouts import LAYOUTS, Layout, get_layout
from stagetrack.skeletons.sequence import Skeleton, make_skeleton, normalised_features

__all__ = ["LAYOUTS", "Layout", "Skeleton", "get_layout", "make_skeleton", "normalised_features", "spatial_adjacency"]
