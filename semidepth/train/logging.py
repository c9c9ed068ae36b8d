"""What a run reports: metrics.jsonl, TensorBoard and a progress bar.

* ``RUN_DIR/metrics.jsonl``: one JSON line per optimiser step, flushed at once:
  ``{"step", "epoch", "lr", "total", "reconstruction", "left_right", "supervised",
  "smoothness", "seconds", "data_s", "forward_s", "loss_s", "backward_s",
  "images_per_s"}`` (the terms not computed in the run's mode are absent). On resume
  the lines after the checkpoint's step (and a line torn by a kill) are dropped first, so
  the file reads as if the run had never stopped. With ``--val-cache``, validation lines
  ``{"step", "val_abs_rel", ..., "val_images", "val_seconds"}`` come between them
  (:mod:`semidepth.train.validate`).
* ``RUN_DIR/tensorboard/``: every ``log_every`` steps the loss terms (``loss/*``), the
  learning rate (``lr``), the throughput and the time split (``time/*``); every
  ``image_every`` steps the left image, its predicted inverse depth and its LiDAR target
  (``images/*``); each validation's metrics (``val/*``). A resumed run purges the events
  after its checkpoint.
* a tqdm bar on stderr with the total loss, the learning rate and images/s (stereo pairs
  per second over all processes).

Only the process of rank 0 logs; the others use :class:`NullLogger`.
"""

from __future__ import annotations

import json
from os import PathLike
from pathlib import Path
from typing import Protocol

import torch
from torch import Tensor

from kitbase.atomic import write_text_atomic

METRICS_NAME = "metrics.jsonl"
TENSORBOARD_DIR = "tensorboard"


class Logger(Protocol):
    """What the training loop calls."""

    def log_step(self, record: dict[str, float | int]) -> None: ...

    def wants_images(self, step: int) -> bool: ...

    def log_images(self, step: int, batch: dict[str, Tensor], rho_left: Tensor) -> None: ...

    def log_validation(self, record: dict[str, float | int]) -> None: ...

    def close(self) -> None: ...


class NullLogger:
    """Logs nothing (processes other than rank 0)."""

    def log_step(self, record: dict[str, float | int]) -> None:
        pass

    def wants_images(self, step: int) -> bool:
        return False

    def log_images(self, step: int, batch: dict[str, Tensor], rho_left: Tensor) -> None:
        pass

    def log_validation(self, record: dict[str, float | int]) -> None:
        pass

    def close(self) -> None:
        pass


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
    """metrics.jsonl + TensorBoard + progress bar of one run (rank 0).

    Args:
        out: the run folder.
        total_steps: steps of the whole run (for the bar).
        start_step: steps already done (0, or a resumed checkpoint's step).
        log_every: TensorBoard scalars every this many steps.
        image_every: TensorBoard images every this many steps.
        tensorboard: write TensorBoard events (needs the ``tensorboard`` package).
        progress: show the bar.
    """

    def __init__(
        self,
        out: str | PathLike,
        *,
        total_steps: int,
        start_step: int = 0,
        log_every: int = 50,
        image_every: int = 500,
        tensorboard: bool = True,
        progress: bool = True,
    ) -> None:
        from kitbase.console import progress_bar

        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.log_every, self.image_every = log_every, image_every
        metrics = self.out / METRICS_NAME
        truncate_metrics(metrics, start_step)
        self._metrics = open(metrics, "a", encoding="utf-8")
        self._writer = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            # Events of steps after the start (left by an interrupted run) are hidden.
            self._writer = SummaryWriter(log_dir=str(self.out / TENSORBOARD_DIR), purge_step=start_step + 1)
        self._bar = progress_bar(
            total=total_steps, initial=start_step, disable=not progress, unit="step", dynamic_ncols=True
        )
        self._rate: float | None = None

    def log_step(self, record: dict[str, float | int]) -> None:
        """Record one step: ``step``, ``epoch``, ``lr``, the loss terms, ``seconds``, the
        phase times (``*_s``) and ``images_per_s``."""
        self._metrics.write(json.dumps(record) + "\n")
        self._metrics.flush()
        rate = float(record["images_per_s"])
        self._rate = rate if self._rate is None else 0.9 * self._rate + 0.1 * rate
        self._bar.set_postfix(
            loss=f"{record['total']:.4g}", lr=f"{record['lr']:.2e}", img_s=f"{self._rate:.1f}", refresh=False
        )
        self._bar.update(1)
        step = int(record["step"])
        if self._writer is not None and (step % self.log_every == 0 or step == 1):
            for name in ("total", "reconstruction", "left_right", "supervised", "smoothness"):
                if name in record:
                    self._writer.add_scalar(f"loss/{name}", record[name], step)
            self._writer.add_scalar("lr", record["lr"], step)
            self._writer.add_scalar("perf/images_per_s", rate, step)
            for key, value in record.items():
                if key.endswith("_s") and key != "images_per_s":
                    self._writer.add_scalar(f"time/{key[:-2]}", value, step)

    def wants_images(self, step: int) -> bool:
        """Whether :meth:`log_images` should be called at ``step``."""
        return self._writer is not None and (step % self.image_every == 0 or step == 1)

    def log_images(self, step: int, batch: dict[str, Tensor], rho_left: Tensor) -> None:
        """Show the first sample: left image (3, H, W), predicted rho (1, H, W), LiDAR target.

        Args:
            step: the step.
            batch: the (augmented) batch the prediction was made on.
            rho_left: (B, 1, H, W) finest-scale prediction of the left view.
        """
        if self._writer is None:
            return
        with torch.no_grad():
            self._writer.add_image("images/left", batch["left"][0].detach().float().cpu().clamp(0, 1), step)
            self._writer.add_image("images/rho_left", _normalised(rho_left[0]), step)
            target = batch["rho_left"][0].masked_fill(~batch["mask_left"][0], 0.0)
            self._writer.add_image("images/lidar_left", _normalised(target), step)

    def log_validation(self, record: dict[str, float | int]) -> None:
        """Record one validation: a metrics.jsonl line and the ``val/*`` TensorBoard scalars.

        Args:
            record: ``step`` and ``val_<metric>`` keys (:mod:`semidepth.train.validate`).
        """
        self._metrics.write(json.dumps(record) + "\n")
        self._metrics.flush()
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
