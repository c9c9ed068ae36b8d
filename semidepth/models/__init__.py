"""SemiDepth networks: Monodepth-style residual encoder-decoders predicting inverse depth."""

from semidepth.models.decoder import NUM_SCALES, DepthDecoder
from semidepth.models.depth_net import (
    DepthNet,
    DepthNetConfig,
    count_parameters,
    load_depth_net,
    save_depth_net,
)
from semidepth.models.encoders import ResidualEncoder

__all__ = [
    "NUM_SCALES",
    "DepthDecoder",
    "DepthNet",
    "DepthNetConfig",
    "ResidualEncoder",
    "count_parameters",
    "load_depth_net",
    "save_depth_net",
]
