"""``semidepth train``: train a DepthNet on an HDF5 cache, or resume a run.

Options are parsed without argparse defaults, so that :func:`config_from_args` knows which were
given: a new run takes ``--preset``'s fields (default ``paper``), trains at the cache's resolution
unless told otherwise, and every option given overrides them; a resumed run takes everything from
``RUN_DIR/config.json`` and accepts only the options that do not change what is computed. Values are
checked once, by TrainConfig. Under ``torchrun`` every process runs this command.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import fields, replace
from pathlib import Path

from kitbase.options import add_options, given
from semidepth.train.checkpoint import extended
from semidepth.train.config import CONTINUES, PRESETS, RUN_GROUP, TrainConfig, check_resume_options, preset

# The flags of the command itself, not TrainConfig fields: where the run is (--resume), the
# settings it starts from (--preset) and how its samples are read (--verify).
COMMAND_FLAGS = ("--resume", "--preset", "--verify")


def config_from_args(args: argparse.Namespace) -> tuple[TrainConfig, bool]:
    """``(config, resume)`` of the parsed arguments; ValueError without ``--cache`` for a new run, or for
    ``--resume`` with options that would change the run."""
    values = given(args, TrainConfig)
    preset_name = getattr(args, "preset", None)
    if getattr(args, "resume", None) is not None:
        from semidepth.train.session import read_config

        config = read_config(args.resume)
        check_resume_options(values, Path(args.resume) / "config.json", ["--preset"] if preset_name else [])
        if CONTINUES in values:  # continue the run to more steps (semidepth.train.checkpoint)
            config = extended(config, values.pop(CONTINUES))
        return replace(config, **values), True
    if values.get("cache") is None:
        raise ValueError("--cache is required for a new run (the HDF5 cache of training samples)")
    explicit = set(values)
    values = preset(preset_name or "paper").options() | values
    size = {name: values.pop(name) for name in ("height", "width") if name in values}
    if len(size) < 2 and Path(values["cache"]).is_file():  # the default: the cache's (none: load_cache says so)
        from kittiprep.cache.file import read_attributes

        height, width = read_attributes(Path(values["cache"]), structure=False).resolution
        size = {"height": height, "width": width} | size
    try:
        return TrainConfig(**size, **values), False
    except ValueError as exc:
        if "multiple of" in str(exc) and not {"height", "width"} <= explicit:
            raise ValueError(
                f"{exc} (the cache's resolution is {size.get('height')}x{size.get('width')}: pass --height and --width)"
            ) from None
        raise


def load_cache(path: Path, verify: bool = False):
    from semidepth.data.dataset import CacheDataset

    if not path.is_file():
        raise FileNotFoundError(f"--cache {path}: no such file")
    return CacheDataset(path, verify=verify)


def run(args: argparse.Namespace) -> int:
    from kitbase.interrupts import exit_status, interrupted_line, signal_of
    from semidepth.train.checkpoint import CHECKPOINT_NAME
    from semidepth.train.loop import NonFiniteLossError
    from semidepth.train.runtime import TrainingInterrupted, resume_command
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
    p = sub.add_parser(
        "train",
        help="train a depth network on an HDF5 cache (or resume a run)",
        description="Train a DepthNet (Amiri et al.'s semi-supervised loss). Writes RUN_DIR/config.json, "
        "metrics.jsonl, tensorboard/, checkpoint.pt and, at the end, depth_net.pt. Run it under "
        "torchrun for several GPUs or machines. Ctrl-C or SIGTERM (or torchrun's death) finishes the step, "
        "checkpoints, prints the --resume command and exits 130 (SIGINT) or 143 (SIGTERM); a second "
        "Ctrl-C stops at once, a repeated SIGTERM changes nothing.",
    )
    groups = {RUN_GROUP: p.add_mutually_exclusive_group(required=True)}
    add_options(p, TrainConfig, groups, only=["out"])
    groups[RUN_GROUP].add_argument(
        "--resume",
        metavar="RUN_DIR",
        type=Path,
        help="continue the run in RUN_DIR exactly; with --max-steps N (at least its length) continue it "
        "to N steps: the learning-rate milestones stay at the steps they were, so the added steps "
        "run at the rate the run had reached (as torchvision's scripts resume a MultiStepLR)",
    )
    groups["recipe"] = p.add_argument_group(
        "recipe", "the loss ingredients; each one given overrides the recipe's value"
    )
    groups["validation"] = p.add_argument_group(
        "validation", "score held-out samples during training (metrics.jsonl, TensorBoard val/*)"
    )
    groups["speed"] = p.add_argument_group("speed", "how the step runs on its device (bench/results/train_speed.md)")
    add_options(p, TrainConfig, groups, only=["cache"])
    p.add_argument(
        "--preset",
        metavar="{" + ",".join(PRESETS) + "}",
        default=argparse.SUPPRESS,
        help="named settings every other option overrides: "
        + "; ".join(f"{n}: {p.summary}".replace("%", "%%") for n, p in PRESETS.items())
        + " (default paper)",
    )
    names = [f.name for f in fields(TrainConfig)]
    before_verify = names[names.index("epochs") : names.index("progress") + 1]  # the options' order in --help
    add_options(p, TrainConfig, groups, only=before_verify)
    p.add_argument(
        "--verify",
        action="store_true",
        help="check every sample read against its build-time checksum (cost: bench/results/reliability.md)",
    )
    add_options(p, TrainConfig, groups, skip=["out", "cache", *before_verify])
    p.set_defaults(func=run)
