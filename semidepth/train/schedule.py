"""Learning-rate schedule: constant, then multiplied by a factor at fixed fractions of the run.

The paper trains 25 epochs at 1e-4 and halves the rate after 15 and after 20 epochs
(Monodepth's schedule): milestones at 60% and 80% of the steps. The schedule is a pure
function of the step, so resuming needs nothing but the step counter; its description
(:meth:`StepSchedule.state_dict`) is stored in checkpoints to check that a resumed run
uses the same one.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class StepSchedule:
    """Piecewise-constant learning rate.

    Attributes:
        base_lr: the rate before the first boundary.
        boundaries: increasing step counts; once ``step`` completed steps reach a boundary,
            the rate is multiplied by ``gamma`` once more.
        gamma: the factor.
        total_steps: length of the run (for the record).
    """

    base_lr: float
    boundaries: tuple[int, ...]
    gamma: float
    total_steps: int

    def __post_init__(self) -> None:
        if not math.isfinite(self.base_lr) or self.base_lr <= 0:
            raise ValueError(f"StepSchedule.base_lr: expected a finite number > 0, got {self.base_lr!r}")
        if not math.isfinite(self.gamma) or self.gamma <= 0:
            raise ValueError(f"StepSchedule.gamma: expected a finite number > 0, got {self.gamma!r}")
        if list(self.boundaries) != sorted(self.boundaries) or any(b < 0 for b in self.boundaries):
            raise ValueError(f"StepSchedule.boundaries: expected increasing step counts >= 0, got {self.boundaries!r}")
        object.__setattr__(self, "boundaries", tuple(int(b) for b in self.boundaries))

    @classmethod
    def from_fractions(cls, base_lr: float, total_steps: int, fractions: Sequence[float], gamma: float) -> StepSchedule:
        """Boundaries at ``round(fraction * total_steps)`` for each fraction.

        Args:
            base_lr: initial rate.
            total_steps: steps of the run.
            fractions: increasing fractions in (0, 1), e.g. (0.6, 0.8).
            gamma: factor applied at each boundary, e.g. 0.5.
        """
        if total_steps < 1:
            raise ValueError(f"total_steps: expected >= 1, got {total_steps}")
        # floor(x + 0.5): 0.6 * 25 * n is 15 n up to rounding, whichever way the float falls.
        boundaries = tuple(int(math.floor(f * total_steps + 0.5)) for f in fractions)
        return cls(base_lr=float(base_lr), boundaries=boundaries, gamma=float(gamma), total_steps=int(total_steps))

    def lr(self, step: int) -> float:
        """The learning rate of the optimiser step taken after ``step`` completed steps (0-based)."""
        return self.base_lr * self.gamma ** bisect.bisect_right(self.boundaries, step)

    def apply(self, optimizer: torch.optim.Optimizer, step: int) -> float:
        """Set every parameter group's ``lr`` for the step after ``step`` completed ones; returns it."""
        lr = self.lr(step)
        for group in optimizer.param_groups:
            group["lr"] = lr
        return lr

    def state_dict(self) -> dict:
        """Plain description (ints, floats, lists) for checkpoints."""
        return {
            "base_lr": self.base_lr,
            "boundaries": list(self.boundaries),
            "gamma": self.gamma,
            "total_steps": self.total_steps,
        }

    @classmethod
    def from_state_dict(cls, state: dict) -> StepSchedule:
        """Inverse of :meth:`state_dict`."""
        return cls(
            base_lr=float(state["base_lr"]),
            boundaries=tuple(state["boundaries"]),
            gamma=float(state["gamma"]),
            total_steps=int(state["total_steps"]),
        )
