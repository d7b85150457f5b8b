"""learning.qmap: ResNet43-8s, an image to one value per pixel. Small networks and images: seconds."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from pickcell_core.learning.qmap import QMapNet


def test_qmap_maps_an_image_to_one_value_per_pixel_and_every_layer_gets_a_gradient():
    torch.manual_seed(0)  # a random draw of this narrow net can leave a 1x1 conv with all-dead ReLUs on one input
    net = QMapNet(width=0.125)
    out = net(torch.rand(2, 3, 32, 48))
    assert out.shape == (2, 32, 48)
    out.square().mean().backward()
    convs = [m for m in net.modules() if isinstance(m, nn.Conv2d)]
    assert len(convs) == 57  # stem + 16 bottlenecks x 3 + 8 projections
    for name, p in net.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_full_width_network_has_the_papers_parameter_count():
    assert abs(sum(p.numel() for p in QMapNet(1.0).parameters()) - 9.8e6) < 0.05e6


def test_qmap_refuses_bad_input():
    net = QMapNet(width=0.125)
    with pytest.raises(ValueError, match="multiples of 8"):
        net(torch.rand(1, 3, 30, 32))
    with pytest.raises(ValueError, match="shape"):
        net(torch.rand(1, 4, 32, 32))
    with pytest.raises(ValueError, match="width"):
        QMapNet(width=0.0)
