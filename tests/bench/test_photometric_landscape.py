"""bench/photometric_landscape.py: the loss around a known disparity has its minimum at k = 1."""

import pytest
import torch

from bench.photometric_landscape import landscape
from semidepth.losses.warp import reconstruct_left_from_right


def test_a_known_shift_is_the_minimum():
    torch.manual_seed(0)
    right = torch.rand(1, 3, 16, 48)
    bf, rho = 40.0, torch.full((1, 1, 16, 48), 0.1)  # a disparity of 4 pixels everywhere
    left = reconstruct_left_from_right(right, bf * rho)
    select = torch.zeros(1, 1, 16, 48, dtype=torch.bool)
    select[..., 4:12, 12:40] = True  # away from the borders the warp leaves empty
    values = landscape(left, right, rho, bf, select, scales=(0.5, 0.75, 1.0, 1.25, 1.5))
    assert values[2] == pytest.approx(0.0, abs=1e-3)  # the census Charbonnier leaves (1e-6) ** 0.45 per pixel
    assert min(values[:2] + values[3:]) > 0.05


def test_an_empty_selection_is_refused():
    x = torch.rand(1, 3, 8, 8)
    with pytest.raises(ValueError, match="at least one pixel"):
        landscape(x, x, torch.full((1, 1, 8, 8), 0.1), 10.0, torch.zeros(1, 1, 8, 8, dtype=torch.bool))
