"""The training loop: :func:`run` chains the step (:class:`TrainStep`), the learning rate
(:class:`StepSchedule`, a pure function of the step) and the bookkeeping (:class:`Bookkeeping`).

Both views go through the network in one forward pass, concatenated on the batch axis (it has no
batch statistics, and DDP sees one forward per backward); the loss is computed in float32. A step's
record is logged once the next step has synchronised with the device, so timing never stalls a
GPU; every pending record is logged before a checkpoint, so metrics.jsonl reaches its step.
"""

from __future__ import annotations

import bisect
import json
import math
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import KW_ONLY, asdict, dataclass, field, fields
from os import PathLike
from pathlib import Path

import torch
from torch import Tensor, nn

from kitbase.atomic import write_text_atomic
from semidepth.data.device import to_device
from semidepth.losses.recipes import PAPER, LossFormulas
from semidepth.losses.total import LidarTargets, LossTerms, LossWeights, total_loss
from semidepth.train.config import AugmentConfig, TrainConfig
from semidepth.train.data import ResumableSampler, augment_batch, draw_params
from semidepth.train.runtime import FP32, SINGLE, DistContext, Precision, autocast, mean_over_processes


@dataclass(frozen=True)
class Position:
    """Where a run stands: steps done, and the epoch and batch the next step takes."""

    step: int = 0
    epoch: int = 0
    batch_in_epoch: int = 0


TERMS = tuple(f.name for f in fields(LossTerms) if f.name != "total")  # the loss terms, unweighted

LossFn = Callable[[dict[str, Tensor], Sequence[Tensor], Sequence[Tensor]], LossTerms]


class NonFiniteLossError(RuntimeError):
    """A loss term (``term``, or ``"total"`` if only the sum overflowed) of ``step`` (1-based) became NaN
    or infinite; the run stopped before applying that step. ``checkpoint`` names the last good one."""

    def __init__(self, step: int, term: str, value: float, checkpoint: str) -> None:
        self.step, self.term, self.value, self.checkpoint = step, term, value, checkpoint
        super().__init__(
            f"step {step}: loss term '{term}' is {value} (not finite); training stopped before applying this step. "
            f"Last good checkpoint: {checkpoint}"
        )


@dataclass(frozen=True)
class StepSettings:
    """How :class:`TrainStep` computes a step: the augmentation's seed and settings, the forward
    pass's precision (fp16 needs a GradScaler) and memory format (the model's must match)."""

    seed: int = 0
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    precision: Precision = FP32
    channels_last: bool = False


def make_loss_fn(weights: LossWeights, formulas: LossFormulas = PAPER.formulas) -> LossFn:
    """``loss_fn(batch, rho_left, rho_right) -> LossTerms``, the SemiDepth loss with fixed weights and
    formulas; ``rho_left`` / ``rho_right`` are the per-scale (B, 1, H_s, W_s) predictions."""

    def loss_fn(batch: dict[str, Tensor], rho_left: Sequence[Tensor], rho_right: Sequence[Tensor]) -> LossTerms:
        lidar = LidarTargets(batch["rho_left"], batch["mask_left"], batch["rho_right"], batch["mask_right"])
        return total_loss(batch["left"], batch["right"], rho_left, rho_right, batch["bf"], lidar, weights, formulas)

    return loss_fn


@dataclass
class StepOutput:
    """What :meth:`TrainStep.forward` leaves for the rest of the step: ``names``, ``"total"`` and the
    terms computed (:data:`TERMS` order), with ``values`` averaged over the processes; ``pairs``:
    the stereo pairs of the step over all processes."""

    batch: dict[str, Tensor]
    rho_left: list[Tensor]
    terms: LossTerms
    names: list[str]
    values: list[float]
    stop: bool
    pairs: int

    def check_finite(self, step: int, describe_checkpoint: Callable[[], str]) -> None:
        """Raise :class:`NonFiniteLossError` for the first non-finite term (the terms before the total)."""
        pairs = list(zip(self.names, self.values))
        for name, value in pairs[1:] + pairs[:1]:
            if not math.isfinite(value):
                raise NonFiniteLossError(step, name, value, describe_checkpoint())


@dataclass
class TrainStep:
    """One optimiser step on one batch, in two halves with the finiteness check between them.

    ``model`` maps (2B, 3, H, W) images to four (2B, 1, H/2^s, W/2^s) inverse depths (a DepthNet,
    possibly in DDP) on ``device``; ``loss_fn`` is :func:`make_loss_fn`'s; ``scaler``: fp16's
    GradScaler; the loss is averaged over ``ctx``'s processes.
    """

    model: nn.Module
    optimizer: torch.optim.Optimizer
    loss_fn: LossFn
    device: torch.device
    settings: StepSettings = StepSettings()
    scaler: torch.amp.GradScaler | None = None
    ctx: DistContext = SINGLE

    def forward(
        self, host_batch: dict[str, Tensor], epoch: int, timer: StepTimer, stop: Callable[[], bool] | None = None
    ) -> StepOutput:
        """Prepare the batch, predict, compute the loss (marks ``prep``, ``forward``, ``loss``). ``stop`` is
        polled once and travels with the loss through the step's one synchronisation, so all processes agree."""
        s = self.settings
        params = draw_params(s.augment, s.seed, epoch, host_batch["index"].tolist())
        batch = augment_batch(to_device(host_batch, self.device), params)
        del host_batch
        timer.mark("prep")

        b = batch["left"].shape[0]
        layout = torch.channels_last if s.channels_last else torch.contiguous_format
        images = torch.cat([batch["left"], batch["right"]]).contiguous(memory_format=layout)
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
        (out.terms.total if self.scaler is None else self.scaler.scale(out.terms.total)).backward()
        timer.mark("backward")
        if self.scaler is None:
            self.optimizer.step()
        else:
            self.scaler.step(self.optimizer)
            self.scaler.update()
        timer.mark("optimizer")


class DataFeed:
    """The batches of each epoch in the sampler's order, from any position on. ``loader`` iterates
    the epoch and position last given to ``sampler.set_epoch`` (a DataLoader with drop_last=True)."""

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
        ends = pos.batch_in_epoch + 1 == self.sampler.batches_per_epoch
        return Position(pos.step + 1, pos.epoch + ends, 0 if ends else pos.batch_in_epoch + 1)


@dataclass
class Bookkeeping:
    """What happens around the steps: logging, checkpoints and the after-step hook.

    ``checkpoint(position)`` is called every ``checkpoint_every`` steps, after the last one and at a
    requested stop; ``describe_checkpoint`` names the last good one (for the NaN error);
    ``after_step(position)`` runs after every step, once it is logged and checkpointed (validation);
    ``start_step``: the step the run starts from (its checkpoint is on disk when resuming); no
    ``logger``: nothing is logged (processes other than rank 0).
    """

    checkpoint: Callable[[Position], None]
    checkpoint_every: int
    _: KW_ONLY
    logger: RunLogger | None = None
    describe_checkpoint: Callable[[], str] = lambda: "none"
    after_step: Callable[[Position], None] | None = None
    start_step: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.checkpoint_every, int) or self.checkpoint_every < 1:
            raise ValueError(f"Bookkeeping.checkpoint_every: expected an int >= 1, got {self.checkpoint_every!r}")
        self._pending: list[tuple[dict, StepTimer]] = []
        self._checkpointed = self.start_step

    def flush(self) -> None:
        """Log the pending records, their time split complete now (the device has synchronised since)."""
        for record, timer in self._pending:
            record.update(timer.split())
            record["seconds"] = timer.host_seconds
            record["images_per_s"] = record.pop("_pairs") / max(timer.host_seconds, 1e-9)
            if self.logger is not None:
                self.logger.log_step(record)
        self._pending.clear()

    def record(self, pos: Position, epoch: int, lr: float, out: StepOutput, timer: StepTimer) -> None:
        """Keep the record of the step that led to ``pos`` (logged at the next flush); log its images if due."""
        record: dict[str, float | int] = {"step": pos.step, "epoch": epoch, "lr": lr}
        record.update(zip(out.names, out.values))
        record["_pairs"] = out.pairs
        self._pending.append((record, timer))
        if self.logger is not None and self.logger.wants_images(pos.step):
            self.logger.log_images(pos.step, out.batch, out.rho_left[0])

    def _checkpoint(self, pos: Position) -> None:
        self.flush()
        self.checkpoint(pos)
        self._checkpointed = pos.step

    def end_of_step(self, pos: Position, last: bool, stopping: bool) -> None:
        """Checkpoint when due (every ``checkpoint_every`` steps, the ``last`` one, a stop), run the hook."""
        if pos.step % self.checkpoint_every == 0 or last:
            self._checkpoint(pos)
        if self.after_step is not None:
            self.flush()  # its record (e.g. a validation) comes after this step's
            self.after_step(pos)
        if stopping:
            self.flush()
            if self._checkpointed != pos.step:
                self._checkpoint(pos)


def run(
    step: TrainStep,
    feed: DataFeed,
    schedule: StepSchedule,
    books: Bookkeeping,
    *,
    start: Position = Position(),
    stop: Callable[[], bool] | None = None,
) -> Position:
    """Train from ``start`` until ``schedule.total_steps`` steps are done, or ``stop`` asks (a stopped
    step is finished and checkpointed); returns the final position. NonFiniteLossError: a loss term
    became NaN or infinite (nothing of that step applied)."""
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


@dataclass(frozen=True)
class StepSchedule:
    """Piecewise-constant learning rate: ``base_lr``, multiplied by ``gamma`` once more as the completed
    steps reach each of the increasing ``boundaries``; ``total_steps`` is the run's length."""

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
        """Boundaries at ``round(fraction * total_steps)`` for each of the increasing ``fractions`` in (0, 1)."""
        if total_steps < 1:
            raise ValueError(f"total_steps: expected >= 1, got {total_steps}")
        # floor(x + 0.5): 0.6 * 25 * n is 15 n up to rounding, whichever way the float falls.
        boundaries = tuple(int(math.floor(f * total_steps + 0.5)) for f in fractions)
        return cls(float(base_lr), boundaries, float(gamma), int(total_steps))

    def lr(self, step: int) -> float:
        """The learning rate of the optimiser step taken after ``step`` completed steps (0-based)."""
        return self.base_lr * self.gamma ** bisect.bisect_right(self.boundaries, step)

    def apply(self, optimizer: torch.optim.Optimizer, step: int) -> float:
        """Set every parameter group's ``lr`` to :meth:`lr`; returns it."""
        lr = self.lr(step)
        for group in optimizer.param_groups:
            group["lr"] = lr
        return lr

    def state_dict(self) -> dict:
        return {**asdict(self), "boundaries": list(self.boundaries)}

    @classmethod
    def from_state_dict(cls, s: dict) -> StepSchedule:
        return cls(float(s["base_lr"]), tuple(s["boundaries"]), float(s["gamma"]), int(s["total_steps"]))


PHASES = ("data", "prep", "forward", "loss", "backward", "optimizer")


class StepTimer:
    """The marks of one step's :data:`PHASES`, timed with CUDA events on CUDA (without stalling the GPU)."""

    def __init__(self, device: torch.device) -> None:
        self._cuda = device.type == "cuda"
        self._host: list[float] = []
        self._events: list[torch.cuda.Event] = []
        self._names: list[str] = []
        self._stamp()

    def _stamp(self) -> None:
        self._host.append(time.perf_counter())
        if self._cuda:
            self._events.append(torch.cuda.Event(enable_timing=True))
            self._events[-1].record()

    def mark(self, phase: str) -> None:
        """End ``phase`` (the next name of :data:`PHASES`)."""
        expected = PHASES[len(self._names)] if len(self._names) < len(PHASES) else None
        if phase != expected:
            raise ValueError(f"StepTimer.mark: expected phase {expected!r}, got {phase!r}")
        self._names.append(phase)
        self._stamp()

    @property
    def host_seconds(self) -> float:
        return self._host[-1] - self._host[0]

    def split(self) -> dict[str, float]:
        """``{"<phase>_s": seconds}`` for every marked phase (waits for the step's last event on CUDA)."""
        if self._cuda:
            self._events[-1].synchronize()
        return {
            f"{name}_s": self._events[k].elapsed_time(self._events[k + 1]) / 1000.0
            if self._cuda and name != "data"
            else self._host[k + 1] - self._host[k]
            for k, name in enumerate(self._names)
        }


METRICS_NAME = "metrics.jsonl"
TENSORBOARD_DIR = "tensorboard"


def read_metrics(path: str | PathLike) -> list[dict]:
    """The records of a metrics.jsonl, skipping a torn (unparsable) line."""
    records = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return records


def truncate_metrics(path: str | PathLike, last_step: int) -> None:
    """Keep only the records with ``step <= last_step`` (rewritten atomically; no file: nothing to do)."""
    path = Path(path)
    if not path.exists():
        return
    kept = [r for r in read_metrics(path) if isinstance(r.get("step"), int) and r["step"] <= last_step]
    write_text_atomic(path, "".join(json.dumps(r) + "\n" for r in kept), durable=True)


def _normalised(x: Tensor) -> Tensor:
    """(1, H, W) map scaled to [0, 1] by its maximum (for display)."""
    x = x.detach().float().cpu()
    return (x / x.max().clamp(min=1e-12)).clamp(0, 1)


class RunLogger:
    """metrics.jsonl (kept up to ``start_step``), TensorBoard (scalars every ``config.log_every`` steps,
    images every ``config.image_every``) and the progress bar of the run in ``config.out`` (rank 0)."""

    def __init__(self, config: TrainConfig, total_steps: int, start_step: int, tensorboard: bool) -> None:
        from kitbase.console import progress_bar

        self.out = Path(config.out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.log_every, self.image_every = config.log_every, config.image_every
        metrics = self.out / METRICS_NAME
        truncate_metrics(metrics, start_step)
        self._metrics = open(metrics, "a", encoding="utf-8")
        self._writer = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            # Events of steps after the start (left by an interrupted run) are hidden.
            self._writer = SummaryWriter(log_dir=str(self.out / TENSORBOARD_DIR), purge_step=start_step + 1)
        self._bar = progress_bar(
            total=total_steps, initial=start_step, disable=not config.progress, unit="step", dynamic_ncols=True
        )
        self._rate: float | None = None

    def _write(self, record: dict) -> None:
        self._metrics.write(json.dumps(record) + "\n")
        self._metrics.flush()

    def log_step(self, record: dict[str, float | int]) -> None:
        """One step: ``step``, ``epoch``, ``lr``, the loss terms, ``seconds``, ``*_s`` and ``images_per_s``."""
        self._write(record)
        rate = float(record["images_per_s"])
        self._rate = rate if self._rate is None else 0.9 * self._rate + 0.1 * rate
        self._bar.set_postfix(
            loss=f"{record['total']:.4g}", lr=f"{record['lr']:.2e}", img_s=f"{self._rate:.1f}", refresh=False
        )
        self._bar.update(1)
        step = int(record["step"])
        if self._writer is not None and (step % self.log_every == 0 or step == 1):
            scalars = {f"loss/{name}": record[name] for name in ("total", *TERMS) if name in record}
            scalars |= {"lr": record["lr"], "perf/images_per_s": rate}
            scalars |= {f"time/{k[:-2]}": v for k, v in record.items() if k.endswith("_s") and k != "images_per_s"}
            for tag, value in scalars.items():
                self._writer.add_scalar(tag, value, step)

    def wants_images(self, step: int) -> bool:
        return self._writer is not None and (step % self.image_every == 0 or step == 1)

    def log_images(self, step: int, batch: dict[str, Tensor], rho_left: Tensor) -> None:
        """The first sample's left image, predicted rho (``rho_left``: (B, 1, H, W), finest) and LiDAR target."""
        if self._writer is None:
            return
        with torch.no_grad():
            self._writer.add_image("images/left", batch["left"][0].detach().float().cpu().clamp(0, 1), step)
            self._writer.add_image("images/rho_left", _normalised(rho_left[0]), step)
            target = batch["rho_left"][0].masked_fill(~batch["mask_left"][0], 0.0)
            self._writer.add_image("images/lidar_left", _normalised(target), step)

    def log_validation(self, record: dict[str, float | int]) -> None:
        """One validation (``step`` and ``val_*`` keys): a metrics.jsonl line and ``val/*`` scalars."""
        self._write(record)
        if self._writer is not None:
            for key, value in record.items():
                # NaN (no target in the crop) and the protocol's sentence are not plotted
                if key.startswith("val_") and isinstance(value, (int, float)) and value == value:
                    self._writer.add_scalar(f"val/{key[4:]}", value, int(record["step"]))
            self._writer.flush()
        if not self._bar.disable:
            self._bar.write(
                f"step {record['step']}: held-out abs_rel {record.get('val_abs_rel', float('nan')):.4f} "
                f"rmse {record.get('val_rmse', float('nan')):.3f} a1 {record.get('val_a1', float('nan')):.3f} "
                f"(at the training size against the cache's targets: not semidepth evaluate's protocol)"
            )

    def close(self) -> None:
        self._bar.close()
        self._metrics.close()
        if self._writer is not None:
            self._writer.close()
