"""The training loop: :func:`run` takes everything it works with as arguments.

One step: take the next batch (uint8 images and targets, see :mod:`semidepth.data.sample`),
move it to the device and decode it there (:func:`semidepth.data.device.to_device`),
augment it on the device (a pure function of seed, epoch and sample index), set the
learning rate of the step, predict the inverse depth of the left and right images in one
forward pass (the two views concatenated along the batch axis: the network has no batch
statistics, so this equals two passes and lets DDP see one forward per backward; under
autocast where the precision says so, in channels-last order where asked), compute the
loss terms (in float32, outside autocast), average them over the processes, stop if one
is not finite, back-propagate and step the optimiser. Then log (with the step's time
split, :mod:`semidepth.train.timing`), and checkpoint every ``checkpoint_every`` steps
and after the last.

A step's record is logged once the next step has synchronised with the device (the
finiteness check does), so that timing never stalls a GPU; before a checkpoint and at
the end every pending record is logged first, so metrics.jsonl always reaches the
checkpoint's step.

Building the model, optimiser, data loader and the rest from a TrainConfig is
:func:`semidepth.train.session.train`'s job; tests and benchmarks may call :func:`run`
with their own parts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

import torch
from torch import Tensor, nn

from semidepth.data.device import to_device
from semidepth.losses.recipes import PAPER, LossFormulas
from semidepth.losses.total import LossTerms, LossWeights, total_loss
from semidepth.train.augment import augment_batch, draw_params
from semidepth.train.checkpoint import Position
from semidepth.train.config import AugmentConfig
from semidepth.train.distributed import SINGLE, DistContext, mean_over_processes
from semidepth.train.logging import Logger, NullLogger
from semidepth.train.precision import FP32, Precision, autocast
from semidepth.train.sampler import ResumableSampler
from semidepth.train.schedule import StepSchedule
from semidepth.train.timing import StepTimer

TERMS = ("reconstruction", "left_right", "supervised", "smoothness")

LossFn = Callable[[dict[str, Tensor], Sequence[Tensor], Sequence[Tensor]], LossTerms]


class NonFiniteLossError(RuntimeError):
    """A loss term became NaN or infinite; the run stopped before applying that step.

    Attributes:
        step: the step (1-based) whose loss was not finite.
        term: the first bad term (``"total"`` if only the sum overflowed).
        value: its value.
        checkpoint: description of the last good checkpoint.
    """

    def __init__(self, step: int, term: str, value: float, checkpoint: str) -> None:
        self.step, self.term, self.value, self.checkpoint = step, term, value, checkpoint
        super().__init__(
            f"step {step}: loss term '{term}' is {value} (not finite); training stopped before applying this step. "
            f"Last good checkpoint: {checkpoint}"
        )


@dataclass(frozen=True)
class LoopSettings:
    """How :func:`run` steps.

    Attributes:
        total_steps: stop when this many steps are done.
        checkpoint_every: checkpoint every this many steps (and after the last).
        seed: seeds the augmentation (with the epoch and the sample index).
        augment: the augmentation settings.
        precision: autocast dtype of the forward pass (see :mod:`semidepth.train.precision`;
            pass a GradScaler to :func:`run` for fp16).
        channels_last: feed the network channels-last images (the model must be in that
            format too, see :func:`semidepth.train.runtime.prepare_model`).
    """

    total_steps: int
    checkpoint_every: int
    seed: int = 0
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    precision: Precision = FP32
    channels_last: bool = False


def make_loss_fn(weights: LossWeights, formulas: LossFormulas = PAPER.formulas) -> LossFn:
    """The SemiDepth loss of a batch with fixed weights and formulas (see :func:`semidepth.losses.total_loss`).

    Returns:
        ``loss_fn(batch, rho_left, rho_right) -> LossTerms`` with ``rho_left`` /
        ``rho_right`` the per-scale (B, 1, H_s, W_s) predictions.
    """

    def loss_fn(batch: dict[str, Tensor], rho_left: Sequence[Tensor], rho_right: Sequence[Tensor]) -> LossTerms:
        return total_loss(
            batch["left"], batch["right"], rho_left, rho_right, batch["bf"],
            batch["rho_left"], batch["mask_left"], batch["rho_right"], batch["mask_right"], weights=weights,
            formulas=formulas,
        )

    return loss_fn


def _advance(pos: Position, batches_per_epoch: int) -> Position:
    batch = pos.batch_in_epoch + 1
    if batch == batches_per_epoch:
        return Position(step=pos.step + 1, epoch=pos.epoch + 1, batch_in_epoch=0)
    return Position(step=pos.step + 1, epoch=pos.epoch, batch_in_epoch=batch)


def _first_bad(names: Sequence[str], values: Sequence[float]) -> tuple[str, float] | None:
    """The first non-finite (name, value), terms before the total."""
    pairs = list(zip(names, values))
    for name, value in pairs[1:] + pairs[:1]:
        if not math.isfinite(value):
            return name, value
    return None


def run(
    *,
    model: nn.Module,
    optimizer: torch.optim.Optimizer,
    loader: Iterable[dict[str, Tensor]],
    sampler: ResumableSampler,
    loss_fn: LossFn,
    schedule: StepSchedule,
    settings: LoopSettings,
    device: torch.device,
    checkpoint: Callable[[Position], None],
    describe_checkpoint: Callable[[], str] = lambda: "none",
    logger: Logger | None = None,
    start: Position = Position(),
    scaler: torch.amp.GradScaler | None = None,
    ctx: DistContext = SINGLE,
    after_step: Callable[[Position], None] | None = None,
    stop: Callable[[], bool] | None = None,
) -> Position:
    """Train from ``start`` until ``settings.total_steps`` steps are done, or ``stop`` asks.

    Args:
        model: maps (2B, 3, H, W) images to four (2B, 1, H/2^s, W/2^s) inverse depths
            (a DepthNet, possibly in DDP), on ``device``.
        optimizer: its optimiser.
        loader: iterates the batches (contract samples, collated) of the epoch and position
            last given to ``sampler.set_epoch`` (a DataLoader over ``sampler`` with drop_last=True).
        sampler: the data order; :func:`run` calls its ``set_epoch``.
        loss_fn: ``(batch, rho_left, rho_right) -> LossTerms``, e.g. from :func:`make_loss_fn`.
        schedule: the learning rate of each step.
        settings: steps, checkpoint period, seed, augmentation, precision, memory format.
        device: where the batches go.
        checkpoint: called with the position after every ``checkpoint_every`` steps and
            after the last one.
        describe_checkpoint: names the last good checkpoint (for the NaN error).
        logger: receives each step's record and images (default: nothing logged).
        start: where to begin (a resumed checkpoint's position).
        scaler: gradient scaler for fp16, or None.
        ctx: this process's place in a multi-process job.
        after_step: called with the position after every step, once it is logged and
            checkpointed (validation during training, :mod:`semidepth.train.validate`).
        stop: polled once a step, with the loss (and averaged over the processes with it,
            so that all stop after the same step); when it said True in any process, the
            step is finished, checkpointed, and :func:`run` returns
            (:mod:`semidepth.train.interrupt`).

    Returns:
        The final position (before ``settings.total_steps`` when ``stop`` asked).

    Raises:
        NonFiniteLossError: a loss term became NaN or infinite (nothing of that step applied).
    """
    logger = logger or NullLogger()
    per_epoch = sampler.batches_per_epoch
    pos = start
    model.train()
    fmt = torch.channels_last if settings.channels_last else torch.contiguous_format
    pending: list[tuple[dict, StepTimer]] = []
    stopping, checkpointed = False, start.step

    def flush() -> None:
        for record, timer in pending:
            split = timer.split()
            record.update(split)
            seconds = timer.host_seconds
            record["seconds"] = seconds
            record["images_per_s"] = record.pop("_pairs") / max(seconds, 1e-9)
            logger.log_step(record)
        pending.clear()

    while pos.step < settings.total_steps:
        sampler.set_epoch(pos.epoch, pos.batch_in_epoch)
        epoch = pos.epoch
        batches = iter(loader)
        while pos.step < settings.total_steps and pos.epoch == epoch:
            timer = StepTimer(device)
            host_batch = next(batches, None)
            if host_batch is None:
                raise RuntimeError(
                    f"epoch {epoch}: the loader ended after batch {pos.batch_in_epoch} of {per_epoch}; "
                    "it must iterate the sampler with drop_last=True"
                )
            timer.mark("data")
            params = draw_params(settings.augment, settings.seed, epoch, host_batch["index"].tolist())
            batch = augment_batch(to_device(host_batch, device), params)
            del host_batch
            timer.mark("prep")

            lr = schedule.apply(optimizer, pos.step)
            b = batch["left"].shape[0]
            images = torch.cat([batch["left"], batch["right"]]).contiguous(memory_format=fmt)
            with autocast(settings.precision, device.type):
                rho = model(images)
            rho_left = [r[:b].float() for r in rho]
            rho_right = [r[b:].float() for r in rho]
            timer.mark("forward")

            terms = loss_fn(batch, rho_left, rho_right)
            names = ["total"] + [n for n in TERMS if getattr(terms, n) is not None]
            stacked = torch.stack([getattr(terms, n).detach().float() for n in names])
            if stop is not None:  # the request travels with the loss: no extra synchronisation
                stacked = torch.cat([stacked, stacked.new_tensor([float(stop())])])
            values = mean_over_processes(stacked, ctx).tolist()  # synchronises: needed for the check
            if stop is not None:
                stopping = values.pop() > 0
            timer.mark("loss")
            flush()  # the previous step's events are complete now
            bad = _first_bad(names, values)
            if bad is not None:
                raise NonFiniteLossError(pos.step + 1, bad[0], bad[1], describe_checkpoint())

            optimizer.zero_grad(set_to_none=True)
            if scaler is not None:
                scaler.scale(terms.total).backward()
                timer.mark("backward")
                scaler.step(optimizer)
                scaler.update()
            else:
                terms.total.backward()
                timer.mark("backward")
                optimizer.step()
            timer.mark("optimizer")

            pos = _advance(pos, per_epoch)
            record: dict[str, float | int] = {"step": pos.step, "epoch": epoch, "lr": lr}
            record.update(zip(names, values))
            record["_pairs"] = b * ctx.world_size
            pending.append((record, timer))
            if logger.wants_images(pos.step):
                logger.log_images(pos.step, batch, rho_left[0])
            del rho, rho_left, rho_right, terms, images
            if pos.step % settings.checkpoint_every == 0 or pos.step == settings.total_steps:
                flush()
                checkpoint(pos)
                checkpointed = pos.step
            if after_step is not None:
                flush()  # its record (e.g. a validation) comes after this step's
                after_step(pos)
            if stopping:
                flush()
                if checkpointed != pos.step:
                    checkpoint(pos)
                return pos
    flush()
    return pos
