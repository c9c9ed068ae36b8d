"""Atomic training checkpoints that load with ``torch.load(weights_only=True)``.

A checkpoint is one ``torch.save`` file of tensors and plain values: ``format``
(``"semidepth.TrainCheckpoint"``), ``version`` (1), the position (``step`` done, the ``epoch`` and
``batch_in_epoch`` of the next step), ``config`` (:meth:`TrainConfig.to_dict`), ``model`` (the model
file, :mod:`semidepth.models.model_file`, which ``RUN_DIR/depth_net.pt`` holds alone), ``optimizer``,
``schedule`` (:meth:`StepSchedule.state_dict`) and ``scaler`` state dicts (``scaler`` empty when
unused), and ``rng``, the torch (CPU, CUDA), numpy and Python generator states. It is written to a
temporary sibling, flushed and renamed over the previous one, so a process killed at any instant
leaves the old or the new checkpoint, never a torn one.

A new run's weights start at random (seeded), from torchvision's ImageNet weights (``pretrained``:
the encoder's, the decoder at random) or from a model (``init_from``, ``--init-from MODEL``: every
weight of a ``depth_net.pt`` or ``checkpoint.pt`` whose network is the run's; optimiser, schedule,
step count and data order start afresh, and ``pretrained`` only says that the network
ImageNet-normalises its input). :func:`starting_weights` reads or fetches them before the run
writes anything, so a bad source refuses the run with no files; a resumed run takes its weights
from its checkpoint.
"""

from __future__ import annotations

import random
from dataclasses import KW_ONLY, asdict, dataclass, replace
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from kitbase.atomic import atomic_write
from semidepth.losses.recipes import INGREDIENTS
from semidepth.models.depth_net import DepthNet, DepthNetConfig
from semidepth.models.imagenet_weights import check_imagenet_config, imagenet_encoder_state, imagenet_origin
from semidepth.models.model_file import ModelDescription, read_model_file
from semidepth.models.model_file import model_payload as model_file_payload
from semidepth.models.torch_files import CheckpointError, load_torch_file, require_format
from semidepth.train.loop import Position, StepSchedule

FORMAT = "semidepth.TrainCheckpoint"
VERSION = 1
CHECKPOINT_NAME = "checkpoint.pt"
ENCODER_PREFIX = "encoder."


def unwrap(model: nn.Module) -> nn.Module:
    """The module inside ``torch.compile`` and DistributedDataParallel wrappers (or the module itself)."""
    while True:
        if isinstance(model, nn.parallel.DistributedDataParallel):
            model = model.module
        elif isinstance(getattr(model, "_orig_mod", None), nn.Module):  # torch.compile's OptimizedModule
            model = model._orig_mod
        else:
            return model


def atomic_torch_save(payload: Any, path: str | PathLike) -> Path:
    """``torch.save`` to a temporary sibling, fsync, then rename over ``path`` (its folder must exist)."""
    path = Path(path)
    with atomic_write(path, "wb", durable=True) as f:
        torch.save(payload, f)
    return path


def rng_state() -> dict[str, Any]:
    """The global generators' states as tensors and ints (safe for ``weights_only``)."""
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    version, internal, gauss_next = random.getstate()
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": {
            "kind": kind,
            "keys": torch.from_numpy(keys.astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached_gaussian": float(cached),
        },
        "python": {"version": version, "internal": torch.tensor(internal, dtype=torch.int64), "gauss_next": gauss_next},
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore what :func:`rng_state` returned."""
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state(
        (n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached_gaussian"])
    )
    p = state["python"]
    random.setstate((p["version"], tuple(int(v) for v in p["internal"].tolist()), p["gauss_next"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def describe_run(config: dict, cache: dict | None = None) -> ModelDescription:
    """The model file's description of the network a run (its :meth:`TrainConfig.to_dict`) trains;
    ``cache``: what it records of the run's cache (:func:`semidepth.train.session.cache_facts`; None:
    only its path, if any). A ``config`` without the training size is a ValueError."""
    try:
        height, width = config["height"], config["width"]
    except (KeyError, TypeError):
        raise ValueError(
            f"describe_run: expected a TrainConfig.to_dict() with height and width, got {config!r}"
        ) from None
    recipe = {"name": config.get("recipe"), **{k: config.get(k) for k in ("mode", "use_lr", *INGREDIENTS)}}
    if cache is None and config.get("cache"):
        cache = {"path": str(config["cache"])}
    return ModelDescription(height, width, recipe=recipe, cache=cache, initialised_from=weights_origin(config))


def model_payload(model: nn.Module, description: ModelDescription) -> dict[str, Any]:
    """The model file of a DepthNet (possibly inside torch.compile or DDP wrappers)."""
    net = unwrap(model)
    if not isinstance(net, DepthNet):
        raise TypeError(f"model: expected a DepthNet (or DDP around one), got {type(net).__name__}")
    return model_file_payload(net, description)


def save_checkpoint(path: str | PathLike, *, position: Position, **parts: Any) -> Path:
    """Write a training checkpoint of ``parts`` (:class:`Checkpointer`'s fields) at ``position``."""
    checkpointer = Checkpointer(path, **parts)
    checkpointer(position)
    return checkpointer.path


def load_checkpoint(path: str | PathLike) -> dict[str, Any]:
    """Read a training checkpoint with ``weights_only=True`` (tensors on the CPU); FileNotFoundError
    without one, CheckpointError for another file, an unknown version or a damaged one."""
    return require_format(path, load_torch_file(path, "cpu"), FORMAT, VERSION)


def restore(
    payload: dict[str, Any],
    *,
    model: nn.Module,
    optimizer: torch.optim.Optimizer,
    scaler: torch.amp.GradScaler | None = None,
    path: str | PathLike | None = None,
) -> Position:
    """Load a checkpoint's weights, optimiser, scaler and RNG states in place into a freshly built
    model (not yet in DDP) and optimiser; returns the position to continue from. Raises ValueError
    for another architecture than ``model``'s, CheckpointError (naming ``path``) for missing or
    malformed entries."""
    net = unwrap(model)
    try:
        saved = payload["model"]["config"]
        if isinstance(net, DepthNet) and net.config.to_dict() != saved:
            raise ValueError(f"{path or 'checkpoint'}: the model is {saved}, the run builds {net.config.to_dict()}")
        net.load_state_dict(payload["model"]["state_dict"])
        optimizer.load_state_dict(payload["optimizer"])
        if scaler is not None and payload.get("scaler"):
            scaler.load_state_dict(payload["scaler"])
        set_rng_state(payload["rng"])
        return Position(int(payload["step"]), int(payload["epoch"]), int(payload["batch_in_epoch"]))
    except (KeyError, TypeError, IndexError, AttributeError, RuntimeError) as exc:
        raise CheckpointError(path or "checkpoint", f"missing or malformed entries ({type(exc).__name__})") from None


@dataclass
class Checkpointer:
    """Writes the run's checkpoint (``path``) of the parts and remembers the last one written.

    ``schedule`` and ``config`` are the ``state_dict()`` / ``to_dict()``; ``enabled`` is False on
    ranks other than 0 (they only keep ``last_step``, the step of the checkpoint on disk);
    ``description``: the model file's (default: :func:`describe_run` of ``config``, on rank 0).
    """

    path: Path
    _: KW_ONLY
    model: nn.Module
    optimizer: torch.optim.Optimizer
    schedule: dict
    config: dict
    scaler: torch.amp.GradScaler | None = None
    enabled: bool = True
    last_step: int | None = None
    description: ModelDescription | None = None

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if self.description is None and self.enabled:
            self.description = describe_run(self.config)

    def __call__(self, position: Position) -> None:
        """Checkpoint the run at ``position``."""
        if self.enabled:
            payload = {
                "format": FORMAT,
                "version": VERSION,
                **asdict(position),
                "config": self.config,
                "model": model_payload(self.model, self.description),
                "optimizer": self.optimizer.state_dict(),
                "schedule": self.schedule,
                "scaler": self.scaler.state_dict() if self.scaler is not None else {},
                "rng": rng_state(),
            }
            atomic_torch_save(payload, self.path)
        self.last_step = position.step

    def save_model_file(self, path: str | PathLike) -> Path:
        """Write the model file alone (``RUN_DIR/depth_net.pt``): the dictionary the checkpoints embed."""
        return atomic_torch_save(model_payload(self.model, self.description or describe_run(self.config)), path)

    def describe_last(self) -> str:
        """'PATH (step N)', or a sentence saying that none has been written."""
        if self.last_step is None:
            return f"none (no checkpoint was written before the failure; it would be {self.path})"
        return f"{self.path} (step {self.last_step})"


# Continuing a run past its bound: ``semidepth train --resume RUN --max-steps N``.
# The fields that bound a run; continuing changes them and nothing else.
BOUND_FIELDS = ("epochs", "max_steps", "lr_schedule_steps")


def extended(config: Any, max_steps: int) -> Any:
    """``config`` bounded by ``max_steps`` alone (:func:`continuation` fixes the schedule)."""
    return replace(config, epochs=None, max_steps=max_steps)


def schedule_steps(config: Any, batches_per_epoch: int) -> int:
    """The steps the learning-rate milestones are laid over: ``lr_schedule_steps``, else the run's length."""
    return config.lr_schedule_steps or config.total_steps(batches_per_epoch)


def continuation(requested: Any, saved: Any, batches_per_epoch: int, run_dir: Any = None) -> Any:
    """The config a resumed run trains with: ``requested`` itself, or, when its bound is past the
    recorded ``saved``'s, ``requested`` with the schedule's length fixed at ``saved``'s; ValueError
    when ``requested`` would end the run before its recorded length."""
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
    ``total_steps`` the run's length."""
    steps = schedule_steps(config, batches_per_epoch)
    laid = StepSchedule.from_fractions(config.lr, steps, config.lr_milestones, config.lr_gamma)
    return replace(laid, total_steps=config.total_steps(batches_per_epoch))


def same_rates(saved: dict, schedule: StepSchedule) -> bool:
    """Whether a checkpoint's schedule gives every step the rate ``schedule`` gives (lengths may differ)."""
    return saved | {"total_steps": None} == schedule.state_dict() | {"total_steps": None}


def bound_changed(config: Any, saved: Any) -> bool:
    """Whether ``config`` bounds the run otherwise than ``saved`` (so ``config.json`` is rewritten)."""
    return any(getattr(config, name) != getattr(saved, name) for name in BOUND_FIELDS)


# Where a new run's weights start.
def network_config(config: Any) -> DepthNetConfig:
    """The DepthNet a run trains, from its TrainConfig (``encoder``, ``decoder_channels``, ``pretrained``)."""
    return DepthNetConfig(
        encoder=config.encoder,
        decoder_base_channels=config.decoder_channels,
        input_normalisation="imagenet" if getattr(config, "pretrained", False) else "none",
    )


def weights_origin(config: dict) -> dict | None:
    """The model file's ``initialised_from`` for a run, from its :meth:`TrainConfig.to_dict`:
    ``{"model": PATH}`` (``init_from``), torchvision's weights (``pretrained``), or None."""
    if config.get("init_from"):
        return {"model": str(config["init_from"])}
    if config.get("pretrained"):
        return imagenet_origin(config["encoder"])
    return None


class InitFromError(ValueError):
    """``--init-from MODEL`` (``path``) names a network (``found``) other than the run's (``wanted``)."""

    def __init__(self, path: str | PathLike, found: DepthNetConfig, wanted: DepthNetConfig) -> None:
        self.path, self.found, self.wanted = Path(path), found, wanted
        w = wanted.to_dict()
        differ = [f"{k} {v!r} (the run: {w[k]!r})" for k, v in found.to_dict().items() if w[k] != v]
        flags = f"--encoder {found.encoder}" + (" --pretrained" if found.input_normalisation == "imagenet" else "")
        super().__init__(
            f"--init-from {self.path}: another network than this run's: {', '.join(differ)}; "
            f"start the run with {flags} to continue from its weights"
        )


@dataclass(frozen=True)
class StartingWeights:
    """A new run's first weights: DepthNet ``state_dict`` entries to load (all of a model's, the
    encoder's of ImageNet weights; None: the network's own seeded weights), and the model file's
    ``initialised_from`` record of them (:func:`weights_origin`)."""

    state: dict[str, Tensor] | None = None
    origin: dict | None = None

    def apply(self, net: DepthNet) -> None:
        """Load :attr:`state` into ``net``; an entry without a place in it is a bug (ValueError)."""
        if self.state is None:
            return
        missing, unexpected = net.load_state_dict(self.state, strict=False)
        partial = all(k.startswith(ENCODER_PREFIX) for k in self.state)
        if unexpected or (missing and not partial):
            raise ValueError(
                f"starting weights do not fit the network: missing {missing[:3]}, unexpected {unexpected[:3]}"
            )


def starting_weights(config: Any, progress: bool = True) -> StartingWeights:
    """Read (``init_from``) or fetch (``pretrained``, ``progress``: a download's bar) a new run's first
    weights, checked against its network. Raises FileNotFoundError (no ``init_from``), CheckpointError
    (not a model file nor a checkpoint, or damaged), InitFromError (its network is not the run's),
    PretrainedWeightsError (the ImageNet weights cannot be fetched or do not fit)."""
    wanted = network_config(config)
    init_from = getattr(config, "init_from", None)
    if init_from is not None:
        path = Path(init_from)
        if not path.is_file():
            raise FileNotFoundError(f"--init-from {path}: no such file (a depth_net.pt or a run's checkpoint.pt)")
        source = read_model_file(path)
        if source.net.config != wanted:
            raise InitFromError(path, source.net.config, wanted)
        return StartingWeights(
            {k: v.detach().cpu() for k, v in source.net.state_dict().items()}, weights_origin({"init_from": init_from})
        )
    if wanted.input_normalisation == "imagenet":
        check_imagenet_config(wanted)
        encoder = imagenet_encoder_state(wanted.encoder, progress)
        return StartingWeights({ENCODER_PREFIX + k: v for k, v in encoder.items()}, imagenet_origin(wanted.encoder))
    return StartingWeights()
