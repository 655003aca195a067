"""Training (``reweaver train``): single process or DDP under ``torchrun``.

- AdamW with three learning-rate groups (encoder, 3D decoder + heads, 2D module), no weight
  decay on norms, biases and tokens; linear warm-up, then cosine to ``min_lr``; gradient
  clipping; bf16 autocast on CUDA.
- ``RUN/train_log.csv``: one row per step with every loss term, the learning rates, the
  gradient norm and samples/s; ``RUN/val_log.csv``: the validation loss terms after each epoch
  (TensorBoard too when installed).
- ``RUN/last.pt`` every ``checkpoint_every`` steps, at each epoch end and at the end; ``RUN/model.pt``
  at the end. Written atomically.
- Exact resume: model, optimiser, scheduler, RNG states and the data position (epoch, batch) are
  in the checkpoint; batch order and augmentation depend only on (seed, epoch, index), so a run
  killed with ``kill -9`` and resumed logs the same losses as one never stopped (rows logged
  after the last checkpoint are dropped on resume and recomputed).
- A non-finite loss stops the run with the step, the loss terms and the sample ids.
"""

from __future__ import annotations

import csv
import logging
import math
import os
import random
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.utils.data import DataLoader

from reweaver.checkpoint import load_checkpoint, save_checkpoint
from reweaver.config import Config
from reweaver.data.dataset import EpochSampler, GarmentDataset, collate, to_device
from reweaver.errors import NonFiniteLossError, ReweaverError
from reweaver.models.criterion import TrainingObjective
from reweaver.models.encoder import load_dinov2
from reweaver.models.reweaver import build_model, count_parameters

log = logging.getLogger(__name__)

TERMS = ("loss", "curve_geometry", "curve_validity", "patch_geometry", "patch_validity",
         "adjacency", "edge", "scale", "frame")
GROUPS = ("encoder", "3d", "2d")


@dataclass
class TrainOptions:
    data: str
    out: str
    epochs: int | None = None           # default: cfg.optim.epochs
    steps: int | None = None            # a step budget instead of epochs
    resume: bool = False
    device: str = "auto"
    init_encoder: str | None = None
    checkpoint_every: int = 200
    seed: int = 0
    train_split: str = "train"
    val_split: str = "val"
    progress: bool = True
    threads: int | None = None


# ----------------------------------------------------------------------------- distributed

@dataclass
class Dist:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0


def setup_distributed(device: torch.device) -> Dist:
    """torchrun sets WORLD_SIZE/RANK/LOCAL_RANK: start the process group (NCCL on CUDA, gloo on
    CPU); otherwise a single process."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Dist()
    if not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return Dist(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", "0")))


def pick_device(name: str) -> torch.device:
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ReweaverError("--device cuda: no CUDA device is available")
    if name not in ("cpu",) and not name.startswith("cuda"):
        raise ReweaverError(f"--device {name}: expected auto, cpu or cuda")
    return torch.device(name)


# ----------------------------------------------------------------------------- optimiser

NO_DECAY_WORDS = ("token", "query", "content", "pos_embed", "embed", "gamma")


def build_optimizer(model, cfg: Config) -> torch.optim.Optimizer:
    """AdamW, one learning rate per group; no weight decay on biases, norms, LayerScale,
    tokens, query and position embeddings."""
    o = cfg.optim
    lrs = {"encoder": o.lr_encoder, "3d": o.lr_3d, "2d": o.lr_2d}
    groups = []
    for name, named in model.parameter_groups().items():
        named = [(n, p) for n, p in named if p.requires_grad]
        decay = [p for n, p in named if p.ndim >= 2 and not any(w in n for w in NO_DECAY_WORDS)]
        ids = {id(p) for p in decay}
        no_decay = [p for _, p in named if id(p) not in ids]
        groups.append({"name": name, "params": decay, "lr": lrs[name], "weight_decay": o.weight_decay})
        groups.append({"name": name + ":no_decay", "params": no_decay, "lr": lrs[name],
                       "weight_decay": 0.0})
    return torch.optim.AdamW(groups, betas=(0.9, 0.999))


def lr_factor(step: int, total: int, warmup: int, base: float, floor: float) -> float:
    """Linear warm-up over ``warmup`` steps, then cosine from ``base`` to ``floor``; as a factor
    of ``base``."""
    if warmup > 0 and step < warmup:
        return (step + 1) / warmup
    if total <= warmup:
        return 1.0
    t = min(1.0, (step - warmup) / max(1, total - warmup))
    lo = min(floor / base, 1.0) if base > 0 else 1.0
    return lo + (1.0 - lo) * 0.5 * (1.0 + math.cos(math.pi * t))


def build_scheduler(opt, cfg: Config, total: int, warmup: int):
    o = cfg.optim
    fns = [(lambda s, base=g["lr"]: lr_factor(s, total, warmup, base, o.min_lr))
           for g in opt.param_groups]
    return torch.optim.lr_scheduler.LambdaLR(opt, fns)


# ----------------------------------------------------------------------------- RNG / logs

def rng_state() -> dict:
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    st = {"torch": torch.get_rng_state(), "python": list(random.getstate()[1]),
          "numpy": {"keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
                    "has_gauss": int(has_gauss), "gauss": float(gauss)}}
    if torch.cuda.is_available():
        st["cuda"] = torch.cuda.get_rng_state_all()
    return st


def set_rng_state(st: dict) -> None:
    torch.set_rng_state(st["torch"])
    random.setstate((3, tuple(st["python"]), None))
    n = st["numpy"]
    np.random.set_state(("MT19937", n["keys"].numpy().astype(np.uint32), n["pos"],
                         n["has_gauss"], n["gauss"]))
    if "cuda" in st and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(st["cuda"])


class CsvLog:
    """Append-only CSV with a fixed header; ``truncate(step)`` drops rows after a checkpoint."""

    def __init__(self, path: Path, fields: list[str]):
        self.path, self.fields = path, fields

    def truncate(self, step: int, key: str = "step") -> None:
        if not self.path.is_file():
            return
        with open(self.path, newline="") as fh:
            rows = [r for r in csv.DictReader(fh) if int(float(r[key])) <= step]
        tmp = self.path.with_suffix(".tmp")
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, self.fields)
            w.writeheader()
            w.writerows(rows)
        os.replace(tmp, self.path)

    def write(self, row: dict) -> None:
        new = not self.path.is_file()
        with open(self.path, "a", newline="") as fh:
            w = csv.DictWriter(fh, self.fields, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow(row)


def _tensorboard(out: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except Exception:                            # noqa: BLE001 — optional
        return None
    return SummaryWriter(str(out / "tensorboard"))


# ----------------------------------------------------------------------------- loop

def _average_counts(ds: GarmentDataset) -> tuple[float, float]:
    e = ds.index.entries
    return (float(np.mean([x.curves for x in e])), float(np.mean([x.patches for x in e])))


# A loader of fewer batches than this loads in this process: a new loader's spawned workers take
# seconds to start (each imports torch), more than loading such an epoch (the demo's 3 garments
# at batch 2 trained at 7 s/step with 2 workers started twice per step: an epoch's loader and
# its validation's). Samples are seeded from (seed, epoch, index), so the batches are the same.
MIN_BATCHES_FOR_WORKERS = 16


def _loader(ds, cfg: Config, sampler, device) -> DataLoader:
    batches = -(-len(sampler) // max(cfg.optim.batch_size, 1))
    workers = cfg.data.workers if batches >= MIN_BATCHES_FOR_WORKERS else 0
    return DataLoader(ds, batch_size=cfg.optim.batch_size, sampler=sampler, collate_fn=collate,
                      num_workers=workers, persistent_workers=False,
                      pin_memory=device.type == "cuda", drop_last=False,
                      multiprocessing_context="spawn" if workers else None)


def _check_finite(terms: dict, step: int, ids: list[str], d: Dist, device) -> None:
    bad = torch.tensor(0.0 if torch.isfinite(terms["loss"].detach()) else 1.0, device=device)
    if d.world > 1:
        dist.all_reduce(bad)
    if bad.item() > 0:
        vals = ", ".join(f"{k}={float(v.detach()):.4g}" for k, v in terms.items())
        raise NonFiniteLossError(f"non-finite loss at step {step}: {vals}; samples "
                                 f"{', '.join(ids)}")


def _reduce_terms(terms: dict, d: Dist) -> dict[str, float]:
    keys = list(TERMS)
    zero = terms["loss"].new_zeros(())
    t = torch.stack([terms.get(k, zero).detach().float() for k in keys])
    if d.world > 1:
        dist.all_reduce(t)
        t /= d.world
    return dict(zip(keys, t.tolist()))


@torch.no_grad()
def evaluate_loss(objective, loader, device, d: Dist, amp: bool) -> dict[str, float]:
    """Mean loss terms over a loader (weighted by batch size), averaged over processes. Runs the
    unwrapped objective in eval mode: no collective per batch, one all-reduce at the end."""
    model = objective.module if hasattr(objective, "module") else objective
    sums = torch.zeros(len(TERMS) + 1, dtype=torch.float64, device=device)
    was = model.training
    model.eval()
    for batch in loader:
        batch = to_device(batch, device)
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=amp):
            terms, _ = model(batch["images"], batch)
        n = len(batch["ids"])
        zero = terms["loss"].new_zeros(())
        sums[:-1] += torch.stack([terms.get(k, zero).detach().double() for k in TERMS]) * n
        sums[-1] += n
    if d.world > 1:
        dist.all_reduce(sums)
    model.train(was)
    if sums[-1] == 0:
        return {}
    return dict(zip(TERMS, (sums[:-1] / sums[-1]).tolist()))


def train(cfg: Config, opts: TrainOptions) -> dict:
    """Train; returns {"steps", "epochs", "final": last train terms, "val": last val terms}."""
    device = pick_device(opts.device)
    if device.type == "cuda" and int(os.environ.get("WORLD_SIZE", "1")) > 1:
        device = torch.device(f"cuda:{int(os.environ.get('LOCAL_RANK', '0'))}")
        torch.cuda.set_device(device)
    d = setup_distributed(device)
    if opts.threads:
        torch.set_num_threads(opts.threads)
    out = Path(opts.out)
    ck_path = out / "last.pt"
    resume = None
    if opts.resume and ck_path.is_file():
        resume = load_checkpoint(ck_path)
        cfg = resume["config_obj"]               # the run's own config wins on resume
    elif opts.resume and d.main:
        log.warning("--resume: no %s yet, starting a new run", ck_path)

    train_ds = GarmentDataset.open(opts.data, opts.train_split, cfg, augment=True,
                                  seed=opts.seed)
    if len(train_ds) == 0:
        raise ReweaverError("no usable training samples: " + train_ds.index.summary())
    stats = train_ds.index.stats
    val_ds = None
    try:
        val_ds = GarmentDataset.open(opts.data, opts.val_split, cfg, seed=opts.seed, stats=stats)
        if len(val_ds) == 0:
            val_ds = None
    except ReweaverError as exc:
        log.warning("no validation: %s", exc)
    if d.main:
        log.info("%s", train_ds.index.summary())
        if val_ds is not None:
            log.info("%s", val_ds.index.summary())
    if cfg.loss.avg_curves <= 0 or cfg.loss.avg_patches <= 0:
        cfg.loss.avg_curves, cfg.loss.avg_patches = _average_counts(train_ds)

    torch.manual_seed(opts.seed)
    model = build_model(cfg.model)
    model.encoder.mask_token.requires_grad_(False)
    if opts.init_encoder and resume is None:
        load_dinov2(model.encoder, opts.init_encoder)
    objective = TrainingObjective(model, cfg.loss).to(device)
    opt = build_optimizer(model, cfg)

    bs, world = cfg.optim.batch_size, d.world
    per_epoch = len(train_ds) // (bs * world)
    if per_epoch == 0:
        raise ReweaverError(f"{len(train_ds)} training samples are fewer than one global batch "
                            f"({bs} × {world} processes): lower optim.batch_size")
    epochs = opts.epochs if opts.epochs is not None else cfg.optim.epochs
    total = opts.steps if opts.steps is not None else epochs * per_epoch
    warmup = int(round(cfg.optim.warmup_epochs * per_epoch))
    sched = build_scheduler(opt, cfg, total, warmup)

    step, epoch, batch_pos = 0, 0, 0
    # running mean of the training samples' unit-ball frames (metres): where a prediction is
    # placed in the world when the model has no frame head (reweaver predict)
    norm_acc = {"center": [0.0, 0.0, 0.0], "scale": 0.0, "n": 0}
    if resume is not None:
        model.load_state_dict(resume["model"])
        opt.load_state_dict(resume["optimizer"])
        sched.load_state_dict(resume["scheduler"])
        p = resume["progress"]
        step, epoch, batch_pos = int(p["step"]), int(p["epoch"]), int(p["batch"])
        set_rng_state(resume["rng"])
        norm_acc = dict(resume.get("norm_acc") or norm_acc)
        if d.main:
            log.info("resumed %s at step %d (epoch %d, batch %d)", ck_path, step, epoch, batch_pos)

    ddp = objective
    if world > 1:
        ddp = torch.nn.parallel.DistributedDataParallel(
            objective, device_ids=[device.index] if device.type == "cuda" else None)
    amp = device.type == "cuda"
    fields = ["step", "epoch", "time", "samples_per_s", "grad_norm"] + \
        [f"lr_{g}" for g in GROUPS] + list(TERMS)
    train_log = CsvLog(out / "train_log.csv", fields)
    val_log = CsvLog(out / "val_log.csv", ["step", "epoch"] + list(TERMS))
    tb = None
    if d.main:
        out.mkdir(parents=True, exist_ok=True)
        train_log.truncate(step)
        val_log.truncate(step)
        tb = _tensorboard(out)
        n_params = count_parameters(model)
        log.info("model %s: %s parameters", cfg.preset,
                 ", ".join(f"{k} {v / 1e6:.2f}M" for k, v in n_params.items()))

    def meta() -> dict:
        n = max(norm_acc["n"], 1)
        return {"data": str(opts.data), "world": world, "train_samples": len(train_ds),
                "seed": opts.seed, "stats": {"mean": list(stats["mean"]), "std": list(stats["std"])},
                "norm": {"center": [c / n for c in norm_acc["center"]],
                         "scale": norm_acc["scale"] / n, "samples": norm_acc["n"]}}

    def checkpoint(path: Path):
        if not d.main:
            return
        save_checkpoint(path, {"config": cfg.to_dict(), "model": model.state_dict(),
                               "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                               "progress": {"step": step, "epoch": epoch, "batch": batch_pos},
                               "rng": rng_state(), "norm_acc": norm_acc, "meta": meta()})

    bar = None
    if d.main and opts.progress:
        from tqdm import tqdm
        bar = tqdm(total=total, initial=step, unit="step", desc=f"train {cfg.preset}")
    last_terms: dict = {}
    val_terms: dict = {}
    objective.train()
    while step < total:
        train_ds.set_epoch(epoch)
        sampler = EpochSampler(len(train_ds), bs, seed=opts.seed, epoch=epoch, rank=d.rank,
                               world=world, start_batch=batch_pos)
        t_last = time.perf_counter()
        for batch in _loader(train_ds, cfg, sampler, device):
            norm_acc["center"] = [a + float(b) for a, b in
                                  zip(norm_acc["center"], batch["norm_center"].sum(0))]
            norm_acc["scale"] += float(batch["norm_scale"].sum())
            norm_acc["n"] += len(batch["ids"])
            batch = to_device(batch, device)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=amp):
                terms, _ = ddp(batch["images"], batch)
            _check_finite(terms, step, batch["ids"], d, device)
            opt.zero_grad(set_to_none=True)
            terms["loss"].backward()
            gnorm = torch.nn.utils.clip_grad_norm_(
                model.parameters(), cfg.optim.clip_grad if cfg.optim.clip_grad > 0 else float("inf"))
            opt.step()
            sched.step()
            step += 1
            batch_pos += 1
            now = time.perf_counter()
            reduced = _reduce_terms(terms, d)
            last_terms = reduced
            if d.main:
                lrs = {}
                for g in opt.param_groups:
                    if not g["name"].endswith(":no_decay"):
                        lrs[f"lr_{g['name']}"] = g["lr"]
                row = {"step": step, "epoch": epoch, "time": round(time.time(), 3),
                       "samples_per_s": round(bs * world / max(now - t_last, 1e-9), 3),
                       "grad_norm": round(float(gnorm), 5), **lrs,
                       **{k: f"{v:.6g}" for k, v in reduced.items()}}
                train_log.write(row)
                if tb is not None:
                    for k, v in reduced.items():
                        tb.add_scalar(f"train/{k}", v, step)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(loss=f"{reduced['loss']:.3g}", sps=row["samples_per_s"])
            t_last = now
            # (an epoch's last batch is checkpointed after its validation, below)
            if step % opts.checkpoint_every == 0 and step < total and batch_pos < per_epoch:
                checkpoint(ck_path)
            if step >= total:
                break
        else:
            # the epoch ran out: validate, move on
            epoch += 1
            batch_pos = 0
            if val_ds is not None:
                vs = EpochSampler(len(val_ds), bs, shuffle=False, rank=d.rank, world=world,
                                  drop_last=False)
                val_terms = evaluate_loss(ddp, _loader(val_ds, cfg, vs, device), device, d, amp)
                if d.main and val_terms:
                    val_log.write({"step": step, "epoch": epoch,
                                   **{k: f"{v:.6g}" for k, v in val_terms.items()}})
                    if tb is not None:
                        for k, v in val_terms.items():
                            tb.add_scalar(f"val/{k}", v, step)
            checkpoint(ck_path)
            continue
    if bar is not None:
        bar.close()
    if val_ds is not None and batch_pos > 0:
        # the budget ended mid-epoch: one last validation so the run ends with a figure
        vs = EpochSampler(len(val_ds), bs, shuffle=False, rank=d.rank, world=world, drop_last=False)
        val_terms = evaluate_loss(ddp, _loader(val_ds, cfg, vs, device), device, d, amp)
        if d.main and val_terms:
            val_log.write({"step": step, "epoch": epoch,
                           **{k: f"{v:.6g}" for k, v in val_terms.items()}})
    checkpoint(ck_path)
    if d.main:
        save_checkpoint(out / "model.pt", {"config": cfg.to_dict(), "model": model.state_dict(),
                                           "progress": {"step": step, "epoch": epoch, "batch": batch_pos},
                                           "meta": meta()})
    if tb is not None:
        tb.close()
    return {"steps": step, "epochs": epoch, "final": last_terms, "val": val_terms}
