"""A picture of one annotation a person can check at a glance (matplotlib, no pyplot state).

Top row: the 3D curves (coloured by curve id) with the patch points (coloured by patch id), and
the 2D panels laid out side by side, each edge in the colour of its curve (so both sides of a
seam share a colour) with the patch points' 2D coordinates behind. With rendered views, a second
row shows the curves over each view: visible points solid, hidden points as faint crosses.
"""

from __future__ import annotations

import colorsys
from pathlib import Path

import numpy as np

_GOLDEN = 0.618033988749895


def id_colors(n: int, saturation: float = 0.85, value: float = 0.85) -> np.ndarray:
    """``n`` distinct-looking RGB colours [n, 3]: hues stepped by the golden ratio, so ids
    that are close get far-apart hues."""
    return np.array([colorsys.hsv_to_rgb((0.11 + i * _GOLDEN) % 1.0, saturation,
                                         value if i % 2 == 0 else 0.65 * value)
                     for i in range(n)]).reshape(n, 3)


def _panel_layout(arrays: dict) -> np.ndarray:
    """Offsets [P, 2] placing the panels side by side in rows (shelf packing, in panel order),
    so a picture shows every panel at the same scale without overlaps."""
    pts = arrays["edge_points"]
    off_e = arrays["panel_loop_offsets"]
    n_p = len(off_e) - 1
    lo = np.array([pts[off_e[k]:off_e[k + 1]].reshape(-1, 2).min(axis=0) for k in range(n_p)])
    hi = np.array([pts[off_e[k]:off_e[k + 1]].reshape(-1, 2).max(axis=0) for k in range(n_p)])
    size = hi - lo
    gap = 0.08 * float(size.max())
    row_width = max(float(size[:, 0].max()), 1.8 * float(np.sqrt((size[:, 0] * size[:, 1]).sum())))
    out = np.empty((n_p, 2))
    x = y = row_h = 0.0
    for k in range(n_p):
        if x > 0 and x + size[k, 0] > row_width:
            x, y, row_h = 0.0, y - row_h - gap, 0.0
        out[k] = (x - lo[k, 0], y - hi[k, 1])
        x += size[k, 0] + gap
        row_h = max(row_h, size[k, 1])
    return out


def draw(arrays: dict, meta: dict, out: str | Path, images: dict | None = None,
         dpi: int = 110) -> None:
    """Save the picture to ``out`` (PNG). ``images``: view name → RGB array, for the overlay."""
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3d projection)

    has_views = "curve_pixels" in arrays and images
    n_views = len(meta.get("views", [])) if has_views else 0
    fig = Figure(figsize=(16, 7.5 if not has_views else 12), dpi=dpi)
    grid = fig.add_gridspec(2 if has_views else 1, max(4, n_views),
                            height_ratios=[1.3, 1] if has_views else [1])
    ccol = id_colors(len(arrays["curve_points"]))
    pcol = id_colors(len(arrays["patch_points"]), saturation=0.45, value=0.95)

    ax = fig.add_subplot(grid[0, :2], projection="3d")
    pts = arrays["patch_points"]
    for k in range(len(pts)):
        ax.scatter(pts[k, :, 0], pts[k, :, 2], pts[k, :, 1], s=1.5, color=pcol[k], alpha=0.5,
                   depthshade=False)
    for j, c in enumerate(arrays["curve_points"]):
        ax.plot(c[:, 0], c[:, 2], c[:, 1], color=ccol[j], lw=1.8)
        ax.scatter(*c[0, [0, 2, 1]], color=ccol[j], s=6)          # start = orientation
    allp = np.concatenate([pts.reshape(-1, 3), arrays["curve_points"].reshape(-1, 3)])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    ax.set_box_aspect((hi - lo)[[0, 2, 1]] + 1e-6)
    ax.set_xlabel("x (m)"); ax.set_ylabel("z (m)"); ax.set_zlabel("y (m)")
    ax.view_init(elev=12, azim=-70)
    counts = meta.get("counts", {})
    ax.set_title(f"{meta.get('sample', '')}: {counts.get('patches')} patches, "
                 f"{counts.get('curves')} curves ({counts.get('stitches')} seams), "
                 f"{counts.get('edges')} edges", fontsize=10)

    ax2 = fig.add_subplot(grid[0, 2:])
    off = _panel_layout(arrays)
    names = [p["name"] for p in meta.get("panels", [])]
    for k in range(len(arrays["panel_scale"])):
        uv = arrays["patch_uv"][k] + off[k]
        ax2.scatter(uv[:, 0], uv[:, 1], s=1.0, color=pcol[k], alpha=0.6)
        c = arrays["panel_center"][k] + off[k]
        if k < len(names):
            ax2.text(c[0], c[1], names[k], fontsize=6, ha="center", va="center", alpha=0.8)
    for e, p in enumerate(arrays["edge_points"]):
        q = p + off[arrays["edge_panel"][e]]
        ax2.plot(q[:, 0], q[:, 1], color=ccol[arrays["edge_curve"][e]], lw=1.6)
        # a tick at the end the curve starts from: shows orientation and edge_reversed
        ax2.scatter(*(q[-1] if arrays["edge_reversed"][e] else q[0]),
                    color=ccol[arrays["edge_curve"][e]], s=5)
    ax2.set_aspect("equal")
    ax2.set_title("2D panels (m), edges coloured by curve; dot = curve start", fontsize=10)
    ax2.tick_params(labelsize=7)

    if has_views:
        vis = arrays["curve_visible"]
        pix = arrays["curve_pixels"]
        for i, name in enumerate(meta["views"]):
            axv = fig.add_subplot(grid[1, i])
            img = images.get(name)
            if img is not None:
                axv.imshow(img)        # default extent: integer pixel centres, as curve_pixels
            for j in range(pix.shape[1]):
                p, v = pix[i, j], vis[i, j]
                axv.scatter(p[v, 0], p[v, 1], s=2.0, color=ccol[j])
                axv.scatter(p[~v, 0], p[~v, 1], s=2.0, color=ccol[j], alpha=0.25, marker="x",
                            linewidths=0.5)
            if img is not None:
                axv.set_xlim(-0.5, img.shape[1] - 0.5); axv.set_ylim(img.shape[0] - 0.5, -0.5)
            axv.set_title(f"{name}: {int(vis[i].sum())}/{vis[i].size} curve points visible",
                          fontsize=9)
            axv.axis("off")
    fig.tight_layout()
    fig.savefig(str(out), dpi=dpi)


def read_view_images(folder: str | Path, names: list[str]) -> dict:
    from gcdts.io.images import read_rgb
    out = {}
    for n in names:
        p = Path(folder) / "views" / f"{n}.png"
        if p.is_file():
            out[n] = read_rgb(p)
    return out
