"""Fixtures of the fault-injection suite (helpers in harness.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.faults.harness import shrink


@pytest.fixture()
def tiny_net(monkeypatch):
    """New runs of the in-process ``semidepth train`` use the tiny network."""
    import semidepth.commands.train as command

    monkeypatch.setattr(command, "config_from_args", shrink(command.config_from_args))


@pytest.fixture(scope="session")
def tiny_cache(raw_cache) -> Path:
    """The session's raw-LiDAR cache of the 12-frame synthetic drive at 64 x 128 (12 samples; read only)."""
    return raw_cache
