"""GCD-style garment textures: one flat colour per panel, a dark outline along every panel edge,
laid out in the garment mesh's own UV space (the PLY's ``s, t``; GCD_FORMAT §2.3–2.4).

GarmentCodeData ships such an image with every sample (``<name>_texture.png``); garments made by
``gcdts synth`` / ``gcdts drape`` have none, so :func:`make_texture` draws one in the same style
from the mesh: each UV island (= one panel) filled with its colour, every boundary loop of the
island stroked in black. The style constants below were measured on the five real GCD samples in
``../shared/data/gcd/samples`` (our measurement, not GCD's code):

- resolution: 11.55 texture pixels per cm of pattern (width / u-divisor and height / v-divisor
  agree to 0.1 % in every sample);
- fill: RGBA with alpha 166, outside the islands (255, 255, 255, 0); outline: (0, 0, 0, 255),
  5 px wide (0.43 cm), centred on the panel boundary;
- pixel (x, y) ↔ UV: ``x = s·W``, ``y = (1 − t)·H`` (row 0 is the top, t = 1).

Pure Python (numpy + Pillow); no ``bpy``.
"""

from __future__ import annotations

import numpy as np

from gcdts.textures.library import TextureError

STYLE_VERSION = 1
PX_PER_CM = 11.55
OUTLINE_CM = 5.0 / PX_PER_CM
FILL_ALPHA = 166
OUTLINE_RGBA = (0, 0, 0, 255)
BACKGROUND_RGBA = (255, 255, 255, 0)
MAX_SIDE = 4608               # larger garments are drawn at fewer pixels per cm (outline in cm)
ASPECT_TOL = 0.03             # a texture whose W/H differs more from the UV divisors' is not this mesh's

# Fill colours (sRGB, 0-255): the fills that occur in the five GCD samples' textures, used in a
# per-garment random order so generated textures look like GCD's.
PALETTE = (
    (226, 217, 226), (140, 175, 197), (154, 55, 80), (70, 18, 64), (79, 25, 112),
    (96, 102, 182), (124, 162, 194), (94, 69, 166), (48, 19, 56), (172, 194, 204),
    (105, 137, 190), (150, 182, 199), (161, 63, 80), (98, 120, 187), (174, 80, 81),
    (109, 27, 78), (88, 22, 71), (54, 17, 57), (203, 210, 215), (169, 73, 80),
    (164, 190, 202), (186, 102, 87), (91, 49, 150), (107, 141, 191), (129, 166, 195),
    (53, 17, 56), (80, 20, 68), (97, 112, 185), (215, 215, 221), (196, 206, 212),
)


def panel_colours(rng: np.random.Generator, n_panels: int) -> list[list[int]]:
    """One fill colour per panel: the palette in a random order (distinct while it lasts)."""
    order = rng.permutation(len(PALETTE))
    return [list(PALETTE[int(order[k % len(order)])]) for k in range(n_panels)]


def texture_size(uv_scale_cm, px_per_cm: float = PX_PER_CM, max_side: int = MAX_SIDE):
    """(width, height, px_per_cm) of a texture for a mesh whose UV axes span ``uv_scale_cm``
    [2] cm (the divisors of §2.4): GCD's resolution, reduced when a side would pass ``max_side``."""
    su, sv = (float(x) for x in uv_scale_cm)
    if not (su > 0 and sv > 0 and np.isfinite(su) and np.isfinite(sv)):
        raise TextureError(f"UV divisors {su:g}, {sv:g} cm are not positive")
    ppc = min(px_per_cm, max_side / max(su, sv))
    return max(2, int(round(su * ppc))), max(2, int(round(sv * ppc))), ppc


def boundary_loops(faces: np.ndarray, vertex_panel: np.ndarray) -> dict[int, list[np.ndarray]]:
    """Every closed boundary loop of every UV island: {panel: [vertex ids in loop order]}.

    A directed face edge whose reverse is not in the mesh is a boundary edge; the PLY's UV copies
    make each island a separate component, so its boundary is the panel's outline (dart cuts
    included). Loops are followed edge to edge; a vertex with several outgoing boundary edges
    (a pinch) is walked once per edge."""
    f = np.asarray(faces, np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    n = int(f.max()) + 1
    key = e[:, 0] * n + e[:, 1]
    rev = e[:, 1] * n + e[:, 0]
    b = e[~np.isin(key, rev)]
    nxt: dict[int, list[int]] = {}
    for a, c in b.tolist():
        nxt.setdefault(a, []).append(c)
    out: dict[int, list[np.ndarray]] = {}
    used: set[tuple[int, int]] = set()
    for a0, c0 in b.tolist():
        if (a0, c0) in used:
            continue
        loop, a, c = [a0], a0, c0
        while (a, c) not in used:
            used.add((a, c))
            loop.append(c)
            cands = [x for x in nxt.get(c, []) if (c, x) not in used]
            if not cands:
                break
            a, c = c, cands[0]
        if len(loop) >= 4 and loop[-1] == loop[0]:
            out.setdefault(int(vertex_panel[a0]), []).append(np.asarray(loop[:-1], np.int64))
    return out


def to_pixels(uv: np.ndarray, width: int, height: int) -> np.ndarray:
    """UV [N, 2] (s, t) → texture pixel coordinates [N, 2] (x right, y down)."""
    uv = np.asarray(uv, float)
    return np.stack([uv[:, 0] * width, (1.0 - uv[:, 1]) * height], axis=1)


def make_texture(uv: np.ndarray, faces: np.ndarray, vertex_panel: np.ndarray, n_panels: int,
                 uv_scale_cm, colours, px_per_cm: float = PX_PER_CM,
                 max_side: int = MAX_SIDE) -> tuple[np.ndarray, dict]:
    """Draw a GCD-style texture: RGBA uint8 [H, W, 4] and a record of how (size, pixels per cm,
    outline width in px, fill colours, style version).

    ``uv`` [N, 2] are the mesh's UVs in [0, 1], ``faces`` [F, 3], ``vertex_panel`` [N],
    ``uv_scale_cm`` [2] the cm one UV unit spans along s and t, ``colours`` one RGB per panel."""
    from PIL import Image, ImageDraw
    uv = np.asarray(uv, float)
    if uv.ndim != 2 or uv.shape[1] != 2 or not np.isfinite(uv).all():
        raise TextureError("mesh UVs must be finite [N, 2]")
    if uv.min() < -1e-6 or uv.max() > 1 + 1e-6:
        raise TextureError(f"mesh UVs leave [0, 1] ({uv.min():.3g} … {uv.max():.3g}): not a "
                           "texture layout")
    if len(colours) < n_panels:
        raise TextureError(f"{len(colours)} colours for {n_panels} panels")
    W, H, ppc = texture_size(uv_scale_cm, px_per_cm, max_side)
    width_px = max(1, int(round(OUTLINE_CM * ppc)))
    loops = boundary_loops(faces, vertex_panel)
    missing = sorted(set(range(n_panels)) - set(loops))
    if missing:
        raise TextureError(f"panel {missing[0]} has no closed boundary in the mesh")
    img = Image.new("RGBA", (W, H), BACKGROUND_RGBA)
    draw = ImageDraw.Draw(img)
    px = to_pixels(uv, W, H)
    for k in range(n_panels):
        ls = loops[k]
        areas = [abs(_area(px[lp])) for lp in ls]
        outer = ls[int(np.argmax(areas))]
        draw.polygon([tuple(p) for p in px[outer].tolist()],
                     fill=(*[int(c) for c in colours[k]], FILL_ALPHA))
        for lp in ls:
            if lp is not outer:                      # a hole: back to the background
                draw.polygon([tuple(p) for p in px[lp].tolist()], fill=BACKGROUND_RGBA)
    for k in range(n_panels):
        for lp in loops[k]:
            pts = [tuple(p) for p in px[np.append(lp, lp[0])].tolist()]
            draw.line(pts, fill=OUTLINE_RGBA, width=width_px, joint="curve")
    info = {"style_version": STYLE_VERSION, "size": [W, H], "px_per_cm": round(ppc, 6),
            "outline_px": width_px, "outline_cm": round(width_px / ppc, 6),
            "fill_alpha": FILL_ALPHA, "panel_colours": [list(map(int, c)) for c in colours[:n_panels]]}
    return np.asarray(img), info


def _area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def check_layout(size: tuple[int, int], uv_scale_cm, file=None) -> None:
    """A garment texture must have the aspect of the mesh's UV layout (W / H = the u divisor /
    the v divisor, §2.4); otherwise it belongs to another mesh (or was resized) and its panels
    would land off the mesh's islands."""
    W, H = size
    su, sv = (float(x) for x in uv_scale_cm)
    want, got = su / sv, W / H
    if abs(got / want - 1.0) > ASPECT_TOL:
        raise TextureError(f"garment texture is {W}x{H} (aspect {got:.3f}) but the mesh's UV "
                           f"layout spans {su:.1f} x {sv:.1f} cm (aspect {want:.3f}): not this "
                           "garment's texture", file=file)
