"""Where a new run's weights start: at random (seeded), from torchvision's ImageNet weights, or from a model.

``init_from`` (``--init-from MODEL``): every weight of a ``depth_net.pt`` or ``checkpoint.pt`` whose
network is the run's; optimiser, schedule, step count and data order start afresh (``pretrained``
then only says that the network ImageNet-normalises its input). ``pretrained`` alone: the
ImageNet weights in the encoder, the decoder at random. :func:`starting_weights` reads or fetches
them before the run writes anything, so a bad source refuses the run with no files. A resumed run
takes its weights from its checkpoint instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

from torch import Tensor

from semidepth.models.depth_net import DepthNet, DepthNetConfig
from semidepth.models.imagenet_weights import check_imagenet_config, imagenet_encoder_state, imagenet_origin
from semidepth.models.model_file import read_model_file

ENCODER_PREFIX = "encoder."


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
    weights, checked against its network.

    Raises:
        FileNotFoundError: ``init_from`` does not exist.
        CheckpointError: it is not a model file nor a checkpoint (or damaged).
        InitFromError: its network is not the run's.
        PretrainedWeightsError: the ImageNet weights cannot be fetched or do not fit.
    """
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
