"""Training: exact resume after kill -9, DDP gradients equal single-process ones, a non-finite
loss stops the run with its step and samples, checkpoints and pretrained weights load safely."""

from __future__ import annotations

import csv
import os
import pickle
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from reweaver.checkpoint import load_checkpoint, load_model
from reweaver.config import preset
from reweaver.errors import CheckpointError, NonFiniteLossError
from reweaver.models.encoder import DinoV2, load_dinov2
from reweaver.train import TrainOptions, lr_factor, train

REPO = Path(__file__).resolve().parents[1]


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _train_cmd(data, out, steps, extra=()):
    return [sys.executable, "-m", "reweaver", "-q", "train", "--data", str(data), "--preset",
            "tiny", "--set", "optim.batch_size=2", "--out", str(out), "--steps", str(steps),
            "--checkpoint-every", "3", "--no-progress", "--threads", "1", *extra]


def test_kill_minus_9_then_resume_continues_the_loss_curve_exactly(tiny_dataset, tmp_path):
    steps = 24
    ref = tmp_path / "ref"
    subprocess.run(_train_cmd(tiny_dataset, ref, steps), check=True, cwd=REPO)
    run = tmp_path / "run"
    proc = subprocess.Popen(_train_cmd(tiny_dataset, run, steps), cwd=REPO)
    log = run / "train_log.csv"
    deadline = time.time() + 300
    while time.time() < deadline:
        if log.is_file() and len(_rows(log)) >= 10 and (run / "last.pt").is_file():
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL, "the run finished before it could be killed"
    killed_at = len(_rows(log))
    assert killed_at < steps
    subprocess.run(_train_cmd(tiny_dataset, run, steps, ["--resume"]), check=True, cwd=REPO)
    a, b = _rows(ref / "train_log.csv"), _rows(log)
    assert [r["step"] for r in b] == [str(i) for i in range(1, steps + 1)]
    for ra, rb in zip(a, b):
        for k in ("loss", "curve_geometry", "patch_validity", "edge", "lr_encoder", "grad_norm"):
            assert float(ra[k]) == pytest.approx(float(rb[k]), rel=1e-5, abs=1e-7), (ra["step"], k)
    final = load_checkpoint(run / "model.pt")
    assert final["progress"]["step"] == steps


def test_non_finite_loss_stops_with_step_terms_and_samples(tiny_dataset, tmp_path):
    cfg = preset("tiny").with_overrides(["optim.batch_size=2", "optim.lr_encoder=1e12",
                                         "optim.lr_3d=1e12", "optim.lr_2d=1e12",
                                         "optim.clip_grad=0"])
    with pytest.raises(NonFiniteLossError) as err:
        train(cfg, TrainOptions(data=str(tiny_dataset), out=str(tmp_path / "r"), steps=30,
                                progress=False, checkpoint_every=1000))
    msg = str(err.value)
    assert "non-finite loss at step" in msg and "curve_geometry=" in msg
    assert "samples rand_" in msg


def test_learning_rate_schedule():
    # linear warm-up then cosine from the base rate to the floor
    assert lr_factor(0, 100, 10, 1e-3, 1e-5) == pytest.approx(0.1)
    assert lr_factor(9, 100, 10, 1e-3, 1e-5) == pytest.approx(1.0)
    assert lr_factor(10, 100, 10, 1e-3, 1e-5) == pytest.approx(1.0)
    assert lr_factor(100, 100, 10, 1e-3, 1e-5) == pytest.approx(0.01)
    mid = lr_factor(55, 100, 10, 1e-3, 1e-5)
    assert mid == pytest.approx(0.01 + 0.99 * 0.5)


def test_three_learning_rate_groups_and_weights_only_checkpoints(tiny_dataset, tmp_path):
    cfg = preset("tiny").with_overrides(["optim.batch_size=2", "optim.lr_encoder=1e-3",
                                         "optim.lr_3d=2e-4", "optim.lr_2d=5e-4"])
    out = tmp_path / "r"
    train(cfg, TrainOptions(data=str(tiny_dataset), out=str(out), steps=2, progress=False))
    row = _rows(out / "train_log.csv")[0]
    assert (float(row["lr_encoder"]), float(row["lr_3d"]), float(row["lr_2d"])) == (1e-3, 2e-4, 5e-4)
    model, cfg2 = load_model(out / "model.pt")
    assert cfg2.optim.lr_3d == 2e-4 and cfg2.loss.avg_curves > 0
    # a pickle that would run code is refused, not executed
    evil = tmp_path / "evil.pt"
    with open(evil, "wb") as fh:
        pickle.dump({"format": "reweaver-checkpoint", "x": _Boom()}, fh)
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(evil)
    torch.save({"something": 1}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a reweaver checkpoint"):
        load_checkpoint(tmp_path / "other.pt")


class _Boom:
    def __reduce__(self):
        return (os.system, ("echo pwned > /dev/null",))


def test_dinov2_weights_load_strictly(tmp_path):
    cfg = preset("tiny").model.encoder
    enc = DinoV2(cfg)
    state = {k: v.clone() for k, v in enc.state_dict().items()}
    # an official checkpoint has a 37×37 position table (518² inputs): resized on load
    g = 37
    state["pos_embed"] = torch.randn(1, 1 + g * g, cfg.dim)
    path = tmp_path / "dinov2.pth"
    torch.save(state, path)
    fresh = DinoV2(cfg)
    load_dinov2(fresh, path)
    assert torch.equal(fresh.blocks[0].attn.qkv.weight, enc.blocks[0].attn.qkv.weight)
    assert fresh.pos_embed.shape == enc.pos_embed.shape
    bad = dict(state)
    bad.pop("norm.weight")
    torch.save(bad, path)
    with pytest.raises(CheckpointError, match="missing norm.weight"):
        load_dinov2(DinoV2(cfg), path)
    bad = dict(state, **{"head.weight": torch.zeros(3)})
    torch.save(bad, path)
    with pytest.raises(CheckpointError, match="unexpected head.weight"):
        load_dinov2(DinoV2(cfg), path)
    bad = dict(state, **{"patch_embed.proj.weight": torch.zeros(5, 3, 14, 14)})
    torch.save(bad, path)
    with pytest.raises(CheckpointError, match="shapes do not match"):
        load_dinov2(DinoV2(cfg), path)


# ----------------------------------------------------------------------------- DDP

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ddp_worker(rank, world, port, data, out):
    import torch.distributed as dist

    from reweaver.data.dataset import GarmentDataset, collate
    from reweaver.models.criterion import TrainingObjective
    from reweaver.models.reweaver import build_model
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)
    dist.init_process_group("gloo", rank=rank, world_size=world)
    cfg = preset("tiny")
    cfg.loss.avg_curves, cfg.loss.avg_patches = 40.0, 10.0
    ds = GarmentDataset.open(data, "all", cfg)
    batch = collate([ds[i] for i in range(2 * rank, 2 * rank + 2)])
    torch.manual_seed(0)
    model = build_model(cfg.model)
    model.encoder.mask_token.requires_grad_(False)
    obj = torch.nn.parallel.DistributedDataParallel(TrainingObjective(model, cfg.loss))
    terms, _ = obj(batch["images"], batch)
    terms["loss"].backward()
    if rank == 0:
        torch.save({n: p.grad.clone() for n, p in model.named_parameters() if p.grad is not None},
                   out)
    dist.destroy_process_group()


def test_two_process_gloo_ddp_step_gives_the_single_process_gradients(tiny_dataset, tmp_path):
    import torch.multiprocessing as mp

    from reweaver.data.dataset import GarmentDataset, collate
    from reweaver.models.criterion import TrainingObjective
    from reweaver.models.reweaver import build_model
    out = tmp_path / "ddp_grads.pt"
    mp.spawn(_ddp_worker, args=(2, _free_port(), str(tiny_dataset), str(out)), nprocs=2, join=True)
    ddp = torch.load(out, weights_only=True)
    cfg = preset("tiny")
    cfg.loss.avg_curves, cfg.loss.avg_patches = 40.0, 10.0
    ds = GarmentDataset.open(tiny_dataset, "all", cfg)
    batch = collate([ds[i] for i in range(4)])
    torch.manual_seed(0)
    model = build_model(cfg.model)
    model.encoder.mask_token.requires_grad_(False)
    terms, _ = TrainingObjective(model, cfg.loss)(batch["images"], batch)
    terms["loss"].backward()
    single = {n: p.grad for n, p in model.named_parameters() if p.grad is not None}
    assert set(single) == set(ddp)
    for n, g in single.items():
        assert torch.allclose(ddp[n], g, rtol=1e-4, atol=1e-6 * max(1.0, float(g.abs().max()))), n


@pytest.mark.blender
def test_tiny_overfits_eight_rendered_garments(rendered8, tmp_path):
    """Loss falls ≥ 10× and, after thresholding, every training garment's predicted panel
    count is right."""
    import numpy as np

    from reweaver.data.dataset import GarmentDataset, collate
    out = tmp_path / "overfit"
    cfg = preset("tiny").with_overrides(["optim.batch_size=8", "optim.min_lr=1e-4"])
    train(cfg, TrainOptions(data=str(rendered8), out=str(out), steps=400, train_split="all",
                            val_split="all", progress=False, checkpoint_every=10 ** 9, threads=2))
    rows = _rows(out / "train_log.csv")
    first = np.mean([float(r["loss"]) for r in rows[:5]])
    last = np.mean([float(r["loss"]) for r in rows[-5:]])
    assert first / last >= 10, (first, last)
    model, cfg = load_model(out / "model.pt")
    ds = GarmentDataset.open(rendered8, "all", cfg)
    assert len(ds) == 8
    batch = collate([ds[i] for i in range(8)])
    with torch.no_grad():
        o = model(batch["images"])
    predicted = (o["patch_logits"].sigmoid() > cfg.refine.patch_threshold).sum(1).tolist()
    assert predicted == batch["patch_mask"].sum(1).tolist()


def test_a_short_epoch_loads_in_process_with_the_same_batches(tiny_dataset, monkeypatch):
    """The demo's 3 garments at batch 2 trained at 7 s/step: each epoch's loader (and its
    validation's) spawned 2 workers that import torch. A loader of few batches now loads in this
    process, and its batches equal the spawned workers' (samples are seeded by epoch and index)."""
    import numpy as np

    import reweaver.train as tr
    from reweaver.data.dataset import EpochSampler, GarmentDataset
    cfg = preset("tiny")
    cfg.optim.batch_size = 2
    cfg.data.workers = 2
    ds = GarmentDataset.open(tiny_dataset, "all", cfg, augment=True, seed=3)
    ds.set_epoch(1)
    sampler = EpochSampler(len(ds), 2, seed=3, epoch=1)
    short = tr._loader(ds, cfg, sampler, torch.device("cpu"))
    assert short.num_workers == 0
    monkeypatch.setattr(tr, "MIN_BATCHES_FOR_WORKERS", 1)
    spawned = tr._loader(ds, cfg, sampler, torch.device("cpu"))
    assert spawned.num_workers == 2
    a, b = list(short), list(spawned)
    assert [x["ids"] for x in a] == [x["ids"] for x in b] and len(a) == len(sampler) // 2 > 0
    for x, y in zip(a, b):
        assert np.array_equal(x["images"].numpy(), y["images"].numpy())
