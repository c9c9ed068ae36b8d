"""Assemble a training run from a TrainConfig and a Dataset, then hand it to :func:`loop.run`.

:func:`train` is the one place where the config turns into parts; at the end it writes
``RUN_DIR/depth_net.pt``, the model file the checkpoints embed. Rank 0 holds ``RUN_DIR/.train.lock``
(:mod:`kitbase.run_lock`): a second run on the folder is refused, a killed run's lock taken over.
A run's marker is its checkpoint: a new run is refused in a folder with one (a folder without one
is started again), ``--resume`` without one; everything that can refuse a run is checked before
anything is written, so a failed start leaves nothing. SIGINT / SIGTERM finish and checkpoint the
step, and :class:`TrainingInterrupted` names the ``--resume`` command.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import torch
from torch.utils.data import BatchSampler, DataLoader, Dataset

from kitbase.atomic import write_text_atomic
from kitbase.errors import KittiFormatError
from kitbase.lifetime import WorkerStart
from kitbase.run_lock import run_lock
from semidepth.data.sample import IndexBatches, check_sample
from semidepth.device import resolve_device
from semidepth.losses.recipes import LossFormulas
from semidepth.losses.total import LossWeights, effective_weights
from semidepth.models.depth_net import DepthNet
from semidepth.train import checkpoint, loop, runtime
from semidepth.train.checkpoint import CHECKPOINT_NAME, Checkpointer, Position, StartingWeights
from semidepth.train.config import RESUMABLE, TrainConfig, check_target_resize
from semidepth.train.data import ResizedDataset, ResumableSampler
from semidepth.train.runtime import DistContext, StopRequest, TrainingInterrupted, init_distributed
from semidepth.train.validate import make_validator

CONFIG_NAME = "config.json"
MODEL_NAME = "depth_net.pt"
LOCK_NAME = ".train.lock"  # held by the run writing the folder (kitbase.run_lock)
SERVED_FROM = "served_from"  # config.json: the samples' own size, where the run resizes them on loading


@dataclass(frozen=True)
class TrainResult:
    """A finished run: its final position and length, its files, the step it was resumed from (None
    for a fresh run) and the trained network (this process's copy, outside DDP, in train mode)."""

    position: Position
    total_steps: int
    run_dir: Path
    checkpoint: Path
    model: Path
    resumed_from: int | None
    net: DepthNet


def write_config(config: TrainConfig, served_from: tuple[int, int] | None = None) -> Path:
    """Write ``config.json`` atomically; ``served_from``: the samples' own (height, width) when the run
    resizes them on loading (:data:`SERVED_FROM`)."""
    path = config.out / CONFIG_NAME
    record = config.to_dict()
    if served_from is not None:
        record[SERVED_FROM] = {"height": served_from[0], "width": served_from[1]}
    write_text_atomic(path, json.dumps(record, indent=2) + "\n", durable=True)
    return path


def read_config(run_dir: str | os.PathLike) -> TrainConfig:
    """The TrainConfig of an existing run folder, with ``out`` set to that folder."""
    run_dir = Path(run_dir)
    path = run_dir / CONFIG_NAME
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file; {run_dir} is not a run folder written by `semidepth train`")
    data = json.loads(path.read_text(encoding="utf-8"))
    data.pop(SERVED_FROM, None)  # a fact of the run's data, not a setting
    data["out"] = str(run_dir)
    return TrainConfig.from_dict(data)


@dataclass(frozen=True)
class CacheFacts:
    """What a run needs of its cache file, read once: the rule its targets were resized with, and what
    the model file records of it (None on ranks other than 0, which write no model file)."""

    target_resize: str | None = None
    identity: dict | None = None


def cache_facts(path: Path | None, dataset: Dataset, identity: bool) -> CacheFacts:
    """:class:`CacheFacts` of the cache file at ``path`` (no file: none). The identity: the path, the
    cache's own record and a BLAKE2b-128 digest of its per-sample checksums (it changes with any sample)."""
    if path is None or not path.is_file():
        return CacheFacts()
    rule = getattr(dataset, "target_resize", None) if getattr(dataset, "path", None) == path else None
    from kittiprep.cache.file import open_cache, read_attributes

    if not identity:
        rule = rule or read_attributes(path, structure=False).target_resize
        if not rule:  # every cache of this schema records it; guessing a rule would train on the wrong targets
            raise KittiFormatError(path, "root attribute 'target_resize' is missing; rebuild it with `kittiprep cache`")
        return CacheFacts(rule)
    with open_cache(path) as cache:
        a = cache.attrs
        digest = hashlib.blake2b(cache.checksums().tobytes(), digest_size=16).hexdigest()
        record = {"path": str(path.resolve()), "build_key": a.build_key, "samples": a.n_samples}
        record |= {"height": a.height, "width": a.width, "source": a.source, "target_resize": a.target_resize}
        return CacheFacts(rule or a.target_resize, record | {"checksums_blake2b": digest})


def loss_weights(config: TrainConfig) -> LossWeights:
    """The loss weights of a run: the paper's, with its LiDAR weight, mode and ``use_lr``."""
    return effective_weights(LossWeights(supervised=config.lidar_weight), config.mode, config.use_lr)


def loss_formulas(config: TrainConfig) -> LossFormulas:
    return LossFormulas(census=config.census, smoothness=config.smoothness, supervision=config.supervision)


def _sized(dataset: Dataset, config: TrainConfig, announce: bool) -> Dataset:
    """The dataset at the training resolution, checked against the contract; samples of another size
    are resized on loading, said in one line (``announce``) and recorded in ``config.json``."""
    first = dataset[0]
    size = tuple(first["left"].shape[-2:])
    if size != (config.height, config.width):
        dataset = ResizedDataset(dataset, config.height, config.width, source_size=size)
        if announce:
            how = "upsampled" if config.height * config.width > size[0] * size[1] else "downsampled"
            print(
                f"semidepth train: the samples are {size[0]}x{size[1]}, the run trains at "
                f"{config.height}x{config.width}: each is {how} on loading (images by area, targets by the "
                f"{dataset.target_resize} rule, bf with the width); {config.out / CONFIG_NAME} records it "
                f"({SERVED_FROM})",
                flush=True,
            )
        first = dataset[0]
    check_sample(first, config.height, config.width)
    return dataset


def train(
    config: TrainConfig,
    dataset: Dataset,
    *,
    resume: bool = False,
    ctx: DistContext | None = None,
    init_method: str = "env://",
    tensorboard: bool = True,
) -> TrainResult:
    """Train a DepthNet on ``dataset`` (contract samples of any size) as ``config`` says, or continue
    the run in ``config.out`` (``resume``). ``ctx``: the place in a multi-process job (default: from
    RANK / WORLD_SIZE / LOCAL_RANK); ``init_method``: the process group's rendezvous.

    Raises:
        FileExistsError: a new run into a folder that already holds one.
        FileNotFoundError: a resumed run without its checkpoint.
        OutputLockedError: another live run is writing ``config.out``.
        ValueError: a resumed run whose config, schedule or model differ from its checkpoint's.
        CheckpointError: the checkpoint is not one, or is damaged.
        semidepth.train.loop.NonFiniteLossError: a loss term became NaN or infinite.
        TrainingInterrupted: SIGINT or SIGTERM; the run is checkpointed at the step it ended.
    """
    ctx = runtime.context_from_env() if ctx is None else ctx
    device = resolve_device(config.device, ctx.local_rank)
    owns_group = ctx.is_distributed and not torch.distributed.is_initialized()
    init_distributed(device, ctx, init_method)
    try:
        with runtime.process_settings(runtime.backend_flags(device.type, config.deterministic), config.threads):
            return _train(config, dataset, resume, ctx, device, tensorboard)
    finally:
        if owns_group:
            runtime.shutdown(ctx)


def _refuse_folder(out: Path, resume: bool) -> None:
    """A new run needs a folder without a checkpoint; a resumed one needs its checkpoint."""
    ckpt_path = out / CHECKPOINT_NAME
    if resume and not ckpt_path.exists():
        raise FileNotFoundError(
            f"{ckpt_path}: no such file, nothing to resume (the run stopped before its first checkpoint, or the file "
            f"was deleted); start the run again with --out {out} and its options ({out / CONFIG_NAME} records them)"
        )
    if not resume and ckpt_path.exists():
        raise FileExistsError(f"{out} already holds a run; continue it with --resume {out}, or choose another --out")


@contextlib.contextmanager
def _run_folder(out: Path, ctx: DistContext) -> Iterator[None]:
    """Rank 0 holds the run's lock for the whole run; a folder it created is removed again if the run
    leaves nothing in it (a failed start)."""
    if not ctx.is_main:
        yield
        return
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        with run_lock(out / LOCK_NAME, out):
            yield
    finally:
        if created:
            with contextlib.suppress(OSError):
                out.rmdir()  # only when empty


@dataclass(frozen=True)
class _Plan:
    """A run as checked before anything is written."""

    config: TrainConfig
    dataset: Dataset
    resume: bool
    ctx: DistContext
    device: torch.device
    tensorboard: bool
    sampler: ResumableSampler
    schedule: loop.StepSchedule
    starting: StartingWeights
    cache: CacheFacts


def _train(
    config: TrainConfig, dataset: Dataset, resume: bool, ctx: DistContext, device: torch.device, tensorboard: bool
) -> TrainResult:
    # Everything that can refuse the run is checked before anything is written: a failed
    # start leaves no config.json (nor a folder it created) that would block its retry.
    out = config.out
    if not ctx.is_main:
        _refuse_folder(out, resume)
    cache = cache_facts(config.cache, dataset, identity=ctx.is_main)
    check_target_resize(config, cache.target_resize)
    dataset = _sized(dataset, config, ctx.is_main)
    sampler = ResumableSampler(len(dataset), config.batch_size, config.seed, ctx.rank, ctx.world_size)
    if resume and (out / CONFIG_NAME).is_file():  # --resume --max-steps N: continued (semidepth.train.checkpoint)
        config = checkpoint.continuation(config, read_config(out), sampler.batches_per_epoch, out)
    schedule = checkpoint.run_schedule(config, sampler.batches_per_epoch)
    starting = StartingWeights() if resume else checkpoint.starting_weights(config, config.progress and ctx.is_main)
    with _run_folder(out, ctx), runtime.stop_on_signals() as stop_request:
        if ctx.is_main:
            _refuse_folder(out, resume)  # under the lock: no other run writes it meanwhile
        runtime.barrier(ctx)  # every process has checked the folder before rank 0 writes into it
        plan = _Plan(config, dataset, resume, ctx, device, tensorboard, sampler, schedule, starting, cache)
        return _train_locked(plan, stop_request)


def _comparable(config: dict) -> dict:
    return {k: v for k, v in config.items() if k not in (*RESUMABLE, *checkpoint.BOUND_FIELDS, "out", "cache")}


def _restore(plan: _Plan, model: DepthNet, optimizer: torch.optim.Optimizer, scaler) -> Position:
    """Load the run's checkpoint into the parts, after checking that this run's config and schedule wrote it."""
    config, path = plan.config, plan.config.out / CHECKPOINT_NAME
    payload = checkpoint.load_checkpoint(path)
    if _comparable(TrainConfig.from_dict(payload["config"]).to_dict()) != _comparable(config.to_dict()):
        raise ValueError(f"{path}: written by a run with another config than {config.out / CONFIG_NAME}")
    if not checkpoint.same_rates(payload["schedule"], plan.schedule):
        raise ValueError(
            f"{path}: its schedule {payload['schedule']} differs from this run's {plan.schedule.state_dict()} "
            "(the dataset's size changed?)"
        )
    return checkpoint.restore(payload, model=model, optimizer=optimizer, scaler=scaler, path=path)


def _loader(plan: _Plan) -> DataLoader:
    device_type, sampler, workers = plan.device.type, plan.sampler, plan.config.workers
    if workers is None:
        workers = runtime.auto_workers(device_type, runtime.usable_cpus(), int(os.environ.get("LOCAL_WORLD_SIZE", "1")))
    options = runtime.loader_options(workers, device_type)
    # The workers end with the trainer, however it ends.
    options["worker_init_fn"] = WorkerStart(os.getpid(), options.get("worker_init_fn"))
    batches = BatchSampler(sampler, sampler.local_batch_size, drop_last=True)
    return DataLoader(IndexBatches(plan.dataset), batch_size=None, sampler=batches, **options)


def _model(plan: _Plan) -> tuple[DepthNet, bool]:
    """The run's DepthNet on its device, with its first weights, and whether it is channels-last."""
    channels_last = runtime.use_channels_last(plan.config.memory_format, plan.device.type)
    torch.manual_seed(plan.config.seed)  # same initial weights in every process
    model = DepthNet(checkpoint.network_config(plan.config))
    plan.starting.apply(model)  # --init-from / --pretrained (checked before the run wrote anything)
    model = model.to(plan.device)
    if channels_last:
        model.to(memory_format=torch.channels_last)
    return model, channels_last


def _train_locked(plan: _Plan, stop_request: StopRequest) -> TrainResult:
    config, ctx, device, schedule = plan.config, plan.ctx, plan.device, plan.schedule
    out, total = config.out, schedule.total_steps
    model, channels_last = _model(plan)
    adam = runtime.adam_options(device.type)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, betas=config.betas, eps=config.eps, **adam)
    precision = runtime.device_precision(config.precision, device)
    scaler = runtime.make_scaler(precision, device.type)
    start = _restore(plan, model, optimizer, scaler) if plan.resume else Position()
    if ctx.is_main and (
        not plan.resume or not (out / CONFIG_NAME).exists() or checkpoint.bound_changed(config, read_config(out))
    ):
        # The run's marker is its checkpoint: a folder with only this one is taken over.
        write_config(config, getattr(plan.dataset, "source_size", None))
    loader = _loader(plan)
    net = runtime.wrap_model(model, ctx, device)
    if config.compile == "on":  # TrainConfig refuses anything but "on" / "off"
        net = torch.compile(net, dynamic=False)  # static shapes: every training batch has one size
    checkpointer = Checkpointer(
        out / CHECKPOINT_NAME,
        model=net,
        optimizer=optimizer,
        schedule=schedule.state_dict(),
        config=config.to_dict(),
        scaler=scaler,
        enabled=ctx.is_main,
        last_step=start.step if plan.resume else None,
        description=checkpoint.describe_run(config.to_dict(), plan.cache.identity) if ctx.is_main else None,
    )
    logger = loop.RunLogger(config, total, start.step, plan.tensorboard) if ctx.is_main else None
    settings = loop.StepSettings(config.seed, config.augment, precision, channels_last)
    loss_fn = loop.make_loss_fn(loss_weights(config), loss_formulas(config))
    step = loop.TrainStep(net, optimizer, loss_fn, device, settings, scaler=scaler, ctx=ctx)
    validator = make_validator(config, model, device, logger, total, start.step) if ctx.is_main else None
    books = loop.Bookkeeping(
        checkpointer,
        config.checkpoint_every,
        logger=logger,
        describe_checkpoint=checkpointer.describe_last,
        after_step=validator,
        start_step=start.step,
    )
    try:
        final = loop.run(step, loop.DataFeed(loader, plan.sampler), schedule, books, start=start, stop=stop_request)
    finally:
        if logger is not None:
            logger.close()
    runtime.barrier(ctx)
    if final.step < total:  # a signal asked: the loop checkpointed this step
        raise TrainingInterrupted(stop_request.signum or signal.SIGINT, final.step, total, checkpointer.path, out)
    if ctx.is_main:
        checkpointer.save_model_file(out / MODEL_NAME)
    runtime.barrier(ctx)
    resumed_from = start.step if plan.resume else None
    return TrainResult(final, total, out, checkpointer.path, out / MODEL_NAME, resumed_from, model)


__all__ = ["TrainResult", "loss_formulas", "loss_weights", "read_config", "train", "write_config"]
