"""LEGO-ECA shards: schema, atomic writer, manifest, streaming reader and validation.

The torch `Dataset` lives in `legoeca.shards.torch_dataset` (the only module importing torch).
"""

from .manifest import Manifest, ShardEntry, read_manifest
from .reader import DatasetReader, Example, ManualEntry, open_dataset, shard_examples
from .schema import SCHEMA_VERSION, SPLITS, ManualRecord, unpack_occupancy
from .validate import validate
from .writer import ShardInfo, ShardWriter

__all__ = [
    "SCHEMA_VERSION",
    "SPLITS",
    "DatasetReader",
    "Example",
    "Manifest",
    "ManualEntry",
    "ManualRecord",
    "ShardEntry",
    "ShardInfo",
    "ShardWriter",
    "open_dataset",
    "read_manifest",
    "shard_examples",
    "unpack_occupancy",
    "validate",
]
