"""Typed, validated configuration of a training run, and the named presets.

A :class:`TrainConfig` is built once (by ``semidepth train`` or a script), never changed, and
round-trips through :meth:`TrainConfig.to_dict` / :meth:`TrainConfig.from_dict` as plain JSON
(``RUN_DIR/config.json`` and every checkpoint). Defaults follow the paper (Amiri et al.) and
Monodepth: Adam (0.9, 0.999, 1e-8), lr 1e-4 halved at 60% and 80% of training, batch 8, 256 x 512,
25 epochs. A run's length is ``max_steps`` when given (with ``epochs`` too: whichever comes first),
else ``epochs`` passes. The loss ingredients come from a recipe (:mod:`semidepth.losses.recipes`);
each one given overrides it, and the config holds the resolved value of each.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from kitbase.console import positive_int
from kitbase.options import flag_name, flags, option, tagged
from kitbase.resize import PAPER_SIZE
from semidepth.device import DEVICES
from semidepth.losses.recipes import CHOICES, INGREDIENTS, PAPER, RECIPES, resolve_recipe
from semidepth.losses.total import MODES
from semidepth.models.depth_net import ENCODER_NAMES, IMAGENET_ENCODERS, SIZE_MULTIPLE
from semidepth.train.runtime import COMPILE_CHOICES, MAX_AUTO_WORKERS, MEMORY_FORMATS, PRECISIONS

PAPER_EPOCHS = 25  # the run's length when neither epochs nor max_steps is given
RUN_GROUP = "run"  # the title under which the command puts --out, in one exclusive group with --resume
_SPEED = {"group": "speed", "tags": {"resumable"}}  # how a run executes: --resume may change it
_VALIDATION = {"group": "validation", "tags": {"resumable"}}


def non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text}")
    return value


def workers_count(text: str) -> int | None:
    return None if text == "auto" else non_negative_int(text)


def _per_recipe(name: str) -> str:
    """An ingredient's value in each recipe, for its help (``paper: 150, released: 15``)."""
    values = {r.name: r.ingredients()[name] for r in RECIPES.values()}
    return ", ".join(f"{n}: {v:g}" if isinstance(v, float) else f"{n}: {v}" for n, v in values.items())


def _ingredient(name: str, text: str):
    """A recipe ingredient's field: None (the recipe's value) unless given; its help names each recipe's."""
    metavar = "{" + ",".join(CHOICES[name]) + "}" if name in CHOICES else None
    return option(None, help=f"{text} ({_per_recipe(name)})", group="recipe", metavar=metavar)


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is_path(value: object) -> bool:
    return isinstance(value, (str, Path)) and str(value) != ""


# Field checks, as rows ``(fields, test, what is expected)``: :func:`_check` raises
# ``ValueError("<Config>.<field>: expected <what>, got <value>")`` for the first value a test refuses.
def _ints(names: tuple[str, ...], low: int, optional: bool = False) -> tuple:
    none = " or None" if optional else ""
    return names, lambda v: (optional and v is None) or (_is_int(v) and v >= low), f"an int >= {low}{none}"


def _one_of(name: str, choices) -> tuple:
    return (name,), lambda v: v in choices, f"one of {choices}"


def _check(config: object, rows) -> None:
    for names, test, expected in rows:
        for name in names:
            value = getattr(config, name)
            if not test(value):
                raise ValueError(f"{type(config).__name__}.{name}: expected {expected}, got {value!r}")


def _pair(where: str, value: object, positive: bool = True) -> tuple[float, float]:
    """Validate a (low, high) pair of finite numbers with low <= high (and low > 0 if ``positive``)."""
    if not isinstance(value, (tuple, list)) or len(value) != 2 or not all(_is_number(v) for v in value):
        raise ValueError(f"{where}: expected a pair (low, high) of finite numbers, got {value!r}")
    low, high = float(value[0]), float(value[1])
    if low > high or (positive and low <= 0):
        bound = "0 < low <= high" if positive else "low <= high"
        raise ValueError(f"{where}: expected {bound}, got {value!r}")
    return low, high


@dataclass(frozen=True)
class AugmentConfig:
    """Monodepth's training augmentation (:mod:`semidepth.train.data`): ``enabled`` False turns it off;
    a sample is mirrored with its views swapped with ``flip_probability``, and gets the photometric
    shifts (ranges of image ** gamma, a brightness factor, three channel factors) with ``probability``."""

    enabled: bool = True
    flip_probability: float = 0.5
    probability: float = 0.5
    gamma: tuple[float, float] = (0.8, 1.2)
    brightness: tuple[float, float] = (0.5, 2.0)
    colour: tuple[float, float] = (0.8, 1.2)

    def __post_init__(self) -> None:
        _check(self, _AUGMENT_CHECKS)
        for name in ("gamma", "brightness", "colour"):
            object.__setattr__(self, name, _pair(f"AugmentConfig.{name}", getattr(self, name)))


_AUGMENT_CHECKS = (
    (("enabled",), lambda v: isinstance(v, bool), "a bool"),
    (("flip_probability", "probability"), lambda v: _is_number(v) and 0.0 <= v <= 1.0, "a probability in [0, 1]"),
)


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run; each field that is also a ``semidepth train`` option is
    declared once here (:func:`kitbase.options.option`; tags: ``resumable``, a resumed run may change
    it; ``no-preset``, a preset never sets it).

    Fields without a flag: ``lr_schedule_steps``, the steps the lr milestones are laid over (None: the
    run's length; a continued run keeps its first length); Adam's ``betas`` and ``eps``;
    ``lr_milestones``, fractions of the run at which the rate is multiplied by ``lr_gamma``;
    ``decoder_channels``, the finest decoder stage's width (Monodepth: 16). ``cache`` is None when a
    script passes its own Dataset.
    """

    out: Path = option(help="folder of a new run", group=RUN_GROUP, metavar="RUN_DIR", tags={"no-preset"})
    cache: Path | None = option(
        None, help="HDF5 cache of training samples (required for a new run)", tags={"resumable", "no-preset"}
    )
    epochs: int | None = option(
        None, help=f"passes over the data (default {PAPER_EPOCHS}; none with --max-steps alone)", read=positive_int
    )
    max_steps: int | None = option(
        None,
        help="the run's length in optimiser steps (alone: no epoch bound; with --epochs: whichever comes first; "
        "with --resume: continue the run to this many steps)",
        read=positive_int,
    )
    lr_schedule_steps: int | None = None
    batch_size: int = option(8, help="stereo pairs per step over all processes (default {default})", read=positive_int)
    height: int = option(PAPER_SIZE[0], help="training height (default: the cache's)", read=positive_int)
    width: int = option(PAPER_SIZE[1], help="training width (default: the cache's)", read=positive_int)
    lr: float = option(1e-4, help="initial learning rate (default {default})")
    betas: tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8
    lr_milestones: tuple[float, ...] = (0.6, 0.8)
    lr_gamma: float = 0.5
    mode: str = option(
        "semi",
        help="loss terms: all (semi, default), no LiDAR (unsupervised), LiDAR + smoothness (supervised)",
        choices=MODES,
    )
    use_lr: bool = option(True, help="drop the left-right consistency term (l2 = 0)", name="--no-lr", switch=False)
    recipe: str = option(
        PAPER.name,
        help="paper (the paper's text) or released (the authors' released code); default {default}",
        group="recipe",
        metavar="{" + ",".join(RECIPES) + "}",
    )
    lidar_weight: float | None = _ingredient("lidar_weight", "weight l3 of the LiDAR term")
    census: str | None = _ingredient(
        "census", "census normalisation: mean over the 8 neighbours, or UnFlow's sum + Charbonnier"
    )
    smoothness: str | None = _ingredient(
        "smoothness", "paper: forward differences, x and y; released: Sobel, / 2^s, x only (the code's slip)"
    )
    supervision: str | None = _ingredient(
        "supervision", "per scale: upsample the prediction, or downsample the target (nearest, rho > 0.01)"
    )
    target_resize: str | None = _ingredient(
        "target_resize",
        "the rule the cache's targets were resized with (`kittiprep cache --target-resize`), checked against the cache",
    )
    encoder: str = option(
        "resnet50",
        help="resnet50, resnet18: the paper's (biases, no batch norm, ELU, to 1/64; default {default}); "
        "tv-resnet18, tv-resnet50: torchvision's ResNets (monodepth2's encoder: batch norm, ReLU, to 1/32)",
        choices=ENCODER_NAMES,
    )
    decoder_channels: int = 16
    pretrained: bool = option(
        False,
        help="start a tv-resnet encoder from torchvision's ImageNet weights (fetched once into torch's cache, "
        "$TORCH_HOME/hub/checkpoints; the input is ImageNet-normalised, as the model file records)",
        switch=True,
    )
    init_from: Path | None = option(
        None,
        help="start a new run from the weights of MODEL (a depth_net.pt or checkpoint.pt of the same network: "
        "--encoder, and --pretrained if it was); fresh optimiser, schedule and step count",
        metavar="MODEL",
        read=lambda text: Path(text).resolve(),
    )
    seed: int = option(0, help="default {default}", read=non_negative_int)
    checkpoint_every: int = option(
        1000, help="steps between checkpoints (default {default}; one is also written at the end)", read=positive_int
    )
    log_every: int = option(50, help="steps between TensorBoard scalars (default {default})", read=positive_int)
    image_every: int = option(500, help="steps between TensorBoard images (default {default})", read=positive_int)
    device: str = option("auto", help="default auto: CUDA when present", choices=DEVICES, tags={"resumable"})
    augment: AugmentConfig = option(
        default_factory=AugmentConfig,
        help="no flip / gamma / brightness / colour",
        name="--no-augment",
        switch=AugmentConfig(enabled=False),
    )
    progress: bool = option(True, help="no progress bar", name="--quiet", switch=False, tags={"resumable"})
    val_cache: Path | None = option(
        None,
        help="HDF5 cache of held-out samples: Abs Rel, RMSE, delta1 ... against its targets, Garg crop, 80 m",
        metavar="VAL.h5",
        **_VALIDATION,
    )
    val_every: int = option(
        500,
        help="validate every N steps, before the first and after the last (default {default})",
        metavar="N",
        read=positive_int,
        **_VALIDATION,
    )
    precision: str = option(
        "auto",
        help="auto (default): bf16 autocast on CUDA where supported, else fp16 with a gradient scaler; fp32 on the CPU",
        group="speed",
        choices=PRECISIONS,
    )
    workers: int | None = option(
        None,
        help=f"DataLoader workers per process (default auto: the free cores less one, up to {MAX_AUTO_WORKERS}, on "
        "CUDA; none on the CPU); persistent, prefetching",
        metavar="N|auto",
        read=workers_count,
        **_SPEED,
    )
    compile: str = option(
        "off", help="torch.compile the network (default {default})", choices=COMPILE_CHOICES, **_SPEED
    )
    memory_format: str = option(
        "auto",
        help="default auto: channels-last (on CUDA, and on the CPU where measured faster)",
        choices=MEMORY_FORMATS,
        **_SPEED,
    )
    deterministic: bool = option(
        False, help="deterministic algorithms, no cuDNN autotuning (slower on CUDA)", switch=True, **_SPEED
    )
    threads: int | None = option(None, help="CPU threads per process (default: torch's)", read=positive_int, **_SPEED)

    def __post_init__(self) -> None:
        recipe = resolve_recipe(self.recipe, {name: getattr(self, name) for name in INGREDIENTS}, owner="TrainConfig")
        for name, value in recipe.ingredients().items():
            object.__setattr__(self, name, value)
        if self.epochs is None and self.max_steps is None:
            object.__setattr__(self, "epochs", PAPER_EPOCHS)
        _check(self, _CHECKS)
        for name in ("height", "width"):
            if getattr(self, name) % SIZE_MULTIPLE:
                raise ValueError(
                    f"TrainConfig.{name}: must be a multiple of {SIZE_MULTIPLE}, got {getattr(self, name)}"
                )
        betas = _pair("TrainConfig.betas", self.betas, positive=False)
        if not all(0.0 <= b < 1.0 for b in betas):
            raise ValueError(f"TrainConfig.betas: expected two numbers in [0, 1), got {self.betas!r}")
        object.__setattr__(self, "betas", betas)
        object.__setattr__(self, "lr_milestones", tuple(float(m) for m in self.lr_milestones))
        for name in _PATHS:
            if getattr(self, name) is not None:
                object.__setattr__(self, name, Path(getattr(self, name)))
        if self.pretrained and self.encoder not in IMAGENET_ENCODERS:
            raise ValueError(
                f"TrainConfig.pretrained: ImageNet weights exist for {' and '.join(IMAGENET_ENCODERS)}, "
                f"not {self.encoder} (the paper's encoder has no batch norm); choose --encoder tv-resnet18"
            )
        if not isinstance(self.augment, AugmentConfig):
            raise ValueError(f"TrainConfig.augment: expected an AugmentConfig, got {type(self.augment).__name__}")
        if self.mode == "supervised" and self.lidar_weight == 0:
            raise ValueError("TrainConfig: mode 'supervised' with lidar_weight 0 leaves only the smoothness term")

    def total_steps(self, batches_per_epoch: int) -> int:
        """Optimiser steps of the run: ``max_steps``, ``epochs x batches_per_epoch``, or the smaller of the two."""
        if not _is_int(batches_per_epoch) or batches_per_epoch < 1:
            raise ValueError(f"batches_per_epoch: expected an int >= 1, got {batches_per_epoch!r}")
        by_epochs = None if self.epochs is None else self.epochs * batches_per_epoch
        return min(b for b in (self.max_steps, by_epochs) if b is not None)

    def to_dict(self) -> dict:
        """The config as JSON values (paths as strings, pairs as lists)."""
        return json.loads(json.dumps(asdict(self), default=str))

    @classmethod
    def from_dict(cls, data: dict) -> TrainConfig:
        """Rebuild a config from :meth:`to_dict`'s output; unknown keys are an error."""
        if not isinstance(data, dict):
            raise ValueError(f"TrainConfig: expected a dict, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"TrainConfig: unknown keys {sorted(unknown)}; expected a subset of {sorted(known)}")
        values = dict(data)  # lists are taken for pairs: the checks make them tuples
        if isinstance(values.get("augment"), dict):
            unknown = set(values["augment"]) - {f.name for f in fields(AugmentConfig)}
            if unknown:
                raise ValueError(f"AugmentConfig: unknown keys {sorted(unknown)}")
            values["augment"] = AugmentConfig(**values["augment"])
        return cls(**values)


_PATHS = ("out", "cache", "init_from", "val_cache")
_CHECKS = (
    (("out",), _is_path, "a folder path"),
    (_PATHS[1:], lambda v: v is None or _is_path(v), "a file path or None"),
    _ints(("epochs", "max_steps", "lr_schedule_steps", "threads"), 1, optional=True),
    _ints(("batch_size", "height", "width", "decoder_channels", "checkpoint_every", "log_every", "image_every"), 1),
    _ints(("val_every",), 1),
    _ints(("seed",), 0),
    _ints(("workers",), 0, optional=True),
    (("lr", "eps", "lr_gamma"), lambda v: _is_number(v) and v > 0, "a finite number > 0"),
    (
        ("lr_milestones",),
        lambda v: isinstance(v, (tuple, list)) and all(_is_number(m) and 0 < m < 1 for m in v) and list(v) == sorted(v),
        "increasing fractions in (0, 1)",
    ),
    (("use_lr", "pretrained", "progress", "deterministic"), lambda v: isinstance(v, bool), "a bool"),
    _one_of("mode", MODES),
    _one_of("encoder", list(ENCODER_NAMES)),
    _one_of("device", DEVICES),
    _one_of("precision", PRECISIONS),
    _one_of("compile", COMPILE_CHOICES),
    _one_of("memory_format", MEMORY_FORMATS),
)

# What ``--resume`` may change: how a run executes, not what it computes (and the cache's place);
# ``max_steps`` (CONTINUES) continues it to more steps.
RESUMABLE = tagged(TrainConfig, "resumable")
CONTINUES = "max_steps"


def check_resume_options(given: Iterable[str], config_path: Path, command_flags: Iterable[str] = ()) -> None:
    """Refuse a ``--resume`` given options that would change the run: TrainConfig fields ``given`` and
    the command's own ``command_flags`` (``--preset``); the ValueError names ``config_path``."""
    fixed = [flag_name(TrainConfig, n) for n in given if n not in (*RESUMABLE, CONTINUES)] + list(command_flags)
    if fixed:
        accepted = ", ".join(flag_name(TrainConfig, n) for n in RESUMABLE)
        raise ValueError(
            f"--resume continues {config_path} exactly; it accepts only {accepted} and "
            f"{flag_name(TrainConfig, CONTINUES)} (to continue it), not {', '.join(fixed)}"
        )


def check_target_resize(config: TrainConfig, cache_rule: str | None) -> None:
    """Refuse a cache whose targets were resized (``cache_rule``; None: no cache file) by another rule
    than ``config.target_resize``; the message says how to proceed either way."""
    if cache_rule is not None and cache_rule != config.target_resize:
        raise ValueError(
            f"{config.cache}: its targets were resized with --target-resize {cache_rule}, but this run's recipe "
            f"({config.recipe}) expects {config.target_resize}; rebuild the cache with `kittiprep cache "
            f"--target-resize {config.target_resize}`, or pass --target-resize {cache_rule} to train on it as it is"
        )


# Named training presets: partial :class:`~semidepth.train.config.TrainConfig` values.
_PRESETTABLE = tuple(f.name for f in fields(TrainConfig) if f.name not in tagged(TrainConfig, "no-preset"))


@dataclass(frozen=True)
class Preset:
    """A named partial TrainConfig (``semidepth train --preset NAME``): a one-line ``summary`` and the
    ``values`` it sets, as ``((field, value), ...)`` pairs (a mapping is accepted), so that a preset is
    hashable and picklable. Raises ValueError, naming the preset, for a field it may not set or values
    a TrainConfig refuses."""

    name: str
    summary: str
    values: tuple[tuple[str, object], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Preset.name: expected a non-empty string, got {self.name!r}")
        pairs = tuple(self.values.items()) if isinstance(self.values, Mapping) else tuple(tuple(p) for p in self.values)
        unknown = [k for k, _ in pairs if k not in _PRESETTABLE]
        if unknown:
            raise ValueError(
                f"preset {self.name!r}: {unknown} are not TrainConfig fields a preset sets; expected some of "
                f"{_PRESETTABLE}"
            )
        if len({k for k, _ in pairs}) != len(pairs):
            raise ValueError(f"preset {self.name!r}: a field is set twice in {[k for k, _ in pairs]}")
        object.__setattr__(self, "values", pairs)
        try:
            self.config(out=Path(self.name))
        except ValueError as exc:
            raise ValueError(f"preset {self.name!r}: {exc}") from None

    def options(self) -> dict[str, object]:
        return dict(self.values)

    def config(self, out: str | Path, cache: str | Path | None = None, **overrides: object) -> TrainConfig:
        return TrainConfig(out=out, cache=cache, **(self.options() | overrides))

    def with_overrides(self, **overrides: object) -> Preset:
        return Preset(self.name, self.summary, self.options() | overrides)

    def __getitem__(self, name: str) -> object:
        """The value a run of this preset has for field ``name`` (the preset's, the default or the recipe's)."""
        if name not in _PRESETTABLE:
            raise KeyError(f"{name!r}: not a TrainConfig field a preset sets; expected one of {_PRESETTABLE}")
        return getattr(self.config(out=Path(self.name)), name)


PAPER = Preset("paper", "the paper's setting: ResNet50, 256 x 512, batch 8, 25 epochs, Adam 1e-4 halved at 60% and 80%")
# The demo's choices (bench/results/demo.md): LiDAR weight 5 in place of the released
# recipe's 15 leaves the photometric terms more of the far field, where no target reaches;
# a checkpoint every quarter of its 600 steps, TensorBoard images at half and at the end.
DEMO = Preset(
    "demo",
    "the demo's training, sized for a CPU: ResNet18, 64 x 128, batch 4, 600 steps, "
    "recipe released with LiDAR weight 5, lr 3e-4",
    dict(
        encoder="resnet18",
        height=64,
        width=128,
        batch_size=4,
        max_steps=600,
        recipe="released",
        lidar_weight=5.0,
        lr=3e-4,
        val_every=100,
        checkpoint_every=150,
        log_every=10,
        image_every=300,
        progress=False,
    ),
)
# The ablation's 300 steps are read off its learning curve (bench/results/ablation.md).
ABLATION = Preset(
    "ablation",
    "every run of the ablation in simulation: ResNet18, 64 x 128, batch 4, 300 steps, lr 3e-4",
    dict(encoder="resnet18", height=64, width=128, batch_size=4, max_steps=300, lr=3e-4),
)
# A small real-data run, no choice tuned on the frames it is scored on: the demo's recipe and lr
# at twice its resolution (real frames carry detail 64 x 128 loses); the paper's encoder (no
# download); z-buffer targets (the nearest LiDAR point of a pixel, not one from behind a foreground
# edge); 600 steps, what its budget allows (bench/results/real_learning.md).
REAL_SMALL = Preset(
    "real-small",
    "a small real-data run, sized for a CPU: ResNet18, 128 x 256, batch 4, 600 steps, "
    "recipe released with LiDAR weight 5, lr 3e-4, z-buffer targets",
    dict(
        encoder="resnet18",
        height=128,
        width=256,
        batch_size=4,
        max_steps=600,
        **{k: DEMO.options()[k] for k in ("recipe", "lidar_weight", "lr")},
        target_resize="zbuffer",
        checkpoint_every=200,
        log_every=10,
        image_every=300,
    ),
)
PRESETS: dict[str, Preset] = {p.name: p for p in (PAPER, DEMO, ABLATION, REAL_SMALL)}


def preset(name: str) -> Preset:
    if name not in PRESETS:
        raise ValueError(f"preset: expected one of {tuple(PRESETS)}, got {name!r}")
    return PRESETS[name]


@dataclass(frozen=True)
class PresetOption:
    """A command-line ``flag`` (value in ``args.<flag without dashes>``) that overrides the TrainConfig
    ``field`` of a preset (the pipelines' training options), read as that field's own flag is."""

    flag: str
    field: str

    def __post_init__(self) -> None:
        if self.field not in flags(TrainConfig) or self.field not in _PRESETTABLE:
            raise ValueError(f"PresetOption {self.flag}: {self.field!r} is not a TrainConfig option a preset sets")

    @property
    def dest(self) -> str:
        return self.flag[2:].replace("-", "_")


def overridden(base: Preset, args, options: tuple[PresetOption, ...]) -> Preset:
    """``base`` with the options given on top; a refused value names the option as given
    (``--width: must be a multiple of 64, got 100``), not the TrainConfig field."""
    try:
        given = {o.field: getattr(args, o.dest) for o in options if getattr(args, o.dest, None) is not None}
        return base.with_overrides(**given)
    except ValueError as exc:
        message = str(exc)
        for o in options:
            message = message.replace(f"TrainConfig.{o.field}:", f"{o.flag}:")
        raise ValueError(message) from None
