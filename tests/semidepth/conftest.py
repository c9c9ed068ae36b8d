"""Fixtures of the semidepth tests."""

from __future__ import annotations

import pytest
import torch

from semidepth.models import DepthNet, DepthNetConfig, ModelDescription, save_depth_net


@pytest.fixture()
def tiny_model(tmp_path):
    """An untrained ResNet18 DepthNet (seed 0) saved as a model file trained at 64 x 128."""
    torch.manual_seed(0)
    path = tmp_path / "model.pt"
    save_depth_net(path, DepthNet(DepthNetConfig(encoder="resnet18")), ModelDescription(64, 128))
    return path
