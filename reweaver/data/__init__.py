"""Reading gcdts datasets for training: the index (pure numpy) and the torch dataset/collate."""

from reweaver.data.reader import (VIEWS, Entry, Index, Limits, index_dataset, load_npz, load_views,
                                  targets_from_arrays)

__all__ = ["VIEWS", "Entry", "Index", "Limits", "index_dataset", "load_npz", "load_views",
           "targets_from_arrays"]
