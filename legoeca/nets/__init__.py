"""Torch networks shared by learned correctors and assemblers (docs/models/scanet.md).

Importing this package imports torch; nothing outside learned models should import it.
"""

from .blocks import ConvBnRelu, Residual
from .detr import DetrDecoderLayer, DetrEncoderLayer
from .hourglass import ShapeConditionedHourglass
from .resnet import SmallResNet
from .voxels import ShapeEncoder, VoxelCodeEncoder, project_to_image

__all__ = [
    "ConvBnRelu",
    "DetrDecoderLayer",
    "DetrEncoderLayer",
    "Residual",
    "ShapeConditionedHourglass",
    "ShapeEncoder",
    "SmallResNet",
    "VoxelCodeEncoder",
    "project_to_image",
]
