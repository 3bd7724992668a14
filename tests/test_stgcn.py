"""The ST-GCN network: the paper's blocks, forward shapes per layout, learnable edge importance."""

import pytest
import torch

from stagetrack.nn.stgcn import PAPER_BLOCKS, STGCN, scaled_blocks
from stagetrack.skeletons import LAYOUTS, get_layout, spatial_adjacency

pytestmark = [pytest.mark.nn, pytest.mark.usefixtures("one_torch_thread")]


def test_paper_architecture():
    layout = get_layout("ha4m-upskel")
    net = STGCN(layout.n_channels, 13, spatial_adjacency(layout))
    assert [(b.tcn[2].out_channels, b.tcn[2].stride[0]) for b in net.blocks] == list(PAPER_BLOCKS)
    assert PAPER_BLOCKS == ((64, 1), (64, 1), (64, 1), (64, 1), (128, 2), (128, 1), (128, 1), (256, 2), (256, 1), (256, 1))
    assert all(b.tcn[2].kernel_size == (9, 1) for b in net.blocks)
    assert net.data_bn.num_features == 23 * 4
    assert net.blocks[0].residual is None and isinstance(net.blocks[1].residual, torch.nn.Identity)
    assert isinstance(net.blocks[4].residual, torch.nn.Sequential)  # strided 1 x 1 convolution where the shape changes
    assert [b.tcn[4].p for b in net.blocks] == [0.0] + [0.5] * 9
    assert all(p.shape == (3, 23, 23) and p.requires_grad for p in net.edge_importance)
    assert net.classifier.in_features == 256 and net.classifier.out_features == 13
    assert scaled_blocks(1.0) == PAPER_BLOCKS and scaled_blocks(0.25)[-1] == (64, 1)


@pytest.mark.parametrize("name", list(LAYOUTS))
def test_forward_shapes_per_layout(name):
    layout = get_layout(name)
    net = STGCN(layout.n_channels, 7, spatial_adjacency(layout), blocks=scaled_blocks(1 / 16))
    x = torch.randn(3, layout.n_channels, 45, layout.n_joints)
    assert net(x).shape == (3, 7)
    assert net.features(x).shape == (3, 16)


def test_edge_importance_learns_and_can_be_fixed():
    layout = get_layout("ha4m-armskel")
    net = STGCN(layout.n_channels, 3, spatial_adjacency(layout), blocks=scaled_blocks(1 / 16))
    net(torch.randn(4, layout.n_channels, 15, layout.n_joints)).sum().backward()
    assert net.edge_importance[0].grad is not None and net.edge_importance[0].grad.abs().sum() > 0
    fixed = STGCN(layout.n_channels, 3, spatial_adjacency(layout), blocks=scaled_blocks(1 / 16), edge_importance=False)
    assert not any(p.requires_grad for p in fixed.edge_importance)
