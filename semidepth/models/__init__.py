"""SemiDepth networks: Monodepth-style residual encoder-decoders predicting inverse depth."""

from semidepth.models.decoder import NUM_SCALES, DepthDecoder
from semidepth.models.depth_net import DepthNet, DepthNetConfig, count_parameters
from semidepth.models.encoders import ResidualEncoder
from semidepth.models.model_file import (
    ModelDescription,
    ModelFile,
    load_depth_net,
    read_model_file,
    save_depth_net,
)

__all__ = [
    "NUM_SCALES",
    "DepthDecoder",
    "DepthNet",
    "DepthNetConfig",
    "ModelDescription",
    "ModelFile",
    "ResidualEncoder",
    "count_parameters",
    "load_depth_net",
    "read_model_file",
    "save_depth_net",
]
