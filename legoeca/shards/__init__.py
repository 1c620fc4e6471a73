"""LEGO-ECA shards: schema, atomic writer, manifest, streaming reader and validation.

This package's ``__all__`` is the shards' public API (docs/reference/public-api.md): reading a
dataset (``open_dataset``, ``shard_examples``, ``shard_manual_entries``, ``read_manifest``),
files opened once per process for loader workers (``ProcessHandles``), and the append API a
model's own files of prepared tensors use to be as reproducible as a shard
(``create_table_file``, ``append_rows``, ``sha256_file``; written atomically with
:mod:`legoeca.atomic`). The torch `Dataset` lives in `legoeca.shards.torch_dataset` (the only
module importing torch).
"""

from .handles import ProcessHandles
from .manifest import Manifest, ShardEntry, legoeca_version, read_manifest
from .reader import (
    DatasetReader,
    Example,
    ManualEntry,
    open_dataset,
    shard_examples,
    shard_manual_entries,
)
from .schema import SCHEMA_VERSION, SPLITS, ManualRecord, unpack_occupancy
from .validate import validate
from .writer import ShardInfo, ShardWriter, append_rows, create_table_file, sha256_file

__all__ = [
    "SCHEMA_VERSION",
    "SPLITS",
    "DatasetReader",
    "Example",
    "Manifest",
    "ManualEntry",
    "ManualRecord",
    "ProcessHandles",
    "ShardEntry",
    "ShardInfo",
    "ShardWriter",
    "append_rows",
    "create_table_file",
    "legoeca_version",
    "open_dataset",
    "read_manifest",
    "sha256_file",
    "shard_examples",
    "shard_manual_entries",
    "unpack_occupancy",
    "validate",
]
