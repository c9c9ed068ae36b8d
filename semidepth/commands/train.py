"""``semidepth train``: train a DepthNet on an HDF5 cache, or resume a run.

Training options are parsed with no argparse defaults, so that :func:`config_from_args`
(the one place a config is built from the command line) knows which ones were given: a
new run takes ``--preset``'s fields (:mod:`semidepth.train.presets`; default ``paper``,
TrainConfig's defaults), trains at the cache's resolution unless the preset or
``--height/--width`` say otherwise, and lets every option given override them; a resumed
run takes everything from ``RUN_DIR/config.json`` and accepts only the options that do
not change what is computed. Values are checked once, by TrainConfig (and the recipe's
ingredients by :mod:`semidepth.losses.recipes`). Under ``torchrun`` every process runs
this command.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import fields, replace
from pathlib import Path

from kitbase.console import positive_int
from semidepth.device import DEVICES
from semidepth.losses.recipes import CENSUS, RECIPES, SMOOTHNESS, SUPERVISION, TARGET_RESIZE
from semidepth.losses.total import MODES
from semidepth.models.depth_net import ENCODER_NAMES
from semidepth.train.config import PAPER_EPOCHS, RUNTIME_FIELDS, AugmentConfig, TrainConfig
from semidepth.train.continuation import extended
from semidepth.train.precision import PRECISIONS
from semidepth.train.presets import PRESETS, preset
from semidepth.train.runtime import COMPILE_CHOICES, MAX_AUTO_WORKERS, MEMORY_FORMATS

_DEFAULTS = {f.name: f.default for f in fields(TrainConfig)}
_S = argparse.SUPPRESS


def _non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text}")
    return value


def _workers(text: str) -> int | None:
    return None if text == "auto" else _non_negative_int(text)


_SWITCHES = {  # argparse dest -> (TrainConfig field, value when given)
    "no_lr": ("use_lr", False),
    "quiet": ("progress", False),
    "no_augment": ("augment", AugmentConfig(enabled=False)),
    "pretrained": ("pretrained", True),
}
_VALUED = (
    "epochs",
    "max_steps",
    "batch_size",
    "height",
    "width",
    "lr",
    "mode",
    "lidar_weight",
    "encoder",
    "seed",
    "checkpoint_every",
    "log_every",
    "image_every",
    "device",
    "recipe",
    "census",
    "smoothness",
    "supervision",
    "target_resize",
    "val_cache",
    "val_every",
    "init_from",
)
# Speed options: how the step runs on its device.
_SWITCHES |= {"no_amp": ("precision", "fp32"), "deterministic": ("deterministic", True)}
_VALUED += ("workers", "precision", "compile", "memory_format", "threads")


def _given(args: argparse.Namespace) -> dict[str, tuple[object, str]]:
    """The TrainConfig fields the command line set explicitly: field -> (value, the flag that set it)."""
    given = {}
    for dest in _VALUED:
        if hasattr(args, dest):
            given[dest] = (getattr(args, dest), "--" + dest.replace("_", "-"))
    for dest, (name, value) in _SWITCHES.items():
        if hasattr(args, dest):
            given[name] = (value, "--" + dest.replace("_", "-"))
    return given


def config_from_args(args: argparse.Namespace) -> tuple[TrainConfig, bool]:
    """Build the run's TrainConfig from the parsed arguments.

    Returns:
        (config, resume).

    Raises:
        ValueError: no ``--cache`` for a new run, or ``--resume`` with options that would
            change the run.
    """
    given = _given(args)
    values = {name: value for name, (value, _) in given.items()}
    cache = getattr(args, "cache", None)
    preset_name = getattr(args, "preset", None)
    if args.resume is not None:
        from semidepth.train.session import read_config

        config = read_config(args.resume)
        fixed = [flag for name, (_, flag) in given.items() if name not in (*RUNTIME_FIELDS, "max_steps")]
        fixed += ["--preset"] if preset_name is not None else []
        if fixed:
            flags = ", ".join(fixed)
            raise ValueError(
                f"--resume continues {Path(args.resume) / 'config.json'} exactly; it accepts only --workers, --device, "
                f"--quiet, --val-cache, --val-every, --compile, --memory-format, --deterministic, --threads, --cache (a moved cache) and --max-steps (to continue it), not {flags}"
            )
        overrides = dict(values)
        if "max_steps" in overrides:  # continue the run to more steps (semidepth.train.continuation)
            config = extended(config, overrides.pop("max_steps"))
        if cache is not None:
            overrides["cache"] = cache
        return replace(config, **overrides), True
    if cache is None:
        raise ValueError("--cache is required for a new run (the HDF5 cache of training samples)")
    values = preset(preset_name or "paper").options() | values
    size = {name: values.pop(name) for name in ("height", "width") if name in values}
    if len(size) < 2:
        size = cache_resolution(Path(cache)) | size
    try:
        return TrainConfig(out=args.out, cache=cache, **size, **values), False
    except ValueError as exc:
        if "multiple of" in str(exc) and not {"height", "width"} <= given.keys():
            raise ValueError(
                f"{exc} (the cache's resolution is {size.get('height')}x{size.get('width')}: pass --height and --width)"
            ) from None
        raise


def cache_resolution(path: Path) -> dict[str, int]:
    """``{"height": H, "width": W}`` of a cache, the default training resolution (empty when
    the file does not exist: :func:`load_cache` reports it)."""
    from kittiprep.cache.file import read_attributes

    if not path.is_file():
        return {}
    height, width = read_attributes(path, structure=False).resolution
    return {"height": height, "width": width}


def load_cache(path: Path, verify: bool = False):
    """The cache's Dataset, checked at open (see :class:`semidepth.data.dataset.CacheDataset`)."""
    from semidepth.data.dataset import CacheDataset

    if not path.is_file():
        raise FileNotFoundError(f"--cache {path}: no such file")
    return CacheDataset(path, verify=verify)


def run(args: argparse.Namespace) -> int:
    from kitbase.interrupts import exit_status, interrupted_line, signal_of
    from semidepth.train.checkpoint import CHECKPOINT_NAME
    from semidepth.train.interrupt import TrainingInterrupted, resume_command
    from semidepth.train.loop import NonFiniteLossError
    from semidepth.train.session import train

    config, resume = config_from_args(args)
    if config.cache is None:
        raise ValueError(f"{config.out}: this run was started from a script with its own dataset; resume it there")
    dataset = load_cache(config.cache, args.verify)
    try:
        result = train(config, dataset, resume=resume)
    except NonFiniteLossError as exc:
        print(f"semidepth train: error: {exc}", file=sys.stderr)
        return 3
    except TrainingInterrupted as exc:  # checkpointed at the step it stopped
        print(f"semidepth train: {exc}", file=sys.stderr)
        return exit_status(exc.signum)
    except KeyboardInterrupt as exc:  # Ctrl-C twice, or a signal before the loop: the last checkpoint stands
        checkpoint = config.out / CHECKPOINT_NAME
        what = (
            f"the last checkpoint {checkpoint} is kept; resume with: {resume_command(config.out)}"
            if checkpoint.exists()
            else "no checkpoint was written; start the run again"
        )
        print(interrupted_line("semidepth train", exc, what), file=sys.stderr)
        return exit_status(signal_of(exc))
    if result.resumed_from is not None:
        print(f"resumed at step {result.resumed_from}")
    print(
        f"trained {result.position.step}/{result.total_steps} steps; checkpoint {result.checkpoint}; "
        f"weights {result.model}; logs {result.run_dir}"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    d = _DEFAULTS
    p = sub.add_parser(
        "train",
        help="train a depth network on an HDF5 cache (or resume a run)",
        description="Train a DepthNet (Amiri et al.'s semi-supervised loss). Writes RUN_DIR/config.json, "
        "metrics.jsonl, tensorboard/, checkpoint.pt and, at the end, depth_net.pt. Run it under "
        "torchrun for several GPUs or machines. Ctrl-C or SIGTERM (or torchrun's death) finishes the step, "
        "checkpoints, prints the --resume command and exits 130 (SIGINT) or 143 (SIGTERM); a second "
        "Ctrl-C stops at once, a repeated SIGTERM changes nothing.",
    )
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", metavar="RUN_DIR", type=Path, help="folder of a new run")
    where.add_argument(
        "--resume",
        metavar="RUN_DIR",
        type=Path,
        help="continue the run in RUN_DIR exactly; with --max-steps N (at least its length) continue it "
        "to N steps: the learning-rate milestones stay at the steps they were, so the added steps "
        "run at the rate the run had reached (as torchvision's scripts resume a MultiStepLR)",
    )
    p.add_argument("--cache", type=Path, default=None, help="HDF5 cache of training samples (required for a new run)")
    p.add_argument(
        "--preset",
        metavar="{" + ",".join(PRESETS) + "}",
        default=_S,
        help="named settings every other option overrides: "
        + "; ".join(f"{n}: {p.summary}".replace("%", "%%") for n, p in PRESETS.items())
        + " (default paper)",
    )
    p.add_argument(
        "--epochs",
        type=positive_int,
        default=_S,
        help=f"passes over the data (default {PAPER_EPOCHS}; none with --max-steps alone)",
    )
    p.add_argument(
        "--max-steps",
        type=positive_int,
        default=_S,
        help="the run's length in optimiser steps (alone: no epoch bound; with --epochs: whichever comes first; "
        "with --resume: continue the run to this many steps)",
    )
    p.add_argument(
        "--batch-size",
        type=positive_int,
        default=_S,
        help=f"stereo pairs per step over all processes (default {d['batch_size']})",
    )
    p.add_argument("--height", type=positive_int, default=_S, help="training height (default: the cache's)")
    p.add_argument("--width", type=positive_int, default=_S, help="training width (default: the cache's)")
    p.add_argument("--lr", type=float, default=_S, help=f"initial learning rate (default {d['lr']})")
    p.add_argument(
        "--mode",
        choices=MODES,
        default=_S,
        help="loss terms: all (semi, default), no LiDAR (unsupervised), LiDAR + smoothness (supervised)",
    )
    p.add_argument("--no-lr", action="store_true", default=_S, help="drop the left-right consistency term (l2 = 0)")
    _recipe_options(p)
    p.add_argument(
        "--encoder",
        choices=ENCODER_NAMES,
        default=_S,
        help=f"resnet50, resnet18: the paper's (biases, no batch norm, ELU, to 1/64; default {d['encoder']}); "
        "tv-resnet18, tv-resnet50: torchvision's ResNets (monodepth2's encoder: batch norm, ReLU, to 1/32)",
    )
    p.add_argument(
        "--pretrained",
        action="store_true",
        default=_S,
        help="start a tv-resnet encoder from torchvision's ImageNet weights (fetched once into torch's cache, "
        "$TORCH_HOME/hub/checkpoints; the input is ImageNet-normalised, as the model file records)",
    )
    p.add_argument(
        "--init-from",
        metavar="MODEL",
        type=lambda text: Path(text).resolve(),
        default=_S,
        help="start a new run from the weights of MODEL (a depth_net.pt or checkpoint.pt of the same network: "
        "--encoder, and --pretrained if it was); fresh optimiser, schedule and step count",
    )
    p.add_argument("--seed", type=_non_negative_int, default=_S, help=f"default {d['seed']}")
    p.add_argument(
        "--checkpoint-every",
        type=positive_int,
        default=_S,
        help=f"steps between checkpoints (default {d['checkpoint_every']}; one is also written at the end)",
    )
    p.add_argument(
        "--log-every",
        type=positive_int,
        default=_S,
        help=f"steps between TensorBoard scalars (default {d['log_every']})",
    )
    p.add_argument(
        "--image-every",
        type=positive_int,
        default=_S,
        help=f"steps between TensorBoard images (default {d['image_every']})",
    )
    p.add_argument("--device", choices=DEVICES, default=_S, help="default auto: CUDA when present")
    p.add_argument("--no-augment", action="store_true", default=_S, help="no flip / gamma / brightness / colour")
    p.add_argument("--quiet", action="store_true", default=_S, help="no progress bar")
    p.add_argument(
        "--verify",
        action="store_true",
        help="check every sample read against its build-time checksum (cost: bench/results/reliability.md)",
    )
    _validation_options(p)
    speed = p.add_argument_group("speed", "how the step runs on its device (bench/results/train_speed.md)")
    speed.add_argument(
        "--precision",
        choices=PRECISIONS,
        default=_S,
        help="auto (default): bf16 autocast on CUDA where supported, else fp16 with a gradient scaler; fp32 on the CPU",
    )
    speed.add_argument("--no-amp", action="store_true", default=_S, help="same as --precision fp32")
    speed.add_argument(
        "--workers",
        type=_workers,
        metavar="N|auto",
        default=_S,
        help=f"DataLoader workers per process (default auto: the free cores less one, up to {MAX_AUTO_WORKERS}, on "
        "CUDA; none on the CPU); persistent, prefetching",
    )
    speed.add_argument(
        "--compile",
        choices=COMPILE_CHOICES,
        default=_S,
        help="torch.compile the network (default auto: where measured to help)",
    )
    speed.add_argument(
        "--memory-format",
        choices=MEMORY_FORMATS,
        default=_S,
        help="default auto: channels-last (on CUDA, and on the CPU where measured faster)",
    )
    speed.add_argument(
        "--deterministic",
        action="store_true",
        default=_S,
        help="deterministic algorithms, no cuDNN autotuning (slower on CUDA)",
    )
    speed.add_argument("--threads", type=positive_int, default=_S, help="CPU threads per process (default: torch's)")
    p.set_defaults(func=run)


def _recipe_options(p: argparse.ArgumentParser) -> None:
    """``--recipe`` and one option per ingredient (semidepth.losses.recipes); recorded in config.json."""

    def of(name: str) -> str:
        return ", ".join(
            f"{r.name}: {r.ingredients()[name]:g}"
            if isinstance(r.ingredients()[name], float)
            else f"{r.name}: {r.ingredients()[name]}"
            for r in RECIPES.values()
        )

    g = p.add_argument_group("recipe", "the loss ingredients; each one given overrides the recipe's value")
    g.add_argument(
        "--recipe",
        metavar="{" + ",".join(RECIPES) + "}",
        default=_S,
        help=f"paper (the paper's text) or released (the authors' released code); default {_DEFAULTS['recipe']}",
    )
    g.add_argument("--lidar-weight", type=float, default=_S, help=f"weight l3 of the LiDAR term ({of('lidar_weight')})")
    for name, choices, what in (
        ("census", CENSUS, "census normalisation: mean over the 8 neighbours, or UnFlow's sum + Charbonnier"),
        (
            "smoothness",
            SMOOTHNESS,
            "paper: forward differences, x and y; released: Sobel, / 2^s, x only (the code's slip)",
        ),
        (
            "supervision",
            SUPERVISION,
            "per scale: upsample the prediction, or downsample the target (nearest, rho > 0.01)",
        ),
        (
            "target_resize",
            TARGET_RESIZE,
            "the rule the cache's targets were resized with (`kittiprep cache "
            "--target-resize`), checked against the cache",
        ),
    ):
        g.add_argument(
            "--" + name.replace("_", "-"),
            metavar="{" + ",".join(choices) + "}",
            default=_S,
            help=f"{what} ({of(name)})",
        )


def _validation_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("validation", "score held-out samples during training (metrics.jsonl, TensorBoard val/*)")
    g.add_argument(
        "--val-cache",
        metavar="VAL.h5",
        type=Path,
        default=_S,
        help="HDF5 cache of held-out samples: Abs Rel, RMSE, delta1 ... against its targets, Garg crop, 80 m",
    )
    g.add_argument(
        "--val-every",
        metavar="N",
        type=positive_int,
        default=_S,
        help=f"validate every N steps, before the first and after the last (default {_DEFAULTS['val_every']})",
    )
