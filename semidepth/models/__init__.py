"""SemiDepth networks: Monodepth-style residual encoder-decoders predicting inverse depth.
:mod:`semidepth.models.imagenet_weights` is imported where needed: the one module that may
reach the network."""

from semidepth.models.decoder import NUM_SCALES, DepthDecoder
from semidepth.models.depth_net import ENCODER_NAMES, IMAGENET_ENCODERS, DepthNet, DepthNetConfig, count_parameters
from semidepth.models.encoders import ResidualEncoder
from semidepth.models.imagenet_resnet import ImageNetResNet
from semidepth.models.model_file import ModelDescription, ModelFile, load_depth_net, read_model_file, save_depth_net

__all__ = [
    "NUM_SCALES",
    "DepthDecoder",
    "DepthNet",
    "DepthNetConfig",
    "ENCODER_NAMES",
    "IMAGENET_ENCODERS",
    "ImageNetResNet",
    "ModelDescription",
    "ModelFile",
    "ResidualEncoder",
    "count_parameters",
    "load_depth_net",
    "read_model_file",
    "save_depth_net",
]
