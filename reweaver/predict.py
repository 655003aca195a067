"""``reweaver predict``: four photos or renders of a dressed person → 3D curves and patches, 2D
panels, a GarmentCode specification that ``gcdts validate`` accepts and ``gcdts drape`` drapes,
a USD file, and a picture.

Images are taken in VIEWS order (front, back, left, right), any size: centre-cropped to a square
and resized to the model's input, normalised with the image statistics of the dataset the model
was trained on (kept in the checkpoint).

Placement in the world: the network predicts in a unit-ball frame; the frame head (when the
model has one) predicts that frame's centre and scale in metres, which place the exported
panels around a standing body (GarmentCode's frame, y up, floor at 0). ``center``/``scale``
override it.

Waist labels: a bottom garment (skirt, pants) is held at the waist by ``gcdts drape`` through
its ``lower_interface`` edges; a prediction has no labels, so the highest free curve ring of a
garment whose top lies below ``WAIST_MAX_M`` (a lower-body garment on an adult body) is
labelled so. A heuristic, recorded in the output.
"""

from __future__ import annotations

import json
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

from reweaver.checkpoint import load_checkpoint, load_model
from reweaver.data.reader import VIEWS, to_square
from reweaver.errors import ReweaverError
from reweaver.inference import reconstruct
from reweaver.structures import Garment

log = logging.getLogger(__name__)

WAIST_MAX_M = 1.25          # a free ring whose top is below this height is a waist opening
RING_BAND_M = 0.03          # free curves within this of the top ring's height join it


def load_images(paths: list[str | Path], size: int, stats: dict) -> torch.Tensor:
    """[1, 4, 3, size, size] normalised, from four image files in VIEWS order."""
    from PIL import Image
    if len(paths) != len(VIEWS):
        raise ReweaverError(f"expected {len(VIEWS)} images ({', '.join(VIEWS)}), got {len(paths)}")
    views = []
    for p in paths:
        try:
            with Image.open(p) as im:
                views.append(to_square(im.convert("RGB"), size))
        except (OSError, ValueError) as exc:
            raise ReweaverError(f"unreadable image ({exc})", file=p) from None
    x = (np.stack(views) - np.asarray(stats["mean"], np.float32)) / np.asarray(stats["std"], np.float32)
    return torch.from_numpy(x.transpose(0, 3, 1, 2).copy())[None]


def waist_labels(garment: Garment, center, scale: float) -> dict:
    """{(panel k, edge i): "lower_interface"} for the free curves of the top ring of a
    lower-body garment (module docstring), else {}."""
    free = np.nonzero(garment.adjacency.sum(0) == 1)[0]
    if len(free) == 0:
        return {}
    heights = {int(j): float((garment.curve_points[j][:, 1] * scale + center[1]).mean())
               for j in free}
    top = max(heights.values())
    garment_top = float((garment.patch_points[..., 1] * scale + center[1]).max())
    if garment_top > WAIST_MAX_M:
        return {}
    ring = {j for j, h in heights.items() if h > top - RING_BAND_M}
    labels = {}
    for k, panel in enumerate(garment.panels):
        for i, c in enumerate(panel.curves):
            if int(c) in ring:
                labels[(k, i)] = "lower_interface"
    return labels


def export_dropping_bad_panels(garment: Garment, center, scale: float, name: str,
                               labels: dict) -> tuple[dict, list[dict]]:
    """``garment_to_spec`` of the panels a sewing pattern can hold: a panel with fewer than two
    edges or non-finite points, or one the exporter refuses (its loop does not close, a
    degenerate edge, …), is dropped with its reason (indices: the prediction's panels) and the
    rest exported. Raises when nothing is left."""
    import re

    from reweaver.export import garment_to_spec
    keep, dropped = [], []
    for k, p in enumerate(garment.panels):
        if p.n_edges < 2 or not np.isfinite(p.edges).all() or not np.isfinite(p.scale):
            dropped.append({"panel": k, "reason": "fewer than 2 edges" if p.n_edges < 2
                            else "non-finite points"})
        else:
            keep.append(k)
    if not keep:
        raise ReweaverError(f"{name}: no panel can be exported"
                            + (f" ({len(dropped)} dropped)" if dropped else " (none predicted)"))
    while True:
        sub = Garment(curve_points=garment.curve_points, patch_points=garment.patch_points[keep],
                      adjacency=garment.adjacency[keep], panels=[garment.panels[k] for k in keep],
                      curve_scores=garment.curve_scores, meta=garment.meta)
        sub_labels = {(keep.index(k), i): v for (k, i), v in labels.items() if k in keep}
        try:
            spec = garment_to_spec(sub, center=center, scale=scale, name=name,
                                   panel_names=[f"panel_{k}" for k in keep],
                                   edge_labels=sub_labels or None)
            return spec, dropped
        except ReweaverError as exc:
            m = re.search(r"panel_(\d+)", str(exc))
            k = int(m.group(1)) if m else None
            if k is None or k not in keep:
                raise
            keep.remove(k)
            dropped.append({"panel": k, "reason": str(exc)})
            if not keep:
                # every panel refused: say why for each, not only for the last one
                raise ReweaverError(f"{name}: no panel can be exported: " + "; ".join(
                    f"panel {d['panel']}: {d['reason']}" for d in sorted(dropped, key=lambda d: d["panel"]))
                ) from exc


def _frame(outputs, meta, center, scale):
    if center is not None and scale is not None:
        return np.asarray(center, float), float(scale), "given"
    if "frame" in outputs:
        f = outputs["frame"][0].float().cpu().numpy()
        c = np.asarray(center, float) if center is not None else f[:3].astype(float)
        s = float(scale) if scale is not None else float(np.exp(f[3]))
        return c, s, "frame head"
    norm = meta.get("norm") or {}
    if "center" in norm and "scale" in norm:
        return (np.asarray(center if center is not None else norm["center"], float),
                float(scale if scale is not None else norm["scale"]), "training mean")
    raise ReweaverError("the model has no frame head and the checkpoint no training mean: "
                        "give --center and --scale")


def save_prediction(path: Path, garment: Garment, center, scale: float) -> None:
    """prediction.npz: world-frame curves/patches (metres), adjacency, panels (metres,
    edges in loop order), never pickled."""
    arrays = {"curve_points": (garment.curve_points * scale + center).astype(np.float32),
              "patch_points": (garment.patch_points * scale + center).astype(np.float32),
              "adjacency": garment.adjacency.astype(np.uint8),
              "curve_scores": np.asarray(garment.curve_scores, np.float32),
              "patch_scores": np.asarray(garment.patch_scores, np.float32),
              "panel_scale": np.array([p.scale for p in garment.panels], np.float32),
              "panel_offsets": np.cumsum([0] + [p.n_edges for p in garment.panels]).astype(np.int32)}
    n = garment.curve_points.shape[1] if garment.n_curves else 50
    edges = [p.edges * p.scale for p in garment.panels if p.n_edges]
    arrays["edge_points"] = (np.concatenate(edges) if edges else np.zeros((0, n, 2))).astype(np.float32)
    curves = [p.curves for p in garment.panels if p.n_edges]
    arrays["edge_curve"] = (np.concatenate(curves) if curves else np.zeros(0)).astype(np.int32)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    tmp.replace(path)


@torch.no_grad()
def predict(checkpoint, images, out, *, device: str = "cpu", center=None, scale=None,
            drape: bool = False, name: str = "prediction", drape_timeout: float = 900,
            body: str = "auto", body_dirs=()) -> dict:
    """Everything in the module docstring; returns a summary dict (also written as
    ``summary.json``)."""
    from reweaver.export import write_spec
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ck = load_checkpoint(checkpoint)
    meta = ck.get("meta") or {}
    stats = meta.get("stats")
    if not stats:
        raise ReweaverError("the checkpoint records no image statistics (train with this "
                            "reweaver version)", file=checkpoint)
    model, cfg = load_model(checkpoint, device)
    x = load_images(images, cfg.model.encoder.image_size, stats).to(device)
    outputs = model(x)
    garment = reconstruct(model, outputs, 0, cfg.refine)
    c, s, how = _frame(outputs, meta, center, scale)
    summary = {"images": [str(p) for p in images], "checkpoint": str(checkpoint),
               "panels": garment.n_patches, "curves": garment.n_curves,
               "edges_per_panel": [p.n_edges for p in garment.panels],
               "frame": {"center_m": c.tolist(), "scale_m": s, "from": how}}
    save_prediction(out / "prediction.npz", garment, c, s)
    labels = waist_labels(garment, c, s)
    summary["waist_labels"] = len(labels)
    spec_path = out / f"{name}_specification.json"
    try:
        spec, dropped = export_dropping_bad_panels(garment, c, s, name, labels)
        if dropped:
            summary["panels_not_exported"] = dropped
        write_spec(spec_path, spec)
        summary["specification"] = str(spec_path)
    except ReweaverError as exc:
        summary["specification_error"] = str(exc)
        log.error("no specification: %s", exc)
    mesh = None
    if drape and "specification" in summary:
        mesh = _drape(spec_path, out / "drape", drape_timeout, summary, body, body_dirs)
    try:
        from reweaver.usd import write_usd
        write_usd(out / f"{name}.usda", garment, c, s, mesh=mesh)
        summary["usd"] = str(out / f"{name}.usda")
    except ReweaverError as exc:
        summary["usd_error"] = str(exc)
    from reweaver.figures import prediction_figure
    prediction_figure(images, garment, out / f"{name}.png")
    summary["picture"] = str(out / f"{name}.png")
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def _drape(spec: Path, out: Path, timeout: float, summary: dict, body: str = "auto",
           body_dirs=()):
    """gcdts drape on the exported spec (its own process, as a user would run it)."""
    cmd = [sys.executable, "-m", "gcdts", "drape", str(spec), "--body", str(body), "--out", str(out),
           "--workers", "1", "--timeout", str(timeout)]
    for d in body_dirs:
        cmd += ["--body-dir", str(d)]
    code = subprocess.call(cmd)
    summary["drape"] = {"command": " ".join(cmd[1:]), "exit": code}
    manifest = out / "manifest.jsonl"
    if manifest.is_file():
        last = [json.loads(line) for line in manifest.read_text().splitlines() if line.strip()][-1]
        summary["drape"].update(status=last.get("status"), quality=last.get("quality"),
                                error=last.get("error"))
    sims = sorted(out.glob("samples/*/*_sim.ply"))
    if not sims:
        return None
    from gcdts.io import read_ply
    ply = read_ply(sims[0])
    summary["drape"]["mesh"] = str(sims[0])
    return (np.asarray(ply.vertices, float) / 100.0, np.asarray(ply.faces))
