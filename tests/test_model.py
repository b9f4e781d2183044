"""The foot-conditioned network (Fig. 5): the paper's parameter count, shapes, conditioning."""

from __future__ import annotations

import pytest
import torch

from replicate.model import FootholdNet, MeanFieldHead, count_parameters


def test_parameter_count_is_the_papers():
    assert count_parameters(FootholdNet(num_classes=17)) == 2_067_934
    # The count moves with the classes only through the last layers: a sanity check of the port.
    assert count_parameters(FootholdNet(num_classes=21)) != 2_067_934


def test_forward_shapes_and_foot_conditioning():
    torch.manual_seed(0)
    net = FootholdNet().eval()
    x = torch.randn(3, 1, 40, 40) * 0.05 - 0.5
    ball = torch.tensor([[2.4, 2.4]]).repeat(3, 1)
    soft = torch.tensor([[-2.4, 0.0]]).repeat(3, 1)
    with torch.no_grad():
        out_ball, out_soft = net(x, ball), net(x, soft)
    assert out_ball.shape == (3, 17, 40, 40) and torch.isfinite(out_ball).all()
    assert (out_ball - out_soft).abs().max() > 1e-4  # the foot reaches the output
    with torch.no_grad():
        again = net(x, ball)
    torch.testing.assert_close(again, out_ball)  # eval mode is deterministic


def test_height_normalisation_lives_in_the_config():
    net = FootholdNet(height_offset=-0.4, height_scale=0.2)
    assert net.config_dict()["height_offset"] == -0.4
    rebuilt = FootholdNet(**net.config_dict())
    assert rebuilt.config == net.config


def test_mean_field_kernel_has_a_zero_diagonal():
    head = MeanFieldHead(4)
    x = torch.randn(1, 4, 6, 6, requires_grad=True)
    head(x).sum().backward()
    grad = head.compatibility.grad
    assert torch.all(grad[torch.arange(4), torch.arange(4)] == 0)
    assert grad.abs().sum() > 0


def test_bad_shapes_raise():
    net = FootholdNet()
    with pytest.raises(ValueError, match="elevation"):
        net(torch.zeros(1, 40, 40), torch.zeros(1, 2))
    with pytest.raises(ValueError, match="foot"):
        net(torch.zeros(2, 1, 40, 40), torch.zeros(2, 3))
    with pytest.raises(ValueError, match="multiple of 8"):
        FootholdNet(patch_cells=42)


def test_optimised_inference_equals_eager():
    from replicate.model import optimise_for_inference

    torch.manual_seed(1)
    net = FootholdNet().eval()
    fast = optimise_for_inference(net)
    x = torch.randn(5, 1, 40, 40) * 0.05 - 0.5
    f = torch.tensor([[2.4, 2.4], [0.0, 0.0], [-2.4, 0.0], [1.2, -1.2], [0.6, 0.3]])
    with torch.inference_mode():
        torch.testing.assert_close(fast(x, f), net(x, f), atol=1e-4, rtol=0)
        torch.testing.assert_close(fast(x[:1], f[:1]), net(x[:1], f[:1]), atol=1e-4, rtol=0)
