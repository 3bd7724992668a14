"""ST-GCN (Yan et al., AAAI 2018) in plain PyTorch: spatial graph convolutions over a skeleton's
joints, temporal convolutions over its frames, ten residual blocks, global pooling, a classifier.

Input ``(batch, channels, frames, joints)``; output: class logits ``(batch, n_classes)``. The
architecture follows the paper and its reference code: a batch norm over joints x channels of the
raw input; blocks of a spatial graph convolution over the K = 3 subsets of the spatial partitioning
(:func:`stagetrack.skeletons.graph.spatial_adjacency`), each block's adjacency scaled by a learnable
edge importance; batch norm and ReLU; a temporal convolution of kernel 9 (stride 2 in the fifth and
eighth block); batch norm and dropout; a residual connection (none in the first block, a strided
1 x 1 convolution where the shape changes); ReLU. Then the mean over frames and joints and a linear
classifier. The network sees a window of frames and nothing else; an online recognizer feeds it
windows that end at the current frame (:mod:`stagetrack.recognition`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

#: (output channels, temporal stride) of the ten blocks.
PAPER_BLOCKS = ((64, 1), (64, 1), (64, 1), (64, 1), (128, 2), (128, 1), (128, 1), (256, 2), (256, 1), (256, 1))
TEMPORAL_KERNEL = 9


def scaled_blocks(width: float) -> tuple[tuple[int, int], ...]:
    """The paper's blocks with every channel count multiplied by ``width`` (1 = the paper; tests use less)."""
    return tuple((max(1, round(channels * width)), stride) for channels, stride in PAPER_BLOCKS)


class GraphConv(nn.Module):
    """Spatial graph convolution: one 1 x 1 convolution per partition subset, summed over each subset's adjacency."""

    def __init__(self, in_channels: int, out_channels: int, n_subsets: int) -> None:
        super().__init__()
        self.n_subsets = n_subsets
        self.out_channels = out_channels
        self.conv = nn.Conv2d(in_channels, out_channels * n_subsets, kernel_size=1)

    def forward(self, x: torch.Tensor, adjacency: torch.Tensor) -> torch.Tensor:
        """``(n, c_in, t, v)`` -> ``(n, c_out, t, v)``; ``adjacency`` is ``(K, v, v)``."""
        n, _, t, v = x.shape
        y = self.conv(x).view(n, self.n_subsets, self.out_channels, t, v)
        return torch.einsum("nkctv,kvw->nctw", y, adjacency)


class Block(nn.Module):
    """One ST-GCN block: graph convolution, BN, ReLU, temporal convolution, BN, dropout, residual, ReLU."""

    def __init__(
        self, in_channels: int, out_channels: int, n_subsets: int, stride: int, dropout: float, residual: bool
    ) -> None:
        super().__init__()
        self.gcn = GraphConv(in_channels, out_channels, n_subsets)
        self.tcn = nn.Sequential(
            nn.BatchNorm2d(out_channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(
                out_channels, out_channels, (TEMPORAL_KERNEL, 1), (stride, 1), ((TEMPORAL_KERNEL - 1) // 2, 0)
            ),
            nn.BatchNorm2d(out_channels),
            nn.Dropout(dropout),
        )
        if not residual:
            self.residual = None
        elif in_channels == out_channels and stride == 1:
            self.residual = nn.Identity()
        else:
            self.residual = nn.Sequential(
                nn.Conv2d(in_channels, out_channels, kernel_size=1, stride=(stride, 1)), nn.BatchNorm2d(out_channels)
            )

    def forward(self, x: torch.Tensor, adjacency: torch.Tensor) -> torch.Tensor:
        """``(n, c_in, t, v)`` -> ``(n, c_out, ceil(t / stride), v)``."""
        y = self.tcn(self.gcn(x, adjacency))
        if self.residual is not None:
            y = y + self.residual(x)
        return F.relu(y)


class STGCN(nn.Module):
    """The ST-GCN classifier of windows ``(batch, in_channels, frames, joints)`` into ``n_classes`` logits."""

    def __init__(
        self,
        in_channels: int,
        n_classes: int,
        adjacency: np.ndarray,
        blocks: Sequence[tuple[int, int]] = PAPER_BLOCKS,
        dropout: float = 0.5,
        edge_importance: bool = True,
    ) -> None:
        super().__init__()
        adjacency = torch.as_tensor(np.asarray(adjacency), dtype=torch.float32)
        n_subsets, n_joints, _ = adjacency.shape
        self.register_buffer("adjacency", adjacency)
        self.data_bn = nn.BatchNorm1d(in_channels * n_joints)
        layers, channels = [], in_channels
        for i, (out_channels, stride) in enumerate(blocks):
            # The first block has no residual, nor dropout (as the reference implementation).
            layers.append(Block(channels, out_channels, n_subsets, stride, dropout if i else 0.0, residual=i > 0))
            channels = out_channels
        self.blocks = nn.ModuleList(layers)
        shape = adjacency.shape
        self.edge_importance = nn.ParameterList(
            [nn.Parameter(torch.ones(shape), requires_grad=edge_importance) for _ in layers]
        )
        self.classifier = nn.Linear(channels, n_classes)

    @property
    def n_joints(self) -> int:
        """Joints of the skeleton graph."""
        return self.adjacency.shape[1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Class logits ``(batch, n_classes)`` of windows ``(batch, channels, frames, joints)``."""
        return self.classifier(self.features(x))

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The pooled features ``(batch, channels)`` before the classifier."""
        n, c, t, v = x.shape
        # Data batch norm: one mean and variance per (joint, channel), over batch and frames.
        x = self.data_bn(x.permute(0, 3, 1, 2).reshape(n, v * c, t)).view(n, v, c, t).permute(0, 2, 3, 1)
        for block, importance in zip(self.blocks, self.edge_importance):
            x = block(x, self.adjacency * importance)
        return x.mean(dim=(2, 3))
