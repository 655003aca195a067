"""``reweaver eval``: the paper's metrics on a dataset split, the refinement ablation, a trivial
baseline, the export oracle, and a picture per garment.

Writes to OUT:

- ``metrics.json``: aggregated metrics of every row (ours, ablation rows, baseline, oracle);
- ``metrics.md``: the table in the paper's layout with the paper's rows beside ours, and the
  refinement ablation beside the paper's;
- ``per_garment.csv``: one line per garment (and per row when several are evaluated);
- ``pictures/<id>.png``: the four views with the predicted curves (red) and the annotated ones
  (green) projected through ``cameras.json``, and predicted vs true 2D panels.
"""

from __future__ import annotations

import csv
import json
import logging
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from reweaver.checkpoint import load_model
from reweaver.config import RefineConfig
from reweaver.data.dataset import GarmentDataset, collate, limits_of, to_device
from reweaver.data.reader import Index, index_dataset, load_npz, targets_from_arrays
from reweaver.inference import reconstruct
from reweaver.metrics import aggregate, score_garment
from reweaver.structures import Garment, garment_from_targets

log = logging.getLogger(__name__)

# The paper's Table (GCD-TS test split, 4 views); CD_p of ReWeaver at the 20×20 density we use
# (0.0185 with its adaptive density).
PAPER_ROWS = {
    "ReWeaver (paper)": {"acc_p": 0.9210, "acc_e": 0.7175, "acc_o": 0.6608, "cd_e": 0.0391,
                         "iou": 0.8221, "cd_p": 0.0232, "cd_c": 0.0266},
    "AIpparel (paper)": {"acc_p": 0.4561, "acc_e": 0.6774, "acc_o": 0.3090, "cd_e": 0.0648,
                         "iou": 0.7084},
    "ChatGarment (paper)": {"acc_p": 0.5557, "acc_e": 0.8012, "acc_o": 0.4452, "cd_e": 0.0906,
                            "iou": 0.6533},
    "Sewformer (paper)": {"acc_p": 0.3761, "acc_e": 0.4802, "acc_o": 0.1806, "cd_e": 0.1161,
                          "iou": 0.5844},
}
# Refinement ablation: the paper's Acc_e after each step.
ABLATION = [("threshold only", {"loop_pruning": False, "subcurve_removal": False, "duplicate_merge": False}, 0.5361),
            ("+ loop pruning", {"loop_pruning": True, "subcurve_removal": False, "duplicate_merge": False}, 0.6045),
            ("+ sub-curve removal", {"loop_pruning": True, "subcurve_removal": True, "duplicate_merge": False}, 0.6269),
            ("+ duplicate merge", {"loop_pruning": True, "subcurve_removal": True, "duplicate_merge": True}, 0.7175)]
COLUMNS = ("acc_p", "acc_e", "acc_o", "cd_e", "iou", "cd_p", "cd_c", "scale_error")


def ground_truth(item: dict) -> Garment:
    t = {k: (v.numpy() if isinstance(v, torch.Tensor) else v) for k, v in item.items()}
    return garment_from_targets(t)


def baseline_garment(index: Index) -> tuple[str, Garment]:
    """The trivial baseline: the training set's most common garment. Garments are grouped by
    topology (panel count and the sorted edge counts of its panels); within the most common
    group, the one closest to the others (medoid by curve Chamfer) is predicted for every
    test garment."""
    from reweaver.metrics import chamfer
    sig, items = {}, {}
    for e in index.entries:
        t = targets_from_arrays(load_npz(e))
        g = garment_from_targets(t)
        sig[e.id] = (g.n_patches, tuple(sorted(p.n_edges for p in g.panels)))
        items[e.id] = g
    if not sig:
        raise ValueError("no training garments for the baseline")
    common = Counter(sig.values()).most_common(1)[0][0]
    group = [i for i in sig if sig[i] == common]
    pts = {i: items[i].curve_points.reshape(-1, 3)[::7] for i in group}
    cost = {i: sum(chamfer(pts[i], pts[j]) for j in group if j != i) for i in group}
    best = min(group, key=lambda i: (cost[i], i))
    return best, items[best]


def _row_table(rows: dict[str, dict]) -> str:
    head = "| model | Acc_p ↑ | Acc_e ↑ | Acc_o ↑ | CD_e ↓ | IoU ↑ | CD_p ↓ | CD_c ↓ | scale err (cm) ↓ | garments |"
    lines = [head, "|" + "---|" * 10]
    for name, m in rows.items():
        def f(k, scale=1.0):
            v = m.get(k)
            return "–" if v is None or (isinstance(v, float) and np.isnan(v)) else f"{v * scale:.4f}"
        lines.append(f"| {name} | {f('acc_p')} | {f('acc_e')} | {f('acc_o')} | {f('cd_e')} | "
                     f"{f('iou')} | {f('cd_p')} | {f('cd_c')} | "
                     f"{f('scale_error', 100.0) if m.get('scale_error') is not None else '–'} | "
                     f"{m.get('n_garments', '–')} |")
    return "\n".join(lines)


def _write_csv(path: Path, rows: list[dict]) -> None:
    fields = ["row", "id", "n_panels_gt", "n_panels_pred", *COLUMNS]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fields, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


@torch.no_grad()
def evaluate(checkpoint, data, split: str = "test", out=None, *, ablation: bool = False,
             baseline: bool = False, device: str = "cpu", batch_size: int = 4,
             pictures: int = 12, refine: RefineConfig | None = None, progress: bool = True) -> dict:
    """Metrics of ``checkpoint`` on ``data``'s ``split``; returns {row name: aggregate}."""
    model, cfg = load_model(checkpoint, device)
    refine = refine or cfg.refine
    ds = GarmentDataset.open(data, split, cfg, stats=_stats_of(checkpoint, data))
    if len(ds) == 0:
        raise ValueError(f"no usable samples in split {split!r}: {ds.index.summary()}")
    log.info("%s", ds.index.summary())
    variants = {"ours": refine}
    if ablation:
        for name, switches, _ in ABLATION:
            variants[name] = replace(refine, **switches)
    scores: dict[str, list[dict]] = {k: [] for k in variants}
    per_garment: list[dict] = []
    gts: dict[str, Garment] = {}
    preds: dict[str, Garment] = {}
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(ds), unit="garment", desc=f"eval {split}")
    for start in range(0, len(ds), batch_size):
        items = [ds[i] for i in range(start, min(len(ds), start + batch_size))]
        batch = to_device(collate(items), device)
        outputs = model(batch["images"])
        for b, item in enumerate(items):
            gt = ground_truth(item)
            gts[item["id"]] = gt
            for name, rc in variants.items():
                pred = reconstruct(model, outputs, b, rc)
                s = score_garment(pred, gt)
                scores[name].append(s)
                per_garment.append({"row": name, "id": item["id"], **s})
                if name == "ours":
                    preds[item["id"]] = pred
        if bar is not None:
            bar.update(len(items))
    if bar is not None:
        bar.close()
    results = {name: aggregate(v) for name, v in scores.items()}
    if baseline:
        train_index = index_dataset(data, "train", limits_of(cfg), need_stats=False)
        bid, bg = baseline_garment(train_index)
        bs = [score_garment(bg, gt) for gt in gts.values()]
        for sid, s in zip(gts, bs):
            per_garment.append({"row": "baseline", "id": sid, **s})
        results["baseline: most common training garment"] = {**aggregate(bs), "garment": bid}
    if out is not None:
        write_report(Path(out), results, per_garment, ablation)
        if pictures:
            from reweaver.figures import garment_figure
            pic = Path(out) / "pictures"
            pic.mkdir(parents=True, exist_ok=True)
            for entry in ds.index.entries[:pictures]:
                garment_figure(entry.folder, preds[entry.id], gts[entry.id], pic / f"{entry.id}.png")
    return results


def _stats_of(checkpoint, data):
    """Image statistics the model was trained with (kept in the checkpoint), else the
    dataset's own."""
    from reweaver.checkpoint import load_checkpoint
    meta = load_checkpoint(checkpoint).get("meta") or {}
    return meta.get("stats") or None


def write_report(out: Path, results: dict, per_garment: list[dict], ablation: bool) -> None:
    out.mkdir(parents=True, exist_ok=True)
    clean = {k: {kk: vv for kk, vv in v.items()} for k, v in results.items()}
    (out / "metrics.json").write_text(json.dumps(clean, indent=1))
    _write_csv(out / "per_garment.csv", per_garment)
    rows = {"ours": results["ours"]} if "ours" in results else {}
    for k, v in results.items():
        if k.startswith("baseline") or k.startswith("oracle"):
            rows[k] = v
    rows.update(PAPER_ROWS)
    text = ["# ReWeaver evaluation", "", _row_table(rows), ""]
    if ablation:
        text += ["## Refinement ablation (Acc_e)", "", "| step | ours | paper |", "|---|---|---|"]
        for name, _, paper in ABLATION:
            ours = results.get(name, {}).get("acc_e", float("nan"))
            text.append(f"| {name} | {ours:.4f} | {paper:.4f} |")
        text.append("")
        text += ["Full metrics per ablation row:", "", _row_table({n: results[n] for n, _, _ in ABLATION
                                                                   if n in results}), ""]
    (out / "metrics.md").write_text("\n".join(text) + "\n")


def evaluate_oracle(data, split: str = "all", out=None, progress: bool = True) -> dict:
    """Ground truth → GarmentCode export → spec re-read by gcdts (no drape) → metrics against
    the ground truth: what the export loses."""
    from reweaver.export import oracle_roundtrip
    index = index_dataset(data, split, need_stats=False)
    scores, per_garment = [], []
    for e in index.entries:
        arrays = load_npz(e)
        gt = garment_from_targets(targets_from_arrays(arrays))
        try:
            _, back = oracle_roundtrip(arrays, name=e.id)
        except Exception as exc:                         # noqa: BLE001 — one garment, recorded
            log.warning("oracle %s: %s", e.id, exc)
            per_garment.append({"row": "oracle", "id": e.id, "n_panels_gt": gt.n_patches,
                                "n_panels_pred": 0})
            continue
        s = score_garment(back, gt)
        scores.append(s)
        per_garment.append({"row": "oracle", "id": e.id, **s})
    results = {"oracle: export round trip": {**aggregate(scores),
                                             "failed": len(index.entries) - len(scores)}}
    if out is not None:
        write_report(Path(out), results, per_garment, ablation=False)
    return results
