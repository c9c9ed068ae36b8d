"""The training loop, in three parts that :func:`run` chains.

- **The step** (:class:`TrainStep`): take the next batch (uint8 images and targets, see
  :mod:`semidepth.data.sample`), move it to the device and decode it there
  (:func:`semidepth.data.device.to_device`), augment it on the device (a pure function of
  seed, epoch and sample index), predict the inverse depth of the left and right images in
  one forward pass (the two views concatenated along the batch axis: the network has no
  batch statistics, so this equals two passes and lets DDP see one forward per backward;
  under autocast where the precision says so, in channels-last order where asked),
  compute the loss terms (in float32, outside autocast) and average them over the
  processes (:meth:`TrainStep.forward`); stop if one is not finite; back-propagate and
  step the optimiser (:meth:`TrainStep.backward`).
- **The schedule** (:class:`semidepth.train.schedule.StepSchedule`): the learning rate of
  each step, a pure function of the step; its ``total_steps`` is the run's length.
- **The bookkeeping** (:class:`Bookkeeping`): each step's record (with its time split,
  :mod:`semidepth.train.timing`) and images go to the logger, a checkpoint is written every
  ``checkpoint_every`` steps and after the last, and the ``after_step`` hook (validation)
  runs. A step's record is logged once the next step has synchronised with the device
  (the finiteness check does), so that timing never stalls a GPU; before a checkpoint and
  at the end every pending record is logged first, so metrics.jsonl always reaches the
  checkpoint's step.

Building the model, optimiser, data loader and the rest from a TrainConfig is
:func:`semidepth.train.session.train`'s job; tests and benchmarks may call :func:`run`
with their own parts.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, fields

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

TERMS = tuple(f.name for f in fields(LossTerms) if f.name != "total")  # the loss terms, unweighted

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
class StepSettings:
    """How :class:`TrainStep` computes a step.

    Attributes:
        seed: seeds the augmentation (with the epoch and the sample index).
        augment: the augmentation settings.
        precision: autocast dtype of the forward pass (see :mod:`semidepth.train.precision`;
            give :class:`TrainStep` a GradScaler for fp16).
        channels_last: feed the network channels-last images (the model must be in that
            format too, see :func:`semidepth.train.runtime.prepare_model`).
    """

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
            batch["left"],
            batch["right"],
            rho_left,
            rho_right,
            batch["bf"],
            batch["rho_left"],
            batch["mask_left"],
            batch["rho_right"],
            batch["mask_right"],
            weights=weights,
            formulas=formulas,
        )

    return loss_fn


@dataclass
class StepOutput:
    """What :meth:`TrainStep.forward` leaves for the rest of the step.

    Attributes:
        batch: the augmented batch on the device.
        rho_left: the four (B, 1, H/2^s, W/2^s) float32 predictions of the left view.
        terms: the loss terms (still attached to the graph).
        names: ``"total"`` and the terms computed in this mode, in :data:`TERMS` order.
        values: their values averaged over the processes (floats, in ``names`` order).
        stop: whether a stop was requested in any process.
        pairs: stereo pairs of the step over all processes.
    """

    batch: dict[str, Tensor]
    rho_left: list[Tensor]
    terms: LossTerms
    names: list[str]
    values: list[float]
    stop: bool
    pairs: int

    def check_finite(self, step: int, describe_checkpoint: Callable[[], str]) -> None:
        """Raise :class:`NonFiniteLossError` for the first non-finite term (the terms before the total).

        Args:
            step: the step (1-based) these values belong to.
            describe_checkpoint: names the last good checkpoint.
        """
        pairs = list(zip(self.names, self.values))
        for name, value in pairs[1:] + pairs[:1]:
            if not math.isfinite(value):
                raise NonFiniteLossError(step, name, value, describe_checkpoint())


class TrainStep:
    """One optimiser step on one batch, in two halves with the finiteness check between them.

    Args:
        model: maps (2B, 3, H, W) images to four (2B, 1, H/2^s, W/2^s) inverse depths (a
            DepthNet, possibly in DDP), on ``device``.
        optimizer: its optimiser (the schedule sets its learning rate before each step).
        loss_fn: ``(batch, rho_left, rho_right) -> LossTerms``, e.g. from :func:`make_loss_fn`.
        device: where the batches go.
        settings: seed, augmentation, precision, memory format.
        scaler: gradient scaler for fp16, or None.
        ctx: this process's place in a multi-process job (the loss is averaged over it).
    """

    def __init__(
        self,
        model: nn.Module,
        optimizer: torch.optim.Optimizer,
        loss_fn: LossFn,
        device: torch.device,
        settings: StepSettings = StepSettings(),
        scaler: torch.amp.GradScaler | None = None,
        ctx: DistContext = SINGLE,
    ) -> None:
        self.model, self.optimizer, self.loss_fn, self.device = model, optimizer, loss_fn, device
        self.settings, self.scaler, self.ctx = settings, scaler, ctx
        self._format = torch.channels_last if settings.channels_last else torch.contiguous_format

    def forward(
        self, host_batch: dict[str, Tensor], epoch: int, timer: StepTimer, stop: Callable[[], bool] | None = None
    ) -> StepOutput:
        """Prepare the batch, predict, compute the loss; marks ``prep``, ``forward`` and ``loss``.

        Args:
            host_batch: the collated batch from the loader (released once on the device).
            epoch: its epoch (seeds the augmentation).
            timer: the step's timer.
            stop: polled once, with the loss: the request travels with the loss terms through
                the one synchronisation the step makes, so all processes agree.
        """
        s = self.settings
        params = draw_params(s.augment, s.seed, epoch, host_batch["index"].tolist())
        batch = augment_batch(to_device(host_batch, self.device), params)
        del host_batch
        timer.mark("prep")

        b = batch["left"].shape[0]
        images = torch.cat([batch["left"], batch["right"]]).contiguous(memory_format=self._format)
        with autocast(s.precision, self.device.type):
            rho = self.model(images)
        del images
        rho_left = [r[:b].float() for r in rho]
        rho_right = [r[b:].float() for r in rho]
        del rho
        timer.mark("forward")

        terms = self.loss_fn(batch, rho_left, rho_right)
        names = ["total"] + [n for n in TERMS if getattr(terms, n) is not None]
        stacked = torch.stack([getattr(terms, n).detach().float() for n in names])
        if stop is not None:
            stacked = torch.cat([stacked, stacked.new_tensor([float(stop())])])
        values = mean_over_processes(stacked, self.ctx).tolist()  # synchronises: needed for the check
        stopping = values.pop() > 0 if stop is not None else False
        timer.mark("loss")
        return StepOutput(batch, rho_left, terms, names, values, stopping, b * self.ctx.world_size)

    def backward(self, out: StepOutput, timer: StepTimer) -> None:
        """Back-propagate the total and step the optimiser; marks ``backward`` and ``optimizer``."""
        self.optimizer.zero_grad(set_to_none=True)
        if self.scaler is not None:
            self.scaler.scale(out.terms.total).backward()
            timer.mark("backward")
            self.scaler.step(self.optimizer)
            self.scaler.update()
        else:
            out.terms.total.backward()
            timer.mark("backward")
            self.optimizer.step()
        timer.mark("optimizer")


class DataFeed:
    """The batches of each epoch in the sampler's order, from any position on.

    Args:
        loader: iterates the batches (contract samples, collated) of the epoch and position
            last given to ``sampler.set_epoch`` (a DataLoader over ``sampler`` with drop_last=True).
        sampler: the data order; the feed calls its ``set_epoch`` at each epoch's start.
    """

    def __init__(self, loader: Iterable[dict[str, Tensor]], sampler: ResumableSampler) -> None:
        self.loader, self.sampler = loader, sampler
        self._epoch: int | None = None
        self._batches: Iterator[dict[str, Tensor]] = iter(())

    def next(self, pos: Position, timer: StepTimer) -> dict[str, Tensor]:
        """The batch of the step after ``pos``; marks ``data`` (the wait for the loader)."""
        if pos.epoch != self._epoch:
            self.sampler.set_epoch(pos.epoch, pos.batch_in_epoch)
            self._epoch, self._batches = pos.epoch, iter(self.loader)
        batch = next(self._batches, None)
        if batch is None:
            raise RuntimeError(
                f"epoch {pos.epoch}: the loader ended after batch {pos.batch_in_epoch} of "
                f"{self.sampler.batches_per_epoch}; it must iterate the sampler with drop_last=True"
            )
        timer.mark("data")
        return batch

    def advance(self, pos: Position) -> Position:
        """The position after one more step."""
        batch = pos.batch_in_epoch + 1
        if batch == self.sampler.batches_per_epoch:
            return Position(step=pos.step + 1, epoch=pos.epoch + 1, batch_in_epoch=0)
        return Position(step=pos.step + 1, epoch=pos.epoch, batch_in_epoch=batch)


class Bookkeeping:
    """What happens around the steps: logging, checkpoints and the after-step hook.

    Args:
        checkpoint: called with the position every ``checkpoint_every`` steps, after the
            last one, and at a requested stop.
        checkpoint_every: the checkpoint period in steps.
        logger: receives each step's record and images (default: nothing logged).
        describe_checkpoint: names the last good checkpoint (for the NaN error).
        after_step: called with the position after every step, once it is logged and
            checkpointed (validation during training, :mod:`semidepth.train.validate`).
        start_step: the step the run starts from (its checkpoint is on disk when resuming).
    """

    def __init__(
        self,
        checkpoint: Callable[[Position], None],
        checkpoint_every: int,
        *,
        logger: Logger | None = None,
        describe_checkpoint: Callable[[], str] = lambda: "none",
        after_step: Callable[[Position], None] | None = None,
        start_step: int = 0,
    ) -> None:
        if not isinstance(checkpoint_every, int) or checkpoint_every < 1:
            raise ValueError(f"Bookkeeping.checkpoint_every: expected an int >= 1, got {checkpoint_every!r}")
        self.checkpoint, self.checkpoint_every = checkpoint, checkpoint_every
        self.logger = logger or NullLogger()
        self.describe_checkpoint, self.after_step = describe_checkpoint, after_step
        self._pending: list[tuple[dict, StepTimer]] = []
        self._checkpointed = start_step

    def flush(self) -> None:
        """Log the pending records, their time split complete now (the device has synchronised since)."""
        for record, timer in self._pending:
            record.update(timer.split())
            seconds = timer.host_seconds
            record["seconds"] = seconds
            record["images_per_s"] = record.pop("_pairs") / max(seconds, 1e-9)
            self.logger.log_step(record)
        self._pending.clear()

    def record(self, pos: Position, epoch: int, lr: float, out: StepOutput, timer: StepTimer) -> None:
        """Keep the record of the step that led to ``pos`` (logged at the next flush); log its images if due."""
        record: dict[str, float | int] = {"step": pos.step, "epoch": epoch, "lr": lr}
        record.update(zip(out.names, out.values))
        record["_pairs"] = out.pairs
        self._pending.append((record, timer))
        if self.logger.wants_images(pos.step):
            self.logger.log_images(pos.step, out.batch, out.rho_left[0])

    def end_of_step(self, pos: Position, last: bool, stopping: bool) -> None:
        """Checkpoint when due (every ``checkpoint_every`` steps, the ``last`` one, a stop), run the hook."""
        if pos.step % self.checkpoint_every == 0 or last:
            self.flush()
            self.checkpoint(pos)
            self._checkpointed = pos.step
        if self.after_step is not None:
            self.flush()  # its record (e.g. a validation) comes after this step's
            self.after_step(pos)
        if stopping:
            self.flush()
            if self._checkpointed != pos.step:
                self.checkpoint(pos)
                self._checkpointed = pos.step


def run(
    step: TrainStep,
    feed: DataFeed,
    schedule: StepSchedule,
    books: Bookkeeping,
    *,
    start: Position = Position(),
    stop: Callable[[], bool] | None = None,
) -> Position:
    """Train from ``start`` until ``schedule.total_steps`` steps are done, or ``stop`` asks.

    Args:
        step: computes each step.
        feed: the batches.
        schedule: the learning rate of each step; its ``total_steps`` is the run's length.
        books: logging, checkpoints, the after-step hook.
        start: where to begin (a resumed checkpoint's position).
        stop: polled once a step, with the loss (and averaged over the processes with it,
            so that all stop after the same step); when it said True in any process, the
            step is finished, checkpointed, and :func:`run` returns
            (:mod:`semidepth.train.interrupt`).

    Returns:
        The final position (before ``schedule.total_steps`` when ``stop`` asked).

    Raises:
        NonFiniteLossError: a loss term became NaN or infinite (nothing of that step applied).
    """
    total, pos = schedule.total_steps, start
    step.model.train()
    while pos.step < total:
        timer = StepTimer(step.device)
        out = step.forward(feed.next(pos, timer), pos.epoch, timer, stop)
        books.flush()  # the previous step's events are complete now
        out.check_finite(pos.step + 1, books.describe_checkpoint)
        lr = schedule.apply(step.optimizer, pos.step)
        step.backward(out, timer)
        epoch, pos = pos.epoch, feed.advance(pos)
        books.record(pos, epoch, lr, out, timer)
        stopping = out.stop
        del out  # the step's batch, predictions and graph, before a checkpoint or a validation
        books.end_of_step(pos, last=pos.step == total, stopping=stopping)
        if stopping:
            return pos
    books.flush()
    return pos
