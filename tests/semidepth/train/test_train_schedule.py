"""The step learning-rate schedule: 1e-4, halved at 60% and 80% of the run."""

from __future__ import annotations

import pytest
import torch

from semidepth.train.loop import StepSchedule


def test_paper_schedule_15_5_5_epochs():
    per_epoch = 40
    s = StepSchedule.from_fractions(1e-4, 25 * per_epoch, (0.6, 0.8), 0.5)
    assert s.boundaries == (15 * per_epoch, 20 * per_epoch)
    assert s.lr(0) == 1e-4
    assert s.lr(15 * per_epoch - 1) == 1e-4  # the last step of epoch 15
    assert s.lr(15 * per_epoch) == 5e-5
    assert s.lr(20 * per_epoch - 1) == 5e-5
    assert s.lr(20 * per_epoch) == 2.5e-5
    assert s.lr(25 * per_epoch - 1) == 2.5e-5


def test_short_run_rounds_boundaries():
    s = StepSchedule.from_fractions(1e-3, 12, (0.6, 0.8), 0.5)
    assert s.boundaries == (7, 10)  # 7.2 -> 7, 9.6 -> 10
    assert [s.lr(k) for k in range(12)] == [1e-3] * 7 + [5e-4] * 3 + [2.5e-4] * 2


def test_apply_sets_every_group():
    params = [torch.nn.Parameter(torch.zeros(1)), torch.nn.Parameter(torch.zeros(1))]
    opt = torch.optim.Adam([{"params": params[:1]}, {"params": params[1:]}], lr=1.0)
    s = StepSchedule.from_fractions(1e-4, 10, (0.6, 0.8), 0.5)
    assert s.apply(opt, 8) == 2.5e-5
    assert [g["lr"] for g in opt.param_groups] == [2.5e-5, 2.5e-5]


def test_state_round_trip_and_validation():
    s = StepSchedule.from_fractions(1e-4, 100, (0.6, 0.8), 0.5)
    assert StepSchedule.from_state_dict(s.state_dict()) == s
    assert s.state_dict() == {"base_lr": 1e-4, "boundaries": [60, 80], "gamma": 0.5, "total_steps": 100}
    with pytest.raises(ValueError, match="boundaries"):
        StepSchedule(1e-4, (80, 60), 0.5, 100)
    with pytest.raises(ValueError, match="base_lr"):
        StepSchedule(0.0, (60,), 0.5, 100)
