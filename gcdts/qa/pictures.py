"""Pictures for the QA report: histograms, bar charts (matplotlib) and contact sheets (Pillow).

Every function returns encoded image bytes, so the report can embed them (self-contained HTML).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

SHEET_VIEW_PX = 200


def _fig_bytes(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80, bbox_inches="tight")
    import matplotlib.pyplot as plt
    plt.close(fig)
    return buf.getvalue()


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def histogram(values, title: str, xlabel: str, lines: dict[str, float] | None = None,
              log: bool = False, bins: int = 40) -> bytes:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.2, 2.6))
    v = np.asarray([x for x in values if np.isfinite(x)])
    if len(v):
        if log and v.min() > 0:
            edges = np.logspace(np.log10(v.min()), np.log10(max(v.max(), v.min() * 1.0001)), bins)
            ax.set_xscale("log")
        else:
            edges = bins
        ax.hist(v, bins=edges, color="#4472c4")
    for name, x in (lines or {}).items():
        ax.axvline(x, color="#c00000", ls="--", lw=1)
        ax.text(x, ax.get_ylim()[1] * 0.9, f" {name}", color="#c00000", fontsize=7)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.tick_params(labelsize=7)
    return _fig_bytes(fig)


def two_histograms(a, b, labels: tuple[str, str], title: str, xlabel: str, lines=None) -> bytes:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.2, 2.6))
    both = [x for x in list(a) + list(b) if np.isfinite(x)]
    if both:
        edges = np.linspace(min(both), max(both) + 1e-9, 40)
        for vals, lab, col in ((a, labels[0], "#4472c4"), (b, labels[1], "#ed7d31")):
            if len(vals):
                ax.hist(vals, bins=edges, alpha=0.6, label=f"{lab} ({len(vals)})", color=col)
        ax.legend(fontsize=7)
    for name, x in (lines or {}).items():
        ax.axvline(x, color="#c00000", ls="--", lw=1)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.tick_params(labelsize=7)
    return _fig_bytes(fig)


def bars(counter: dict, title: str, xlabel: str = "", sort_keys: bool = True, top: int = 40) -> bytes:
    plt = _plt()
    items = sorted(counter.items(), key=lambda kv: (kv[0] if sort_keys else -kv[1]))
    if not sort_keys:
        items = items[:top]
    fig, ax = plt.subplots(figsize=(max(3.0, min(9.0, 0.25 * len(items) + 2)), 2.6))
    if items:
        ax.bar(range(len(items)), [v for _, v in items], color="#4472c4")
        ax.set_xticks(range(len(items)))
        ax.set_xticklabels([str(k) for k, _ in items], rotation=60 if len(items) > 8 else 0,
                           fontsize=7, ha="right" if len(items) > 8 else "center")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.tick_params(labelsize=7)
    return _fig_bytes(fig)


def scatter(x, y, title: str, xlabel: str, ylabel: str) -> bytes:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.2, 2.8))
    ax.scatter(x, y, s=4, alpha=0.5, color="#4472c4")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    return _fig_bytes(fig)


def _palette(n: int) -> np.ndarray:
    import colorsys
    return np.array([colorsys.hsv_to_rgb((0.61803 * i) % 1.0, 0.85, 1.0) for i in range(max(n, 1))]) * 255


def contact_sheet(folder: str | Path, caption: str = "") -> bytes | None:
    """The four views side by side, visible annotation curves overlaid (one colour per curve,
    hidden points left out), as JPEG bytes; None when the sample has no views."""
    from PIL import Image, ImageDraw

    from gcdts.io.images import ImageError, read_rgb
    folder = Path(folder)
    cams_path = folder / "cameras.json"
    if not cams_path.is_file():
        return None
    from gcdts.errors import GcdtsError
    from gcdts.qa.checks import read_cameras
    try:
        cams = read_cameras(folder)
    except GcdtsError:
        return None                      # a torn cameras.json: flagged by the sample's checks
    pix = vis = None
    try:
        from gcdts.annotate.store import read_annotation
        arrays, _ = read_annotation(folder)
        pix, vis = arrays.get("curve_pixels"), arrays.get("curve_visible")
    except Exception:
        pass
    tiles = []
    for vi, cam in enumerate(cams):
        path = folder / "views" / f"{cam['name']}.png"
        if not path.is_file():
            continue
        try:
            im = Image.fromarray(read_rgb(path))
        except ImageError:
            continue                     # a broken view is flagged by the checks, not drawn
        W, H = im.size
        s = SHEET_VIEW_PX / max(W, H)
        im = im.resize((max(1, round(W * s)), max(1, round(H * s))), Image.BILINEAR)
        if pix is not None and vi < len(pix):
            draw = ImageDraw.Draw(im)
            colours = _palette(pix.shape[1])
            for c in range(pix.shape[1]):
                col = tuple(int(x) for x in colours[c])
                pts = (pix[vi, c] + 0.5) * s - 0.5
                for (u, v), ok in zip(pts, vis[vi, c]):
                    if ok:
                        draw.point((float(u), float(v)), fill=col)
        tiles.append(im)
    if not tiles:
        return None
    h = max(t.size[1] for t in tiles)
    sheet = Image.new("RGB", (sum(t.size[0] for t in tiles) + 4 * (len(tiles) - 1), h + 16), "white")
    x = 0
    for t in tiles:
        sheet.paste(t, (x, 16))
        x += t.size[0] + 4
    ImageDraw.Draw(sheet).text((2, 2), caption[:120], fill=(0, 0, 0))
    buf = io.BytesIO()
    sheet.save(buf, format="JPEG", quality=82)
    return buf.getvalue()


def side_by_side(samples, caption: str = "", views=("front", "back"), px: int = 256) -> bytes | None:
    """The same sample's renders from several datasets (e.g. the two garment texture modes)
    side by side: for each ``(sample folder, label)`` its ``views``, each captioned with the
    label, the view and its seam-cue ratio; JPEG bytes, None when no view can be read."""
    from PIL import Image, ImageDraw

    from gcdts.io.images import ImageError, read_index, read_rgb
    from gcdts.qa.checks import seam_cue_ratio
    tiles = []
    for folder, label in samples:
        for v in views:
            try:
                rgb = read_rgb(Path(folder) / "views" / f"{v}.png")
                lab = read_index(Path(folder) / "views" / f"{v}_panels.png")
            except ImageError:
                continue
            r = seam_cue_ratio(rgb, lab) if rgb.shape[:2] == lab.shape else None
            im = Image.fromarray(rgb)
            s = px / max(im.size)
            im = im.resize((max(1, round(im.size[0] * s)), max(1, round(im.size[1] * s))), Image.BILINEAR)
            tiles.append((im, f"{label} {v}" + (f"  seam cue {r:.2f}" if r is not None else "")))
    if not tiles:
        return None
    h = max(t.size[1] for t, _ in tiles)
    sheet = Image.new("RGB", (sum(t.size[0] for t, _ in tiles) + 4 * (len(tiles) - 1), h + 30), "white")
    draw = ImageDraw.Draw(sheet)
    x = 0
    for t, text in tiles:
        sheet.paste(t, (x, 30))
        draw.text((x + 2, 16), text[:60], fill=(0, 0, 0))
        x += t.size[0] + 4
    draw.text((2, 2), caption[:120], fill=(0, 0, 0))
    buf = io.BytesIO()
    sheet.save(buf, format="JPEG", quality=85)
    return buf.getvalue()
