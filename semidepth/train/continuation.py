"""Continuing a run past its bound: ``semidepth train --resume RUN --max-steps N``.

A run's length is fixed when it starts (``epochs`` and/or ``max_steps``, see
:meth:`TrainConfig.total_steps`), and so is its learning-rate schedule: the milestones are
fractions of that length (paper: 60% and 80%). Continuing the run to N steps, N at least
its length, keeps the same run (weights, optimiser, data order, step counter) and:

* bounds it by ``max_steps = N`` alone (``epochs`` dropped);
* keeps the schedule's milestones at the steps they were (``lr_schedule_steps`` records
  the length they are laid over, the original one), so the steps after the old end run
  at the rate the run had reached, as torchvision's reference scripts continue a
  ``MultiStepLR`` on ``--resume`` with more epochs. The schedule is not recomputed for
  N: that would move milestones already passed and raise the rate again.

A continued run continues again the same way; ``config.json`` is rewritten with the new
bound once the continuation is checked, so a plain ``--resume`` of an interrupted
continuation goes on to N. N below the run's length is refused (a run is not shortened
after the fact).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from semidepth.train.schedule import StepSchedule

# The fields that bound a run; continuing changes them and nothing else.
BOUND_FIELDS = ("epochs", "max_steps", "lr_schedule_steps")


def extended(config: Any, max_steps: int) -> Any:
    """``config`` bounded by ``max_steps`` alone (the CLI's ``--resume RUN --max-steps N``);
    :func:`continuation` fixes the schedule once the data's size is known."""
    return replace(config, epochs=None, max_steps=max_steps)


def schedule_steps(config: Any, batches_per_epoch: int) -> int:
    """The steps the learning-rate milestones are laid over: ``lr_schedule_steps``, else the run's length."""
    return config.lr_schedule_steps or config.total_steps(batches_per_epoch)


def continuation(requested: Any, saved: Any, batches_per_epoch: int, run_dir: Any = None) -> Any:
    """The config a resumed run trains with: ``requested`` itself, or, when its bound is past
    ``saved``'s, ``requested`` with the schedule's length fixed at ``saved``'s.

    Args:
        requested: the config the command line asks for (``saved`` with runtime options,
            or :func:`extended`).
        saved: the run's recorded config (``RUN_DIR/config.json``).
        batches_per_epoch: of the run's data.
        run_dir: named in the refusal.

    Raises:
        ValueError: ``requested`` would end the run before its recorded length.
    """
    old, new = saved.total_steps(batches_per_epoch), requested.total_steps(batches_per_epoch)
    if new == old and requested.lr_schedule_steps == saved.lr_schedule_steps:
        return requested
    if new < old:
        where = f"the run in {run_dir}" if run_dir is not None else "the run"
        raise ValueError(
            f"--max-steps {requested.max_steps}: {where} is {old} steps long; --resume with --max-steps "
            f"continues a run to more steps (N >= {old}), it does not shorten one"
        )
    return replace(requested, lr_schedule_steps=schedule_steps(saved, batches_per_epoch))


def run_schedule(config: Any, batches_per_epoch: int) -> StepSchedule:
    """A run's learning-rate schedule: the milestones laid over :func:`schedule_steps`, its
    ``total_steps`` the run's length (:meth:`TrainConfig.total_steps`)."""
    laid = StepSchedule.from_fractions(
        config.lr, schedule_steps(config, batches_per_epoch), config.lr_milestones, config.lr_gamma
    )
    return replace(laid, total_steps=config.total_steps(batches_per_epoch))


def same_rates(saved: dict, schedule: StepSchedule) -> bool:
    """Whether a checkpoint's schedule (its ``state_dict``) gives every step the rate ``schedule``
    gives; their lengths may differ (a continued run)."""

    def rates(state: dict) -> dict:
        return {k: v for k, v in state.items() if k != "total_steps"}

    return rates(saved) == rates(schedule.state_dict())


def bound_changed(config: Any, saved: Any) -> bool:
    """Whether ``config`` bounds the run otherwise than ``saved`` (so ``config.json`` is rewritten)."""
    return any(getattr(config, name) != getattr(saved, name) for name in BOUND_FIELDS)
