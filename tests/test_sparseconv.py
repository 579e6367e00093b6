"""The entropy network's sparse Conv3d -> ReLU -> AvgPool3d against PyTorch's own layers."""

import numpy as np
import pytest
import torch
from torch import nn

from pipeline.learn.models import EntropyNet
from pipeline.learn.sparseconv import ConvReluPool


@pytest.mark.parametrize("k", [3, 5])
def test_values_and_gradients_match_torch_layers(k):
    torch.manual_seed(k)
    x = (torch.rand(3, 1, 24, 24, 24) < 0.05).float()
    x[0, 0, 0, 0, 0] = x[1, 0, -1, -1, -1] = 1.0          # voxels on the grid's corners
    x[2] *= 0.5                                            # not only binary grids
    conv = nn.Conv3d(1, 6, k)
    ref = nn.functional.avg_pool3d(torch.relu(conv(x)), 4)
    g = torch.randn_like(ref)
    (ref * g).sum().backward()
    gw, gb = conv.weight.grad.clone(), conv.bias.grad.clone()
    conv.zero_grad()
    out = ConvReluPool.apply(x, conv.weight, conv.bias, 4)
    assert out.shape == ref.shape
    torch.testing.assert_close(out, ref.detach(), rtol=1e-5, atol=1e-6)
    (out * g).sum().backward()
    torch.testing.assert_close(conv.weight.grad, gw, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(conv.bias.grad, gb, rtol=1e-4, atol=1e-4)


def test_inference_gives_the_training_values_and_refuses_a_backward_pass():
    torch.manual_seed(1)
    x = (torch.rand(2, 1, 20, 20, 20) < 0.05).float()
    conv = nn.Conv3d(1, 4, 5)
    trained = ConvReluPool.apply(x, conv.weight, conv.bias, 4, True)
    inferred = ConvReluPool.apply(x, conv.weight, conv.bias, 4, False)
    torch.testing.assert_close(inferred, trained.detach(), rtol=0, atol=0)
    with pytest.raises(RuntimeError, match="train=False"):
        inferred.sum().backward()


def test_entropy_net_fused_and_plain_paths_agree():
    torch.manual_seed(0)
    net = EntropyNet(grid=32, filters=4, hidden=16).eval()
    x = (torch.rand(2, 1, 32, 32, 32) < 0.04).float()
    with torch.no_grad():
        fused = net(x)
        net.fused = False
        plain = net(x)
    torch.testing.assert_close(fused, plain, rtol=1e-4, atol=1e-5)
    assert not torch.allclose(fused[0], fused[1])          # the two grids give different maps


def test_empty_grid_gives_the_bias_through_relu():
    conv = nn.Conv3d(1, 2, 3)
    with torch.no_grad():
        conv.bias.copy_(torch.tensor([0.5, -0.5]))
    out = ConvReluPool.apply(torch.zeros(1, 1, 10, 10, 10), conv.weight, conv.bias, 4)
    out = out.detach().numpy()
    assert np.allclose(out[0, 0], 0.5) and np.allclose(out[0, 1], 0.0)


def test_rejects_what_it_does_not_compute():
    conv = nn.Conv3d(2, 2, 3)
    with pytest.raises(ValueError, match="ConvReluPool takes"):
        ConvReluPool.apply(torch.zeros(1, 2, 10, 10, 10), conv.weight, conv.bias, 4)
