"""Pictures of predictions: curves projected into the rendered views, 2D panels side by side."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from reweaver.data.reader import VIEWS
from reweaver.structures import Garment, Panel


def project(points_world: np.ndarray, K, R, t) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV projection of [N, 3] world points (docs/format.md: x_cam = R·X + t, integer pixel
    centres) → (pixels [N, 2], in front of the camera [N] bool)."""
    cam = points_world @ np.asarray(R).T + np.asarray(t)
    z = cam[:, 2]
    uv = cam @ np.asarray(K).T
    with np.errstate(divide="ignore", invalid="ignore"):
        px = uv[:, :2] / uv[:, 2:3]
    return px, z > 1e-6


def _panel_xy(panel: Panel) -> np.ndarray:
    return panel.loop() * panel.scale


def _draw_panels(ax, pred: Panel | None, gt: Panel | None, title: str) -> None:
    for p, colour, lw in ((gt, "#1a7f37", 2.0), (pred, "#d1242f", 1.2)):
        if p is None or p.n_edges == 0:
            continue
        xy = _panel_xy(p)
        xy = xy - xy.mean(0)
        xy = np.vstack([xy, xy[:1]])
        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=lw)
        joints = np.array([e[0] for e in p.edges]) * p.scale - (p.loop() * p.scale).mean(0)
        ax.plot(joints[:, 0], joints[:, 1], "o", color=colour, ms=2.5)
    ax.set_title(title, fontsize=7)
    ax.set_aspect("equal")
    ax.axis("off")


def garment_figure(sample: Path, pred: Garment, gt: Garment, path: Path,
                   matches: list[tuple[int, int]] | None = None, max_panels: int = 12) -> Path:
    """Top row: the four rendered views with annotated curves (green) and predicted curves
    (red) projected through ``cameras.json``; below: matched panels, true (green) vs
    predicted (red), in metres, each centred."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    from reweaver.metrics import match_patches
    sample = Path(sample)
    cams = {c["name"]: c for c in json.loads((sample / "cameras.json").read_text())["views"]}
    with np.load(sample / "annotation.npz", allow_pickle=False) as z:
        center, scale = z["norm_center"], float(z["norm_scale"].reshape(-1)[0])
    matches = matches if matches is not None else match_patches(pred, gt)
    n_pan = min(max_panels, max(len(matches), 1))
    cols = 4
    rows = 1 + -(-n_pan // cols)
    fig = plt.figure(figsize=(10, 2.6 * rows), dpi=110)
    for i, v in enumerate(VIEWS):
        ax = fig.add_subplot(rows, cols, i + 1)
        with Image.open(sample / "views" / f"{v}.png") as im:
            ax.imshow(np.asarray(im.convert("RGB")))
        c = cams[v]
        for g, colour, lw in ((gt, "#1a7f37", 1.6), (pred, "#d1242f", 0.9)):
            for curve in g.curve_points:
                px, front = project(curve * scale + center, c["K"], c["R"], c["t"])
                px[~front] = np.nan
                ax.plot(px[:, 0], px[:, 1], color=colour, lw=lw)
        ax.set_xlim(0, c["width"])
        ax.set_ylim(c["height"], 0)
        ax.set_title(v, fontsize=8)
        ax.axis("off")
    for k, (p, g) in enumerate(matches[:n_pan]):
        ax = fig.add_subplot(rows, cols, cols + k + 1)
        _draw_panels(ax, pred.panels[p], gt.panels[g],
                     f"panel {g}: {pred.panels[p].n_edges} / {gt.panels[g].n_edges} edges")
    fig.suptitle(f"{sample.name}: {pred.n_patches} panels predicted, {gt.n_patches} true "
                 "(red: predicted, green: annotated)", fontsize=9)
    return _save(fig, path)


def _save(fig, path) -> Path:
    import matplotlib.pyplot as plt
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def prediction_figure(images, pred: Garment, path: Path, max_panels: int = 8) -> Path:
    """Top row: the input images; middle row: the predicted 3D curves seen from the four
    nominal view directions (orthographic, unit-ball frame); bottom: predicted panels (metres)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image
    n_pan = min(max_panels, max(pred.n_patches, 1))
    rows = 2 + -(-n_pan // 4)
    fig = plt.figure(figsize=(10, 2.6 * rows), dpi=110)
    # view directions (azimuth about +y; 0 = front, camera on +z)
    az = {"front": 0.0, "back": 180.0, "left": 90.0, "right": 270.0}
    for i, (v, img) in enumerate(zip(VIEWS, images)):
        ax = fig.add_subplot(rows, 4, i + 1)
        with Image.open(img) as im:
            ax.imshow(np.asarray(im.convert("RGB")))
        ax.set_title(f"{v} (input)", fontsize=8)
        ax.axis("off")
        ax = fig.add_subplot(rows, 4, 4 + i + 1)
        a = np.radians(az[v])
        right = np.array([np.cos(a), 0.0, -np.sin(a)])      # image x axis seen from azimuth a
        for j, c in enumerate(pred.curve_points):
            free = pred.adjacency[:, j].sum() == 1 if pred.adjacency.size else True
            ax.plot(c @ right, c[:, 1], color="#d1242f" if free else "#0969da", lw=0.9)
        ax.set_aspect("equal")
        ax.set_xlim(-1, 1)
        ax.set_ylim(-1, 1)
        ax.set_title(f"{v}: curves (red: free, blue: seams)", fontsize=7)
        ax.axis("off")
    for k, panel in enumerate(pred.panels[:n_pan]):
        ax = fig.add_subplot(rows, 4, 8 + k + 1)
        _draw_panels(ax, panel, None, f"panel {k}: {panel.n_edges} edges, {panel.scale * 100:.0f} cm")
    fig.suptitle(f"{pred.n_patches} panels, {pred.n_curves} curves", fontsize=9)
    return _save(fig, path)
