"""semidepth.models.conv: small maps through a matrix product, the same function as F.conv2d."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from semidepth.models.conv import SMALL_MAP_POSITIONS, Conv2d, conv2d_as_matmul, conv_output_size


def test_hand_computed_3x3():
    # A 1-channel 2 x 2 map, a kernel of ones, zero padding 1: each output sums the 3 x 3
    # window, i.e. all four inputs (1 + 2 + 3 + 4) at every position; bias 0.5 on top.
    x = torch.tensor([[[[1.0, 2.0], [3.0, 4.0]]]])
    w = torch.ones(1, 1, 3, 3)
    out = conv2d_as_matmul(x, w, torch.tensor([0.5]), (1, 1), (1, 1))
    assert out.shape == (1, 1, 2, 2)
    assert torch.equal(out, torch.full((1, 1, 2, 2), 10.5))
    # The centre tap only, stride 2: the top-left input alone.
    centre = torch.zeros(1, 1, 3, 3)
    centre[0, 0, 1, 1] = 2.0
    assert torch.equal(conv2d_as_matmul(x, centre, None, (2, 2), (1, 1)), torch.tensor([[[[2.0]]]]))


@pytest.mark.parametrize(
    "shape, out_channels, kernel, stride, padding",
    [
        ((2, 5, 2, 4), 3, 3, 1, 1),
        ((2, 5, 4, 8), 3, 3, 2, 1),  # stride 2 onto a 2 x 4 map
        ((1, 4, 1, 2), 6, 3, 1, 1),  # the 1 x 2 bottleneck
        ((2, 4, 3, 5), 2, 1, 1, 0),  # 1 x 1 projection
        ((2, 3, 5, 6), 2, 7, 2, 3),  # the stem's 7 x 7 / 2
        ((1, 2, 3, 4), 2, (1, 3), (1, 2), (0, 1)),  # anisotropic
    ],
)
def test_matches_conv2d_and_gradchecks(shape, out_channels, kernel, stride, padding):
    torch.manual_seed(0)
    pair = lambda v: (v, v) if isinstance(v, int) else v  # noqa: E731
    kernel, stride, padding = pair(kernel), pair(stride), pair(padding)
    x = torch.randn(*shape, dtype=torch.float64, requires_grad=True)
    w = torch.randn(out_channels, shape[1], *kernel, dtype=torch.float64, requires_grad=True)
    b = torch.randn(out_channels, dtype=torch.float64, requires_grad=True)
    ours = conv2d_as_matmul(x, w, b, stride, padding)
    theirs = F.conv2d(x, w, b, stride, padding)
    assert ours.shape == theirs.shape
    assert torch.allclose(ours, theirs, atol=1e-12)
    g = torch.randn_like(ours)
    grads_ours = torch.autograd.grad(ours, (x, w, b), g)
    grads_theirs = torch.autograd.grad(theirs, (x, w, b), g)
    for a, c in zip(grads_ours, grads_theirs):
        assert torch.allclose(a, c, atol=1e-12)
    assert torch.autograd.gradcheck(lambda x, w, b: conv2d_as_matmul(x, w, b, stride, padding), (x, w, b))


def test_rejects_mismatched_channels():
    with pytest.raises(ValueError, match=r"x \(1, 3, 2, 2\) and weight \(4, 2, 3, 3\)"):
        conv2d_as_matmul(torch.zeros(1, 3, 2, 2), torch.zeros(4, 2, 3, 3), None, (1, 1), (1, 1))


def test_output_size():
    assert conv_output_size(4, 3, 1, 1) == 4
    assert conv_output_size(4, 3, 2, 1) == 2
    assert conv_output_size(5, 7, 2, 3) == 3
    assert conv_output_size(1, 3, 2, 1) == 1


def test_module_takes_the_matmul_path_only_where_measured():
    conv = Conv2d(4, 4, 3, 1, padding=1)
    small = torch.zeros(2, 4, 2, 4)  # 8 positions
    large = torch.zeros(2, 4, 4, 8)  # 32 positions
    assert SMALL_MAP_POSITIONS == 8
    assert conv.uses_matmul(small)
    assert not conv.uses_matmul(large)
    assert Conv2d(4, 4, 3, 2, padding=1).uses_matmul(large)  # stride 2: a 2 x 4 output
    with torch.no_grad():
        assert not conv.uses_matmul(small)  # inference keeps oneDNN
    assert not Conv2d(4, 4, 3, 1, padding=1, groups=2).uses_matmul(small)
    assert not Conv2d(4, 4, 3, 1, padding=2, dilation=2).uses_matmul(small)
    assert not Conv2d(4, 4, 3, 1, padding=1, padding_mode="reflect").uses_matmul(small)
    assert not Conv2d(4, 4, 3, 1, padding="same").uses_matmul(small)
    assert not conv.uses_matmul(small.to("meta"))


def test_module_equals_nn_conv2d_with_the_same_weights():
    torch.manual_seed(1)
    ours = Conv2d(6, 5, 3, 1, padding=1)
    theirs = nn.Conv2d(6, 5, 3, 1, padding=1)
    theirs.load_state_dict(ours.state_dict())
    assert list(ours.state_dict()) == ["weight", "bias"]
    for shape in [(3, 6, 2, 4), (3, 6, 5, 7)]:  # matmul path, then nn.Conv2d's
        x = torch.randn(shape)
        a, b = ours(x), theirs(x)
        assert torch.allclose(a, b, atol=1e-5)
        a.square().sum().backward()
        b.square().sum().backward()
        assert torch.allclose(ours.weight.grad, theirs.weight.grad, rtol=1e-4, atol=1e-4)
        assert torch.allclose(ours.bias.grad, theirs.bias.grad, rtol=1e-4, atol=1e-4)
        ours.zero_grad(), theirs.zero_grad()
