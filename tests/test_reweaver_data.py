"""The reweaver dataset reader on real GCD samples (mock-rendered): what it refuses and skips,
the targets' frames, padding, augmentation that keeps targets right, deterministic items."""

from __future__ import annotations

import hashlib
import json
import shutil

import numpy as np
import pytest
import torch

from reweaver.config import preset
from reweaver.data.dataset import EpochSampler, GarmentDataset, collate
from reweaver.data.reader import (VIEW_AZIMUTH, VIEWS, Limits, index_dataset, load_npz,
                                  rotate_views, targets_from_arrays)
from reweaver.errors import DatasetFormatError


@pytest.fixture()
def ds_copy(tiny_dataset, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(tiny_dataset, root)
    return root


def _append(root, rec):
    with open(root / "manifest.jsonl", "a") as fh:
        fh.write(json.dumps(rec) + "\n")


def test_reads_every_sample_of_a_good_dataset(tiny_dataset):
    idx = index_dataset(tiny_dataset, "all")
    assert len(idx.entries) == 5 and not idx.skipped
    splits = json.loads((tiny_dataset / "splits.json").read_text())
    assert index_dataset(tiny_dataset, "train").ids == splits["train"]


def test_refuses_an_unknown_major_version(ds_copy):
    info = json.loads((ds_copy / "dataset.json").read_text())
    info["format_version"] = "2.0"
    (ds_copy / "dataset.json").write_text(json.dumps(info))
    with pytest.raises(DatasetFormatError, match=r"format version 2\.0 is not supported"):
        index_dataset(ds_copy, "all")
    info["format_version"] = "1.7"            # a newer minor version reads
    (ds_copy / "dataset.json").write_text(json.dumps(info))
    assert len(index_dataset(ds_copy, "all").entries) == 5


def test_needs_splits_and_stats(ds_copy):
    (ds_copy / "stats.json").unlink()
    with pytest.raises(DatasetFormatError, match="stats.json"):
        index_dataset(ds_copy, "all")
    (ds_copy / "splits.json").unlink()
    with pytest.raises(DatasetFormatError, match="splits.json"):
        index_dataset(ds_copy, "all", need_stats=False)


def test_torn_samples_are_skipped_or_refused_naming_the_sample(ds_copy):
    ids = sorted(p.name for p in (ds_copy / "samples").iterdir())
    (ds_copy / "samples" / ids[0] / "views" / "left.png").unlink()
    idx = index_dataset(ds_copy, "all")
    assert idx.skipped == {ids[0]: "torn sample: missing views/left.png"}
    assert "1 skipped" in idx.summary()
    # a truncated npz is caught when the sample is read, with the sample's name
    npz = ds_copy / "samples" / ids[1] / "annotation.npz"
    npz.write_bytes(npz.read_bytes()[:1000])
    entry = next(e for e in idx.entries if e.id == ids[1])
    with pytest.raises(DatasetFormatError, match=rf"sha256.*\(sample {ids[1]}\)"):
        load_npz(entry)


def test_stale_and_failed_annotations_are_skipped(ds_copy):
    ids = sorted(p.name for p in (ds_copy / "samples").iterdir())
    # 1. re-rendered after annotation: the render line records new cameras
    cams = ds_copy / "samples" / ids[0] / "cameras.json"
    cams.write_text(cams.read_text().replace(" ", "  "))
    _append(ds_copy, {"id": ids[0], "stage": "render", "status": "done",
                      "files": {"cameras.json": hashlib.sha256(cams.read_bytes()).hexdigest()}})
    # 2. a failed re-annotation (the old files stay, the last annotate line says failed)
    _append(ds_copy, {"id": ids[1], "stage": "annotate", "status": "failed",
                      "error": {"type": "AnnotationError", "message": "degenerate stitch"}})
    # 3. annotation.json replaced by another run's (digest disagrees with the manifest)
    meta_path = ds_copy / "samples" / ids[2] / "annotation.json"
    meta = json.loads(meta_path.read_text())
    meta["inputs_digest"] = "0" * 64
    meta_path.write_text(json.dumps(meta))
    idx = index_dataset(ds_copy, "all")
    assert idx.skipped[ids[0]].startswith("stale annotation: cameras.json changed")
    assert idx.skipped[ids[1]] == "annotation failed: degenerate stitch"
    assert idx.skipped[ids[2]].startswith("stale annotation: annotation.json is not")
    assert len(idx.entries) == 2


def test_samples_the_preset_cannot_hold_are_skipped_with_a_reason(tiny_dataset):
    idx = index_dataset(tiny_dataset, "all", Limits(patches=10, curves=60, edges_per_panel=40))
    # rand_0AAY3NQH8J: 27 panels; rand_ZQFHURJ27G: 16 panels
    assert idx.skipped["rand_0AAY3NQH8J"] == "too many panels: 27 > 10 patch queries"
    assert idx.skipped["rand_ZQFHURJ27G"] == "too many panels: 16 > 10 patch queries"
    assert len(idx.entries) == 3
    idx = index_dataset(tiny_dataset, "all", Limits(curves=40))
    assert idx.skipped["rand_ZQFHURJ27G"] == "too many curves: 58 > 40 curve queries"


def test_index_reads_no_arrays(tiny_dataset, monkeypatch):
    # a 100k-sample dataset opens from the small JSON files only
    monkeypatch.setattr(np, "load", lambda *a, **k: pytest.fail("index_dataset read an array"))
    assert len(index_dataset(tiny_dataset, "all").entries) == 5


def test_targets_are_in_reweavers_frames(tiny_dataset):
    idx = index_dataset(tiny_dataset, "all")
    for e in idx.entries:
        a = load_npz(e)
        t = targets_from_arrays(a)
        assert np.linalg.norm(t["patch_points"], axis=-1).max() <= 1.0 + 1e-5
        assert np.linalg.norm(t["curve_points"], axis=-1).max() <= 1.0 + 1e-5
        assert np.abs(t["edge_points"]).max() == pytest.approx(1.0, abs=1e-5)
        # back to metres exactly
        ep = a["edge_panel"]
        back = t["edge_points"] * a["panel_scale"][ep][:, None, None] + a["panel_center"][ep][:, None]
        assert np.allclose(back, a["edge_points"], atol=1e-6)
        # each panel's edges in loop order: consecutive edges meet
        for k in range(t["panel_edges"].shape[0]):
            ids = t["panel_edges"][k][t["panel_edges"][k] >= 0]
            ends = a["edge_points"][ids, -1]
            starts = a["edge_points"][np.roll(ids, -1), 0]
            assert np.abs(ends - starts).max() < 1e-5
        # darts: a curve bounding a panel twice has occurrences 0 and 1
        for k in range(t["panel_edges"].shape[0]):
            ids = t["panel_edges"][k][t["panel_edges"][k] >= 0]
            curves = t["edge_curve"][ids]
            occ = t["panel_edge_occurrence"][k][:len(ids)]
            for c in set(curves.tolist()):
                assert sorted(occ[curves == c].tolist()) == list(range(int((curves == c).sum())))


def test_collate_pads_with_masks(tiny_dataset):
    cfg = preset("tiny")
    ds = GarmentDataset.open(tiny_dataset, "all", cfg)
    items = [ds[i] for i in range(len(ds))]
    b = collate(items)
    P = [it["patch_points"].shape[0] for it in items]
    assert b["patch_mask"].sum(1).tolist() == P
    assert b["images"].shape == (5, 4, 3, 56, 56)
    for i, it in enumerate(items):
        C, E = it["curve_points"].shape[0], it["edge_points"].shape[0]
        assert torch.equal(b["curve_points"][i, :C], it["curve_points"])
        assert not b["curve_mask"][i, C:].any() and (b["edge_curve"][i, E:] == -1).all()
        assert (b["panel_edges"][i, P[i]:] == -1).all()
    # images are normalised with the dataset's statistics
    st = json.loads((tiny_dataset / "stats.json").read_text())
    raw = (b["images"] * torch.tensor(st["std"])[:, None, None] + torch.tensor(st["mean"])[:, None, None])
    assert raw.min() >= -1e-5 and raw.max() <= 1 + 1e-5


def _camera_centres(sample):
    cams = json.loads((sample / "cameras.json").read_text())["views"]
    return {c["name"]: -np.asarray(c["R"]).T @ np.asarray(c["t"]) for c in cams}


def test_view_rotation_keeps_images_and_targets_consistent(tiny_dataset):
    idx = index_dataset(tiny_dataset, "all")
    e = idx.entries[0]
    a = load_npz(e)
    t = targets_from_arrays(a)
    views = np.arange(4)[:, None, None, None] * np.ones((4, 2, 2, 3))
    centres = _camera_centres(e.folder)
    c0, s = a["norm_center"], float(a["norm_scale"][0])
    for k in range(4):
        v2, t2 = rotate_views(views, t, k)
        R = np.linalg.lstsq(t["curve_points"].reshape(-1, 3), t2["curve_points"].reshape(-1, 3),
                            rcond=None)[0].T
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-4)        # a rotation about y
        for slot, view in enumerate(VIEWS):
            src = VIEWS[int(v2[slot, 0, 0, 0])]                   # which camera sits here now
            cam = R @ ((centres[src] - c0) / s)                   # its centre in the new frame
            az = np.degrees(np.arctan2(cam[0], cam[2])) % 360
            diff = (az - VIEW_AZIMUTH[view] + 180) % 360 - 180
            assert abs(diff) < 1.0, (k, view, src, az)           # (a 90° error if wrong)
        assert np.allclose(t2["edge_points"], t["edge_points"])  # 2D panels unchanged


def test_items_are_deterministic_per_seed_epoch_and_index(tiny_dataset):
    cfg = preset("tiny").with_overrides(["data.augment_views=true", "data.photometric=0.2"])
    a = GarmentDataset.open(tiny_dataset, "all", cfg, augment=True, seed=3)
    b = GarmentDataset.open(tiny_dataset, "all", cfg, augment=True, seed=3)
    assert torch.equal(a[2]["images"], b[2]["images"])
    b.set_epoch(1)
    assert not torch.equal(a[2]["images"], b[2]["images"])


def test_epoch_sampler_partitions_and_resumes():
    full = list(EpochSampler(23, 4, seed=1, epoch=2))
    assert len(full) == 20 and len(set(full)) == 20            # 5 whole batches, no repeats
    assert list(EpochSampler(23, 4, seed=1, epoch=2, start_batch=2)) == full[8:]
    # two ranks take disjoint halves of every global batch
    r0 = list(EpochSampler(23, 2, seed=1, epoch=2, rank=0, world=2))
    r1 = list(EpochSampler(23, 2, seed=1, epoch=2, rank=1, world=2))
    assert sorted(r0 + r1) == sorted(full)
    assert [x for i in range(5) for x in r0[2 * i:2 * i + 2] + r1[2 * i:2 * i + 2]] == full
