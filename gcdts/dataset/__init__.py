"""The GCD-TS dataset on disk: layout, manifest, atomic sample writes, seeds, splits."""

from gcdts.dataset.store import (FORMAT_VERSION, VIEWS, Dataset, DatasetError, Manifest,
                                 atomic_write_bytes, atomic_write_json, check_sample_id,
                                 derive_seed, open_dataset, parse_shard, read_dataset_json,
                                 select_shard, sha256_file, shard_of, split_of)

__all__ = ["FORMAT_VERSION", "VIEWS", "Dataset", "DatasetError", "Manifest", "atomic_write_bytes",
           "atomic_write_json", "check_sample_id", "derive_seed", "open_dataset", "parse_shard",
           "read_dataset_json", "select_shard", "sha256_file", "shard_of", "split_of"]
