"""Training benchmarks for reweaver (prints tables; results go in docs/benchmarks.md).

1. ``cpu-small`` (or --preset) training steps on real samples: s/step, samples/s, peak RSS.
2. The batched Hungarian matcher against per-sample loops at batch 16: (a) a loop over the
   samples computing each sample's cost matrices on its own (vectorised within the sample),
   (b) a pure Python loop over (query, ground truth) pairs, timed on one sample and scaled to
   the batch.
3. The data loader's rate (batches/s with the preset's workers) against the step rate.
4. With --paper: ``paper`` forward+backward at --paper-batch (bf16 autocast on CUDA).

    .venv/bin/python tools/bench_train.py --data DATASET [--preset cpu-small] [--steps 10]
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reweaver.config import preset  # noqa: E402
from reweaver.data.dataset import EpochSampler, GarmentDataset, collate  # noqa: E402
from reweaver.models.criterion import TrainingObjective  # noqa: E402
from reweaver.models.matcher import (HungarianMatcher, chamfer_sq,  # noqa: E402
                                     flip_invariant_sq_distance, subsample)
from reweaver.models.reweaver import build_model, count_parameters  # noqa: E402
from reweaver.train import build_optimizer  # noqa: E402


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def bench_steps(cfg, ds, steps: int, device) -> dict:
    torch.manual_seed(0)
    model = build_model(cfg.model).to(device)
    cfg.loss.avg_curves = float(np.mean([e.curves for e in ds.index.entries]))
    cfg.loss.avg_patches = float(np.mean([e.patches for e in ds.index.entries]))
    obj = TrainingObjective(model, cfg.loss).to(device)
    opt = build_optimizer(model, cfg)
    bs = cfg.optim.batch_size
    order = np.random.default_rng(0).permutation(len(ds))
    batches = [collate([ds[int(i)] for i in order[(k * bs) % len(ds):][:bs]])
               for k in range(min(steps + 2, max(1, len(ds) // bs)))]
    times = []
    for k in range(steps + 2):
        b = {kk: v.to(device) if isinstance(v, torch.Tensor) else v
             for kk, v in batches[k % len(batches)].items()}
        t0 = time.perf_counter()
        terms, _ = obj(b["images"], b)
        opt.zero_grad()
        terms["loss"].backward()
        opt.step()
        if device.type == "cuda":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t0)
    t = float(np.median(times[2:]))
    return {"s_per_step": t, "samples_per_s": bs / t, "batch": bs,
            "params_M": count_parameters(model)["total"] / 1e6, "peak_rss_mb": rss_mb()}


def per_sample_matcher(outputs, targets, cfg):
    """Baseline (a): each sample's cost matrices computed on their own."""
    from scipy.optimize import linear_sum_assignment
    out = []
    for b in range(outputs["curve_logits"].shape[0]):
        nc = int(targets["curve_mask"][b].sum())
        npat = int(targets["patch_mask"][b].sum())
        pc = outputs["curve_points"][b:b + 1]
        gc = targets["curve_points"][b:b + 1, :nc]
        cc = cfg.match_geometry * flip_invariant_sq_distance(pc, gc)[0] \
            - torch.nn.functional.logsigmoid(outputs["curve_logits"][b])[:, None]
        pp = subsample(outputs["patch_points"][b:b + 1], cfg.match_patch_points)
        gp = subsample(targets["patch_points"][b:b + 1, :npat], cfg.match_patch_points)
        a, g = chamfer_sq(pp, gp)
        cp = cfg.match_geometry * ((a + g) / 2)[0] \
            - torch.nn.functional.logsigmoid(outputs["patch_logits"][b])[:, None]
        out.append((linear_sum_assignment(cc.numpy()), linear_sum_assignment(cp.numpy())))
    return out


def pair_loop_cost_one_sample(outputs, targets, cfg, b=0):
    """Baseline (b): Python loops over every (query, GT) pair of one sample."""
    nc = int(targets["curve_mask"][b].sum())
    npat = int(targets["patch_mask"][b].sum())
    Q = outputs["curve_points"].shape[1]
    Qp = outputs["patch_points"].shape[1]
    for q in range(Q):
        p = outputs["curve_points"][b, q]
        for j in range(nc):
            g = targets["curve_points"][b, j]
            min(((p - g) ** 2).sum(-1).mean(), ((p - g.flip(0)) ** 2).sum(-1).mean())
    pp = subsample(outputs["patch_points"], cfg.match_patch_points)[b]
    gp = subsample(targets["patch_points"], cfg.match_patch_points)[b]
    for q in range(Qp):
        for j in range(npat):
            d = torch.cdist(pp[q], gp[j]) ** 2
            (d.min(1).values.mean() + d.min(0).values.mean()) / 2


def bench_matcher(cfg, ds, batch: int = 16) -> dict:
    torch.manual_seed(0)
    model = build_model(cfg.model).eval()
    items = [ds[i % len(ds)] for i in range(batch)]
    targets = collate(items)
    with torch.no_grad():
        outputs = model(targets["images"])
        matcher = HungarianMatcher(cfg.loss)

        def timed(fn, reps=3):
            ts = []
            for _ in range(reps):
                t0 = time.perf_counter()
                fn()
                ts.append(time.perf_counter() - t0)
            return float(np.median(ts))
        t_batched = timed(lambda: matcher(outputs, targets))
        t_sample = timed(lambda: per_sample_matcher(outputs, targets, cfg.loss))
        t_pair1 = timed(lambda: pair_loop_cost_one_sample(outputs, targets, cfg.loss), reps=1)
    return {"batched_s": t_batched, "per_sample_s": t_sample,
            "pair_loop_s": t_pair1 * batch, "batch": batch}


def bench_loader(cfg, ds, workers: int, batches: int = 10) -> dict:
    """Batches/s of the training loader (``workers`` processes; 0 = in the training process)."""
    from torch.utils.data import DataLoader
    bs = cfg.optim.batch_size
    sampler = EpochSampler(len(ds), bs, seed=0)
    w = workers
    loader = DataLoader(ds, batch_size=bs, sampler=sampler, collate_fn=collate, num_workers=w,
                        multiprocessing_context="spawn" if w else None)
    it = iter(loader)
    next(it)                                   # worker start-up is paid once per epoch
    t0 = time.perf_counter()
    n = 0
    for _ in range(batches - 1):
        try:
            next(it)
        except StopIteration:
            break
        n += 1
    t = (time.perf_counter() - t0) / max(n, 1)
    if w:
        it._shutdown_workers()                 # now, not from the garbage collector at exit
    del it, loader
    return {"s_per_batch": t, "workers": w, "batches": n}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--split", default="all")
    ap.add_argument("--preset", default="cpu-small")
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--paper", action="store_true", help="also time the paper preset")
    ap.add_argument("--paper-batch", type=int, default=8)
    ap.add_argument("--skip", default="", help="comma list of parts to skip: steps,matcher,loader")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    cfg = preset(args.preset)
    ds = GarmentDataset.open(args.data, args.split, cfg)
    skip = set(filter(None, args.skip.split(",")))
    print(f"# {args.preset} on {args.data} [{args.split}]: {len(ds)} samples, "
          f"{cfg.model.encoder.image_size}² views, {args.threads} threads, device {device}")
    step = None
    if "steps" not in skip:
        step = bench_steps(cfg, ds, args.steps, device)
        print("\n| preset | batch | params | s/step | samples/s | peak RSS MB |\n|---|---|---|---|---|---|")
        print(f"| {args.preset} | {step['batch']} | {step['params_M']:.1f}M | {step['s_per_step']:.3f} | "
              f"{step['samples_per_s']:.2f} | {step['peak_rss_mb']:.0f} |")
    if "matcher" not in skip:
        m = bench_matcher(cfg, ds)
        print("\n| matcher at batch 16 | seconds | batched speed-up |\n|---|---|---|")
        print(f"| batched (one pass, scipy per sample) | {m['batched_s']:.4f} | 1.0× |")
        print(f"| per-sample loop (vectorised within a sample) | {m['per_sample_s']:.4f} | "
              f"{m['per_sample_s'] / m['batched_s']:.1f}× |")
        print(f"| per-pair Python loop (1 sample × 16) | {m['pair_loop_s']:.2f} | "
              f"{m['pair_loop_s'] / m['batched_s']:.0f}× |")
    if "loader" not in skip:
        print("\n| loader workers | s/batch | s/step | loader ÷ step rate |\n|---|---|---|---|")
        for w in sorted({0, cfg.data.workers}):
            ld = bench_loader(cfg, ds, w)
            line = f"| {ld['workers']} | {ld['s_per_batch']:.3f} |"
            if step:
                line += f" {step['s_per_step']:.3f} | {step['s_per_step'] / ld['s_per_batch']:.1f}× |"
            print(line)
    if args.paper:
        cfgp = preset("paper")
        cfgp.optim.batch_size = args.paper_batch
        s = cfgp.model.encoder.image_size
        torch.manual_seed(0)
        model = build_model(cfgp.model).to(device)
        x = torch.randn(args.paper_batch, 4, 3, s, s, device=device)
        amp = device.type == "cuda"
        if amp:
            torch.cuda.reset_peak_memory_stats()
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=amp):
                out = model(x)
                loss = sum(v.float().mean() for k, v in out.items() if "tokens" not in k)
            loss.backward()
            if amp:
                torch.cuda.synchronize()
            ts.append(time.perf_counter() - t0)
        peak = torch.cuda.max_memory_allocated() / 2 ** 30 if amp else rss_mb() / 1024
        print(f"\n| paper fwd+bwd | batch {args.paper_batch} | {ts[-1]:.2f} s/step | peak "
              f"{peak:.1f} GiB | {count_parameters(model)['total'] / 1e6:.0f}M params |")


if __name__ == "__main__":
    main()
