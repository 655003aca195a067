"""The torch side of the reader: ``GarmentDataset`` (one sample per item, read lazily),
``collate`` (padding with masks) and ``EpochSampler`` (deterministic order, resumable).

Randomness (augmentation, order) never comes from a worker's global state: an item's generator
is seeded from (seed, epoch, index) and an epoch's order from (seed, epoch), so the same run
gives the same batches whatever the number of loader workers, and a resumed run continues
exactly where it stopped.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from reweaver.config import Config
from reweaver.data.reader import (Index, Limits, index_dataset, load_npz, load_views, photometric,
                                  rotate_views, targets_from_arrays)


def limits_of(cfg: Config) -> Limits:
    d, f = cfg.model.decoder, cfg.model.flatten
    return Limits(patches=d.patch_queries, curves=d.curve_queries, edges_per_panel=f.max_edges)


class GarmentDataset(Dataset):
    """Item i → ``{"id", "images" [4, 3, H, W] normalised, targets (see targets_from_arrays)}``."""

    def __init__(self, index: Index, image_size: int, *, augment_views: bool = False,
                 photometric_strength: float = 0.0, seed: int = 0, stats: dict | None = None):
        self.index = index
        self.image_size = image_size
        self.augment_views = augment_views
        self.photometric = photometric_strength
        self.seed = seed
        self.epoch = 0
        st = stats or index.stats
        self.mean = np.asarray(st["mean"], np.float32)
        self.std = np.asarray(st["std"], np.float32)

    @classmethod
    def open(cls, root, split: str, cfg: Config, *, augment: bool = False, seed: int = 0,
             stats: dict | None = None) -> "GarmentDataset":
        index = index_dataset(root, split, limits_of(cfg), need_stats=stats is None)
        return cls(index, cfg.model.encoder.image_size,
                   augment_views=augment and cfg.data.augment_views,
                   photometric_strength=cfg.data.photometric if augment else 0.0,
                   seed=seed, stats=stats)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.index.entries)

    def __getitem__(self, i: int) -> dict:
        entry = self.index.entries[i]
        views = load_views(entry, self.image_size)
        targets = targets_from_arrays(load_npz(entry))
        rng = np.random.default_rng([self.seed, self.epoch, i])
        if self.augment_views:
            views, targets = rotate_views(views, targets, int(rng.integers(4)))
        views = photometric(views, rng, self.photometric)
        views = (views - self.mean) / self.std
        item = {k: torch.from_numpy(np.ascontiguousarray(v)) if isinstance(v, np.ndarray)
                else v for k, v in targets.items()}
        item["images"] = torch.from_numpy(np.ascontiguousarray(views.transpose(0, 3, 1, 2)))
        item["id"] = entry.id
        return item


def _pad(tensors: list[torch.Tensor], fill=0) -> torch.Tensor:
    """Stack along a new dim 0, padding every dim to the maximum."""
    shape = [len(tensors)] + [max(t.shape[d] for t in tensors) for d in range(tensors[0].dim())]
    out = tensors[0].new_full(shape, fill)
    for i, t in enumerate(tensors):
        out[(i,) + tuple(slice(0, s) for s in t.shape)] = t
    return out


def collate(items: list[dict]) -> dict:
    """Pad a list of items into a batch; masks mark the real entries.

    ``images`` [B, 4, 3, H, W]; ``curve_points`` [B, Cm, n, 3] + ``curve_mask`` [B, Cm];
    ``patch_points`` [B, Pm, N, 3] + ``patch_mask``; ``adjacency`` [B, Pm, Cm];
    ``edge_points`` [B, Em, n, 2] + ``edge_mask``; ``edge_curve``/``edge_panel`` [B, Em] (−1
    padding); ``panel_edges``/``panel_edge_occurrence`` [B, Pm, K] (−1 / 0 padding);
    ``panel_scale`` [B, Pm]; ``ids``.
    """
    def mask(key, dim=0):
        return _pad([torch.ones(it[key].shape[dim], dtype=torch.bool) for it in items], False)
    batch = {"ids": [it["id"] for it in items],
             "images": torch.stack([it["images"] for it in items]),
             "curve_points": _pad([it["curve_points"] for it in items]),
             "curve_mask": mask("curve_points"),
             "patch_points": _pad([it["patch_points"] for it in items]),
             "patch_mask": mask("patch_points"),
             "adjacency": _pad([it["adjacency"] for it in items]),
             "edge_points": _pad([it["edge_points"] for it in items]),
             "edge_mask": mask("edge_points"),
             "edge_curve": _pad([it["edge_curve"] for it in items], -1),
             "edge_panel": _pad([it["edge_panel"] for it in items], -1),
             "edge_reversed": _pad([it["edge_reversed"] for it in items], False),
             "panel_edges": _pad([it["panel_edges"] for it in items], -1),
             "panel_edge_occurrence": _pad([it["panel_edge_occurrence"] for it in items], 0),
             "panel_scale": _pad([it["panel_scale"] for it in items]),
             "panel_center": _pad([it["panel_center"] for it in items]),
             "norm_center": torch.stack([it["norm_center"] for it in items]),
             "norm_scale": torch.tensor([float(it["norm_scale"]) for it in items])}
    return batch


def to_device(batch: dict, device) -> dict:
    return {k: v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v
            for k, v in batch.items()}


class EpochSampler(Sampler[int]):
    """Indices of one epoch: a permutation from (seed, epoch) (or the identity when not
    shuffling), cut into global batches of ``batch_size · world`` of which this rank takes its
    contiguous share; starts at global batch ``start_batch`` (resume). The last partial global
    batch is dropped when ``drop_last`` (training), so every rank sees the same number of
    batches."""

    def __init__(self, n: int, batch_size: int, *, seed: int = 0, epoch: int = 0,
                 shuffle: bool = True, rank: int = 0, world: int = 1, start_batch: int = 0,
                 drop_last: bool = True):
        self.n, self.batch_size, self.seed, self.epoch = n, batch_size, seed, epoch
        self.shuffle, self.rank, self.world = shuffle, rank, world
        self.start_batch, self.drop_last = start_batch, drop_last

    def global_batches(self) -> int:
        g = self.batch_size * self.world
        return self.n // g if self.drop_last else -(-self.n // g)

    def __iter__(self):
        if self.shuffle:
            order = np.random.default_rng([self.seed, self.epoch, 7]).permutation(self.n)
        else:
            order = np.arange(self.n)
        g = self.batch_size * self.world
        for b in range(self.start_batch, self.global_batches()):
            chunk = order[b * g:(b + 1) * g]
            mine = chunk[self.rank * self.batch_size:(self.rank + 1) * self.batch_size]
            yield from (int(i) for i in mine)

    def __len__(self) -> int:
        return max(0, self.global_batches() - self.start_batch) * self.batch_size

