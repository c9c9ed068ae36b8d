"""A 2-D convolution that trains small feature maps on the CPU as one matrix product.

On maps of a few positions and many channels (the demo's 2 x 4 and 1 x 2 maps of 512-768
channels) oneDNN's backward is weight-bound; im2col columns times the weight matrix computes
the same function (to float rounding; autograd derives the backward) faster. It is used only
on the CPU, with gradients on, for output maps of at most :data:`SMALL_MAP_POSITIONS`
positions, groups 1, dilation 1, zero padding; elsewhere it is ``nn.Conv2d`` unchanged.
Parameters and ``state_dict`` keys are ``nn.Conv2d``'s. Chosen by measurement:
``bench/results/train_speed.md`` ("Small maps as one matrix product").
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

# Output positions per sample (H_out * W_out) up to which the CPU trains through a matrix product.
SMALL_MAP_POSITIONS = 8


def conv_output_size(size: int, kernel: int, stride: int, padding: int) -> int:
    """Output length of a convolution along one axis (dilation 1)."""
    return (size + 2 * padding - kernel) // stride + 1


def conv2d_as_matmul(
    x: Tensor, weight: Tensor, bias: Tensor | None, stride: tuple[int, int], padding: tuple[int, int]
) -> Tensor:
    """``F.conv2d(x, weight, bias, stride, padding)`` (groups 1, dilation 1) as im2col columns times the weights.

    Args:
        x: (B, C, H, W) input.
        weight: (O, C, kh, kw) kernels.
        bias: (O,) or None.
        stride, padding: per axis (zero padding).

    Returns:
        (B, O, H_out, W_out), H_out = (H + 2 * padding - kh) // stride + 1 (likewise W_out).

    Raises:
        ValueError: ``x`` is not 4-D, or its channels are not ``weight``'s input channels.
    """
    if x.dim() != 4 or weight.dim() != 4 or x.shape[1] != weight.shape[1]:
        raise ValueError(
            f"conv2d_as_matmul: expected x (B, C, H, W) and weight (O, C, kh, kw) with the same C, "
            f"got x {tuple(x.shape)} and weight {tuple(weight.shape)}"
        )
    batch, _, height, width = x.shape
    out_channels, _, kh, kw = weight.shape
    out_h = conv_output_size(height, kh, stride[0], padding[0])
    out_w = conv_output_size(width, kw, stride[1], padding[1])
    columns = F.unfold(x, (kh, kw), padding=padding, stride=stride).transpose(1, 2)  # (B, L, C kh kw)
    out = F.linear(columns, weight.reshape(out_channels, -1), bias)  # (B, L, O)
    return out.transpose(1, 2).reshape(batch, out_channels, out_h, out_w)


class Conv2d(nn.Conv2d):
    """``nn.Conv2d`` that trains small maps on the CPU through :func:`conv2d_as_matmul` (see the module docstring)."""

    def uses_matmul(self, x: Tensor) -> bool:
        """Whether this call takes the matrix-product path for input ``x``."""
        if x.device.type != "cpu" or not torch.is_grad_enabled() or x.dim() != 4:
            return False
        if self.groups != 1 or self.dilation != (1, 1) or self.padding_mode != "zeros" or isinstance(self.padding, str):
            return False
        out_h = conv_output_size(x.shape[2], self.kernel_size[0], self.stride[0], self.padding[0])
        out_w = conv_output_size(x.shape[3], self.kernel_size[1], self.stride[1], self.padding[1])
        return out_h * out_w <= SMALL_MAP_POSITIONS

    def forward(self, x: Tensor) -> Tensor:
        if self.uses_matmul(x):
            return conv2d_as_matmul(x, self.weight, self.bias, self.stride, self.padding)
        return super().forward(x)
