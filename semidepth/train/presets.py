"""Named training presets: partial :class:`~semidepth.train.config.TrainConfig` values.

A preset names the fields it sets; every other field keeps TrainConfig's default, and
any field may be overridden on top. It is the one form in which a setting of the trainer
is written down: ``semidepth train --preset NAME``, ``python -m pipelines demo``, the
ablation and the benchmark scripts all build their configs from one.

=========  ==============================================================================
preset     what it trains
=========  ==============================================================================
paper      the paper's setting (Amiri et al., Monodepth): ResNet50, 256 x 512, batch 8,
           25 epochs, Adam 1e-4 halved at 60% and 80% of the run (TrainConfig's defaults)
demo       the demo's training, within its budget of 10 minutes on a 2-core CPU:
           ResNet18 at 64 x 128, batch 4, 600 steps, the ``released`` recipe with LiDAR
           weight 5, learning rate 3e-4 (``bench/results/demo.md``)
ablation   every run of the ablation in simulation: ResNet18 at 64 x 128, batch 4,
           300 steps, learning rate 3e-4 (``bench/results/ablation.md``)
real-small a small run on real frames within 15 CPU minutes on 2 cores: the demo's
           recipe at 128 x 256, 600 steps, z-buffer targets (``bench/results/real_learning.md``)
=========  ==============================================================================

Example::

    config = preset("demo").config(out=Path("runs/x"), cache=Path("train.h5"), max_steps=200)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path

from kitbase.options import flags, reader, tagged
from semidepth.train.config import TrainConfig

_PRESETTABLE = tuple(f.name for f in fields(TrainConfig) if f.name not in tagged(TrainConfig, "no-preset"))


@dataclass(frozen=True)
class Preset:
    """A named partial TrainConfig.

    Attributes:
        name: what it is called (``semidepth train --preset NAME``).
        summary: one line saying what it trains and where its choice is measured.
        values: ``((field, value), ...)``: the TrainConfig fields it sets (a mapping is
            accepted and stored as pairs, so that a preset is hashable and picklable).

    Raises:
        ValueError: a field that is not TrainConfig's (or is ``out`` / ``cache``), or
            values a TrainConfig refuses; the message names the preset.
    """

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
        """``{field: value}`` of the fields the preset sets (the keyword arguments of TrainConfig)."""
        return dict(self.values)

    def config(self, out: str | Path, cache: str | Path | None = None, **overrides: object) -> TrainConfig:
        """The TrainConfig of a run: the preset's values, then ``overrides`` on top."""
        return TrainConfig(out=out, cache=cache, **(self.options() | overrides))

    def with_overrides(self, **overrides: object) -> Preset:
        """The same preset with some fields set otherwise (checked like any preset)."""
        return Preset(self.name, self.summary, self.options() | overrides)

    def __getitem__(self, name: str) -> object:
        """The value a run of this preset has for field ``name``: the preset's, else the one
        TrainConfig resolves (its default, or the recipe's for an ingredient)."""
        if name not in _PRESETTABLE:
            raise KeyError(f"{name!r}: not a TrainConfig field a preset sets; expected one of {_PRESETTABLE}")
        return getattr(self.config(out=Path(self.name)), name)


PAPER = Preset("paper", "the paper's setting: ResNet50, 256 x 512, batch 8, 25 epochs, Adam 1e-4 halved at 60% and 80%")
# The demo's choices (bench/results/demo.md): LiDAR weight 5 in place of the released
# recipe's 15 leaves the photometric terms more of the far field, where no target reaches;
# a checkpoint every quarter of its 600 steps, TensorBoard images at half and at the end.
DEMO = Preset(
    "demo",
    "the demo's training within 10 minutes on a 2-core CPU: ResNet18, 64 x 128, batch 4, 600 steps, "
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
# A small real-data run, each choice on principle and none tuned on the frames it is scored on:
# the demo's recipe and learning rate (measured on the synthetic world, bench/results/demo.md)
# at twice its resolution, as real frames carry detail that 64 x 128 loses; the paper's
# encoder, which needs no download (tv-resnet18 --pretrained starts from ImageNet where the
# weights can be fetched); z-buffer target resizing, which keeps the nearest LiDAR point of a
# target pixel rather than one from behind a foreground edge; and 600 steps, the length its
# budget allows (bench/results/real_learning.md).
REAL_SMALL = Preset(
    "real-small",
    "a small real-data run within 15 CPU minutes on 2 cores: ResNet18, 128 x 256, batch 4, 600 steps, "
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
    """The preset called ``name``.

    Raises:
        ValueError: no preset has that name; the message lists them.
    """
    if name not in PRESETS:
        raise ValueError(f"preset: expected one of {tuple(PRESETS)}, got {name!r}")
    return PRESETS[name]


@dataclass(frozen=True)
class PresetOption:
    """A command-line flag that overrides one field of a preset (the pipelines' training options).
    Its value is read as ``semidepth train`` reads the field's own flag (the TrainConfig declaration).

    Attributes:
        flag: ``--steps``; its value lands in ``args.<flag without dashes>``.
        field: the TrainConfig field it sets, ``max_steps``.
        help: what it does; :func:`add_preset_options` adds the preset's default.
    """

    flag: str
    field: str
    help: str

    def __post_init__(self) -> None:
        if self.field not in flags(TrainConfig) or self.field not in _PRESETTABLE:
            raise ValueError(f"PresetOption {self.flag}: {self.field!r} is not a TrainConfig option a preset sets")

    @property
    def dest(self) -> str:
        return self.flag[2:].replace("-", "_")


def add_preset_options(parser, base: Preset, options: tuple[PresetOption, ...]) -> None:
    """Add each option to ``parser`` (default None: the preset's value), its help naming that value."""
    for o in options:
        default = "" if base[o.field] is None else f" (default {base[o.field]}, the {base.name} preset's)"
        parser.add_argument(o.flag, type=reader(TrainConfig, o.field), default=None, help=o.help + default)


def given_options(args, options: tuple[PresetOption, ...]) -> dict[str, object]:
    """``{field: value}`` of the options given on the command line (the overrides of the preset)."""
    return {o.field: getattr(args, o.dest) for o in options if getattr(args, o.dest, None) is not None}


def overridden(base: Preset, args, options: tuple[PresetOption, ...]) -> Preset:
    """``base`` with the options given on the command line on top (:func:`given_options`).

    Raises:
        ValueError: a value the trainer refuses, naming the option as the user gave it
            (``--width: must be a multiple of 64, got 100``), not the TrainConfig field.
    """
    try:
        return base.with_overrides(**given_options(args, options))
    except ValueError as exc:
        message = str(exc)
        for o in options:
            message = message.replace(f"TrainConfig.{o.field}:", f"{o.flag}:")
        raise ValueError(message) from None
