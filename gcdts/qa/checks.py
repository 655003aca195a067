"""Per-sample QA: annotation geometry, images, annotation ↔ render agreement, seam-cue leakage.

:func:`check_sample` reads one ``samples/<id>/`` folder and returns a plain dict (picklable, so
worker processes can stream results to the aggregator): figures under ``metrics``, flags with
severity, topology and coverage facts, per-view image figures and a few value lists for the
distributions. Nothing here holds more than one sample in memory.

Pixel convention (``docs/render.md``): OpenCV, pixel centres at integer coordinates, so a projected
point (u, v) falls in pixel (round(v), round(u)).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
from gcdts.dataset import VIEWS
from gcdts.qa.thresholds import Thresholds

GATHER_RATIO = 1.02          # a stitch whose spec edge lengths differ more than this is gathered


def _flag(out, check, severity, message):
    out["flags"].append({"check": check, "severity": severity, "message": message})


# ------------------------------------------------------------------------------------ readers

def read_rgb(path: Path) -> np.ndarray:
    from PIL import Image
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def read_labels(path: Path) -> np.ndarray:
    from PIL import Image
    with Image.open(path) as im:
        arr = np.asarray(im)
    if arr.ndim != 2:
        raise ValueError(f"{path}: index map must be single-channel, got shape {arr.shape}")
    return arr.astype(np.int32)


def read_depth(path: Path) -> np.ndarray:
    from gcdts.annotate.views import read_depth_exr
    from gcdts.errors import GcdtsError
    try:
        return read_depth_exr(path)
    except GcdtsError as exc:
        raise ValueError(str(exc)) from exc


def garment_family(panel_names) -> str:
    """A coarse family from panel names (GCD and our synth both use descriptive names)."""
    s = " ".join(panel_names).lower()
    top = any(k in s for k in ("torso", "bodice", "top", "shirt", "ftorso", "btorso"))
    skirt = "skirt" in s
    pants = "pant" in s
    if top and pants:
        return "jumpsuit"
    if top and skirt:
        return "dress"
    if pants:
        return "pants"
    if skirt:
        return "skirt"
    if top:
        return "top"
    return "other"


# ------------------------------------------------------------------------------- annotations

def _annotation_checks(out, a: dict, meta: dict, pattern, th: Thresholds):
    m = out["metrics"]
    for key, arr in a.items():
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            if key in ("curve_depth",):        # +inf depth of off-screen points is legitimate
                continue
            _flag(out, "finite", "error", f"NaN or infinite values in {key}")
    P = a["patch_points"].shape[0]
    C = a["curve_points"].shape[0]
    E = a["edge_points"].shape[0]
    off = a["panel_loop_offsets"]
    loop = a["panel_loop"]
    edge_curve, edge_rev = a["edge_curve"], a["edge_reversed"]
    curve_edges = a["curve_edges"]
    n_edges_panel = np.diff(off)
    kinds = Counter(e.get("kind", "?") for e in meta.get("edges", []))
    out["topology"] = {"panels": int(P), "curves": int(C), "edges": int(E),
                       "stitches": int(np.sum(a["curve_stitch"] >= 0)),
                       "edges_per_panel": n_edges_panel.tolist(), "curvature": dict(kinds),
                       "family": garment_family([p["name"] for p in meta.get("panels", [])])}
    if pattern is not None:
        n_st = len(pattern.stitches)
        exp_c = n_st + (pattern.n_edges - 2 * n_st)
        if (P, C, E) != (len(pattern.panels), exp_c, pattern.n_edges):
            _flag(out, "counts", "error", f"counts (patches {P}, curves {C}, edges {E}) differ from the "
                  f"spec ({len(pattern.panels)}, {exp_c} = stitches + free edges, {pattern.n_edges})")
    shapes = {"patch_points": (P, None, 3), "patch_uv": (P, None, 2), "curve_points": (C, None, 3),
              "edge_points": (E, None, 2), "adjacency": (P, C)}
    for key, shape in shapes.items():
        got = a[key].shape
        if len(got) != len(shape) or any(s is not None and s != g for s, g in zip(shape, got)):
            _flag(out, "counts", "error", f"{key} has shape {got}, expected {shape}")
    if P > th.max_patches:
        _flag(out, "budget", "warning", f"{P} patches exceed the model's budget of {th.max_patches}")
    if C > th.max_curves:
        _flag(out, "budget", "warning", f"{C} curves exceed the model's budget of {th.max_curves}")

    ep, cp = a["edge_points"].astype(np.float64), a["curve_points"].astype(np.float64)
    scale = np.maximum(a["panel_scale"].astype(np.float64), 1e-9)
    worst_loop, worst_corner = 0.0, 0.0
    for k in range(P):
        ids = loop[off[k]:off[k + 1]]
        if len(ids) == 0:
            continue
        nxt = np.roll(ids, -1)
        gap = np.linalg.norm(ep[ids, -1] - ep[nxt, 0], axis=1).max() / (2.0 * scale[k])
        worst_loop = max(worst_loop, float(gap))
        # 3D: the curve end at edge ids[i]'s end corner meets the curve start at ids[i+1]'s start
        end_pt = cp[edge_curve[ids], np.where(edge_rev[ids], 0, -1)]
        start_pt = cp[edge_curve[nxt], np.where(edge_rev[nxt], -1, 0)]
        worst_corner = max(worst_corner, float(np.linalg.norm(end_pt - start_pt, axis=1).max()))
    m["loop_closure_rel"] = worst_loop
    m["corner_gap_m"] = worst_corner
    if worst_loop > th.loop_closure_rel:
        _flag(out, "loop_closure", "error", f"a panel's 2D edges leave a gap of {worst_loop:.2g} "
              f"of its size (max {th.loop_closure_rel:g})")
    if worst_corner > th.corner_gap_m:
        _flag(out, "corner_gap", "error", f"3D curves meeting at a corner are {worst_corner * 100:.2f} cm "
              f"apart (max {th.corner_gap_m * 100:g} cm)")

    e_len = np.linalg.norm(np.diff(ep, axis=1), axis=-1).sum(axis=1)
    c_len = np.linalg.norm(np.diff(cp, axis=1), axis=-1).sum(axis=1)
    if pattern is not None and E == pattern.n_edges:
        from gcdts.pattern import pattern_edges
        batch, rows = pattern_edges(pattern)
        row_of = {r: i for i, r in enumerate(rows)}
        keys = [(e["panel"], e["edge"]) for e in meta["edges"]]
        spec_len = batch.lengths[[row_of[k] for k in keys]] / 100.0
        rel = np.abs(a["edge_length"] - spec_len) / np.maximum(spec_len, 1e-9)
        # edge_points are 50 samples: their polyline is shorter than the curve by O(h²)
        m["edge_length_rel"] = float(rel.max())
        if rel.max() > th.edge_length_rel:
            e = int(np.argmax(rel))
            _flag(out, "edge_length", "error", f"edge {e} ({keys[e][0]}[{keys[e][1]}]) 2D length differs "
                  f"from the spec by {rel[e] * 100:.2f}%")
    else:
        spec_len = a["edge_length"].astype(np.float64)
    ratio_err, stretch, stretch_g = [], [], []
    for j in range(C):
        ea, eb = curve_edges[j]
        if eb >= 0:
            la, lb = a["edge_length"][ea], a["edge_length"][eb]
            sa, sb = spec_len[ea], spec_len[eb]
            gathered = max(sa, sb) / max(min(sa, sb), 1e-12) > GATHER_RATIO
            ratio_err.append(abs((la / lb) / (sa / sb) - 1.0))
            s = c_len[j] / max(min(la, lb), 1e-12)
            (stretch_g if gathered else stretch).append(float(s))
        else:
            stretch.append(float(c_len[j] / max(a["edge_length"][ea], 1e-12)))
    m["seam_ratio_rel"] = float(max(ratio_err, default=0.0))
    if ratio_err and max(ratio_err) > th.seam_ratio_rel:
        _flag(out, "seam_ratio", "error", f"stitched 2D edges break the spec's length ratio by "
              f"{max(ratio_err) * 100:.2f}%")
    out["values"]["stretch"] = stretch
    out["values"]["stretch_gathered"] = stretch_g
    allst = np.asarray(stretch + stretch_g)
    if len(allst):
        m["stretch_min"], m["stretch_max"] = float(allst.min()), float(allst.max())
        bad = int(np.sum((allst < th.stretch_low) | (allst > th.stretch_high)))
        if bad:
            _flag(out, "stretch", "warning", f"{bad} of {len(allst)} curves are stretched outside "
                  f"[{th.stretch_low}, {th.stretch_high}] of their 2D edge (range "
                  f"{allst.min():.2f}–{allst.max():.2f})")
    m["gathered_seams"] = len(stretch_g)


# ------------------------------------------------------------------------------------- images

def label_boundaries(lab: np.ndarray) -> np.ndarray:
    """Pixels on a change of label where at least one side is garment (label ≥ 2)."""
    b = np.zeros(lab.shape, bool)
    for axis in (0, 1):
        a0 = lab[:, :-1] if axis == 1 else lab[:-1]
        a1 = lab[:, 1:] if axis == 1 else lab[1:]
        m = (a0 != a1) & ((a0 >= 2) | (a1 >= 2))
        if axis == 1:
            b[:, :-1] |= m
            b[:, 1:] |= m
        else:
            b[:-1] |= m
            b[1:] |= m
    return b


def curve_boundary_distance(lab: np.ndarray, pixels: np.ndarray, visible: np.ndarray,
                            adjacency: np.ndarray, k: int = 32, cap: float = 20.0) -> np.ndarray:
    """Distance (px) from every visible projected curve point to the nearest boundary pixel of
    one of *its own* panels (a pixel of that panel with a differently labelled neighbour).

    ``pixels`` [C, n, 2], ``visible`` [C, n], ``adjacency`` [P, C]. Points with no own-panel
    boundary among their ``k`` nearest boundary pixels get at least that k-th distance (≤ ``cap``).
    """
    from scipy.spatial import cKDTree
    H, W = lab.shape
    edge = np.zeros(lab.shape, bool)
    edge[:, :-1] |= lab[:, :-1] != lab[:, 1:]
    edge[:, 1:] |= lab[:, :-1] != lab[:, 1:]
    edge[:-1] |= lab[:-1] != lab[1:]
    edge[1:] |= lab[:-1] != lab[1:]
    edge &= lab >= 2
    ys, xs = np.nonzero(edge)
    C, n = visible.shape
    iu, iv = np.rint(pixels[..., 0]), np.rint(pixels[..., 1])
    ok = visible & (iu >= 0) & (iu < W) & (iv >= 0) & (iv < H)
    if not ok.any():
        return np.zeros(0)
    if len(xs) == 0:
        return np.full(int(ok.sum()), cap)
    tree = cKDTree(np.stack([xs, ys], axis=1))
    curve_of = np.broadcast_to(np.arange(C)[:, None], (C, n))[ok]
    pts = pixels[ok].astype(np.float64)
    kk = min(k, len(xs))
    dist, idx = tree.query(pts, k=kk)
    dist, idx = dist.reshape(len(pts), kk), idx.reshape(len(pts), kk)
    labels = lab[ys[idx], xs[idx]] - 2                                 # [N, k] panel index
    own = adjacency.T.astype(bool)                                     # [C, P]
    lab_ok = (labels >= 0) & (labels < own.shape[1])
    mine = np.zeros_like(lab_ok)
    mine[lab_ok] = own[np.broadcast_to(curve_of[:, None], labels.shape)[lab_ok], labels[lab_ok]]
    best = np.where(mine, dist, np.inf).min(axis=1)
    fallback = np.minimum(dist[:, -1], cap)
    return np.where(np.isfinite(best), best, np.maximum(fallback, cap if kk < k else fallback))


def seam_leak(rgb: np.ndarray, lab: np.ndarray, max_inside: int = 40000):
    """Mean colour jump between neighbouring garment pixels across panel seams and inside
    panels (a deterministic subset of at most ``max_inside`` inside pairs per direction).

    Returns (across, inside, n_across) in 0–255 units (mean over the three channels)."""
    flat_rgb = rgb.reshape(-1, 3).astype(np.int16)
    flat_lab = lab.ravel()
    H, W = lab.shape
    acc = inn = 0.0
    n_acc = n_in = 0
    for step in (1, W):                       # right neighbour, lower neighbour
        a = np.flatnonzero(flat_lab >= 2)
        a = a[(a + step < H * W) & ((step != 1) | (a % W != W - 1))]
        b = a + step
        g = flat_lab[b] >= 2
        a, b = a[g], b[g]
        across = flat_lab[a] != flat_lab[b]
        ia, ib = a[across], b[across]
        acc += float(np.abs(flat_rgb[ia] - flat_rgb[ib]).sum()) / 3.0
        n_acc += len(ia)
        ja, jb = a[~across], b[~across]
        if len(ja) > max_inside:
            pick = np.linspace(0, len(ja) - 1, max_inside).astype(np.int64)
            ja, jb = ja[pick], jb[pick]
        inn += float(np.abs(flat_rgb[ja] - flat_rgb[jb]).sum()) / 3.0
        n_in += len(ja)
    return (acc / n_acc if n_acc else math.nan), (inn / n_in if n_in else math.nan), n_acc


def _panel_proximity(mesh_path: Path):
    """A function ``(points [M, 3], panels [M], radius) → [M] bool``, true where panel
    ``panels[i]`` of a rendered sample's ``garment.ply`` (metres, per-vertex ``panel``) has a
    vertex within ``radius`` of ``points[i]``. The mesh is read on the first call (most samples
    never need it); an unreadable mesh gives all false."""
    from scipy.spatial import cKDTree

    from gcdts.io import read_ply
    trees: dict = {}

    def tree(p: int):
        if "mesh" not in trees:
            try:
                mesh = read_ply(mesh_path)
                trees["mesh"] = (np.asarray(mesh.vertices, np.float64),
                                 np.asarray(mesh.vertex_data["panel"]).astype(np.int64))
            except (OSError, ValueError, KeyError):
                trees["mesh"] = None
        if trees["mesh"] is None:
            return None
        if p not in trees:
            verts, panel = trees["mesh"]
            sel = verts[panel == p]
            trees[p] = cKDTree(sel) if len(sel) else None
        return trees[p]

    def near(points, panels, radius):
        hit = np.zeros(len(points), bool)
        for p in np.unique(panels):
            t = tree(int(p))
            if t is not None:
                m = panels == p
                hit[m] = t.query(points[m])[0] <= radius
        return hit
    return near


def _view_checks(out, folder: Path, a: dict | None, th: Thresholds):
    cams_path = folder / "cameras.json"
    if not cams_path.is_file():
        return
    cams = json.loads(cams_path.read_text())["views"]
    m = out["metrics"]
    curve_d, patch_ok, patch_vis, leak = [], 0, 0, []
    layered_n, seen_n = 0, 0
    near_panel = _panel_proximity(folder / "garment.ply")
    for vi, cam in enumerate(cams):
        name = cam["name"]
        v = {}
        try:
            rgb = read_rgb(folder / "views" / f"{name}.png")
            lab = read_labels(folder / "views" / f"{name}_panels.png")
            depth = read_depth(folder / "views" / f"{name}_depth.exr")
        except (OSError, ValueError) as exc:
            _flag(out, "files", "error", f"view {name}: {exc}")
            continue
        H, W = lab.shape
        fg = lab >= 1
        garment = lab >= 2
        v["coverage"] = float(garment.mean())
        v["hash"] = hashlib.sha1(rgb.tobytes()).hexdigest()[:20]
        fg_rgb = rgb[fg]
        v["clipped"] = float((fg_rgb.max(axis=1) >= 255).mean()) if len(fg_rgb) else 0.0
        v["dark"] = float((fg_rgb.max(axis=1) <= 5).mean()) if len(fg_rgb) else 0.0
        v["mean_rgb"] = rgb.reshape(-1, 3).mean(axis=0).round(2).tolist()
        if v["coverage"] < th.min_garment_coverage:
            _flag(out, "garment_visible", "error", f"view {name}: garment covers {v['coverage'] * 100:.2f}% "
                  f"of the image (min {th.min_garment_coverage * 100:g}%)")
        if v["clipped"] > th.clipped_fraction:
            _flag(out, "exposure", "warning", f"view {name}: {v['clipped'] * 100:.1f}% of the dressed "
                  "body is clipped white")
        if v["dark"] > th.dark_fraction:
            _flag(out, "exposure", "warning", f"view {name}: {v['dark'] * 100:.1f}% of the dressed body "
                  "is black")
        bg_depth_ok = bool(np.all(~np.isfinite(depth[~fg]))) and bool(np.all(np.isfinite(depth[fg])))
        if not bg_depth_ok:
            _flag(out, "files", "warning", f"view {name}: depth is not finite exactly on the foreground")
        across, inside, n_acc = seam_leak(rgb, lab)
        if n_acc >= 20 and math.isfinite(inside):
            v["seam_leak"] = (across + 1.0) / (inside + 1.0)
            leak.append(v["seam_leak"])
        boundary = label_boundaries(lab)
        if a is not None and "curve_pixels" in a and vi < a["curve_pixels"].shape[0]:
            # Darts (self-stitches) join two edges of one panel: the index map has the same label
            # on both sides, so there is no boundary to land on; they are left out.
            dart = (a["curve_stitch"] >= 0) & (a["adjacency"].sum(axis=0) == 1)
            d = curve_boundary_distance(lab, a["curve_pixels"][vi], a["curve_visible"][vi] & ~dart[:, None],
                                        a["adjacency"])
            if len(d):
                curve_d.append(d)
                v["curve_boundary_px"] = float(d.mean())
        if a is not None:
            from gcdts.geometry.camera import project_points
            pts = a["patch_points"].reshape(-1, 3).astype(np.float64)
            pid = np.repeat(np.arange(a["patch_points"].shape[0]), a["patch_points"].shape[1])
            uv, z = project_points(pts, np.asarray(cam["K"]), np.asarray(cam["R"]), np.asarray(cam["t"]))
            iu, iv = np.rint(uv[:, 0]), np.rint(uv[:, 1])
            ok = np.isfinite(iu) & (iu >= 0) & (iu < W) & (iv >= 0) & (iv < H) & (z > 0)
            iu, iv = iu[ok].astype(int), iv[ok].astype(int)
            # Visible (on the depth map) and away from label boundaries: within a pixel of a
            # boundary the label is a matter of sampling, not of the annotation being right.
            near = boundary[iv, iu].copy()
            for du, dv in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                near |= boundary[np.clip(iv + dv, 0, H - 1), np.clip(iu + du, 0, W - 1)]
            seen = (np.abs(depth[iv, iu] - z[ok]) < th.patch_depth_tol_m) & ~near
            got = lab[iv[seen], iu[seen]] - 2
            agree = got == pid[ok][seen]
            # Touching layers: where another panel's cloth lies within the depth tolerance of a
            # point that is on its own panel's cloth (a collar pressed on a bodice, folds of two
            # panels), both pass the depth test and the pixel shows either: the label says
            # nothing about the annotation there. Such points are counted apart and left out of
            # the agreement; a point off its own panel's cloth (a wrong label) is not.
            layered = np.zeros(len(agree), bool)
            if (~agree).any():
                bad = np.flatnonzero(~agree)
                q = pts[ok][seen][bad]
                tol = th.patch_depth_tol_m
                layered[bad] = near_panel(q, got[bad], tol) & near_panel(q, pid[ok][seen][bad], tol)
            seen_n += int(len(agree))
            layered_n += int(layered.sum())
            agree = agree[~layered]
            patch_ok += int(agree.sum())
            patch_vis += int(len(agree))
            if len(agree):
                v["patch_agreement"] = float(agree.mean())
        out["views"][name] = v
    if curve_d:
        d = np.concatenate(curve_d)
        m["curve_boundary_px"] = float(d.mean())
        m["curve_boundary_px_p95"] = float(np.percentile(d, 95))
        if m["curve_boundary_px"] > th.curve_boundary_px:
            _flag(out, "curve_agreement", "error", f"visible curve points lie {m['curve_boundary_px']:.1f} px "
                  f"from the panel boundaries of the index maps on average (max {th.curve_boundary_px:g})")
    if patch_vis:
        m["patch_agreement"] = patch_ok / patch_vis
        if m["patch_agreement"] < th.patch_agreement:
            _flag(out, "patch_agreement", "error", f"only {m['patch_agreement'] * 100:.1f}% of visible patch "
                  f"points land on their panel's pixels (min {th.patch_agreement * 100:g}%)")
    if seen_n:
        m["layered_patch_fraction"] = layered_n / seen_n
        if m["layered_patch_fraction"] > th.layered_fraction:
            _flag(out, "layered_cloth", "warning", f"{m['layered_patch_fraction'] * 100:.1f}% of "
                  f"visible patch points lie within {th.patch_depth_tol_m * 100:g} cm of another "
                  "panel's cloth (touching or crossing layers; the index maps are ambiguous there)")
    if leak:
        m["seam_leak"] = float(np.median(leak))
        out["values"]["seam_leak"] = leak
        if m["seam_leak"] > th.seam_leak_ratio:
            _flag(out, "seam_leak", "warning", f"colour jumps across seams are {m['seam_leak']:.1f}× those "
                  "inside panels: the texture may show where the seams are")


# ----------------------------------------------------------------------------------- coverage

def _coverage(out, folder: Path, nominal_azimuth: dict | None):
    cov = out["coverage"]
    scene_path = folder / "scene.json"
    if scene_path.is_file():
        scene = json.loads(scene_path.read_text())
        cov["scene"] = _flatten(scene, keep=("materials", "lighting", "body", "garment", "render",
                                             "fabric", "light", "world"))
    cams_path = folder / "cameras.json"
    if cams_path.is_file():
        cams = json.loads(cams_path.read_text())["views"]
        cov["jitter"] = {}
        for c in cams:
            jit = {}
            for k, v in (c.get("jitter") or {}).items():
                if isinstance(v, bool):
                    continue
                if isinstance(v, (int, float)):
                    jit[k] = float(v)
                elif (isinstance(v, list) and len(v) == 3
                      and all(isinstance(x, (int, float)) for x in v)):
                    for axis, x in zip("xyz", v):
                        jit[f"{k}_{axis}"] = float(x)
            if nominal_azimuth and "azimuth_deg" in jit and c["name"] in nominal_azimuth:
                d = jit["azimuth_deg"] - nominal_azimuth[c["name"]]
                jit["azimuth_offset_deg"] = (d + 180.0) % 360.0 - 180.0
            cov["jitter"][c["name"]] = jit


def _flatten(d, keep, prefix="", depth=0):
    """Scalar leaves of the interesting parts of scene.json, as 'a.b.c' → value."""
    out = {}
    for k, v in d.items():
        if depth == 0 and k not in keep:
            continue
        key = f"{prefix}{k}"
        if isinstance(v, dict) and depth < 3:
            out.update(_flatten(v, keep, key + ".", depth + 1))
        elif isinstance(v, (int, float, str, bool)):
            if isinstance(v, str) and ("/" in v or "\\" in v or len(v) > 80):
                continue                   # file paths and long texts are not coverage
            out[key] = v
    return out


# -------------------------------------------------------------------------------------- entry

def _load_pattern(folder: Path, meta: dict):
    from gcdts.errors import GcdtsError
    from gcdts.pattern import load_pattern
    cands = [folder / "specification.json"]
    src = meta.get("source") if isinstance(meta, dict) else None
    if isinstance(src, dict):
        src = src.get("spec") or src.get("folder")
    if isinstance(src, str):
        p = Path(src)
        cands += [p] if p.suffix == ".json" else list(p.glob("*_specification.json"))[:1]
    for c in cands:
        if c.is_file():
            try:
                return load_pattern(c)
            except GcdtsError:
                return None
    return None


def check_sample(folder: str | Path, th: Thresholds, nominal_azimuth: dict | None = None) -> dict:
    """All checks of one complete sample folder → a plain result dict."""
    folder = Path(folder)
    out = {"id": folder.name, "flags": [], "metrics": {}, "topology": {}, "coverage": {},
           "views": {}, "values": {}, "has_views": (folder / "cameras.json").is_file()}
    out["disk_bytes"] = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    a = meta = None
    if (folder / "annotation.npz").is_file():
        try:
            from gcdts.annotate.store import read_annotation
            a, meta = read_annotation(folder)
        except Exception as exc:      # a corrupt annotation is a finding, not a crash
            _flag(out, "files", "error", f"annotation unreadable: {type(exc).__name__}: {exc}")
    else:
        _flag(out, "files", "error", "no annotation.npz")
    if a is not None:
        try:
            _annotation_checks(out, a, meta, _load_pattern(folder, meta), Thresholds() if th is None else th)
        except (KeyError, IndexError, ValueError) as exc:
            _flag(out, "annotation", "error", f"annotation is inconsistent: {type(exc).__name__}: {exc}")
    try:
        _view_checks(out, folder, a, th)
    except (KeyError, IndexError, ValueError, json.JSONDecodeError) as exc:
        _flag(out, "files", "error", f"views unreadable: {type(exc).__name__}: {exc}")
    _coverage(out, folder, nominal_azimuth)
    for v in VIEWS:
        if out["has_views"] and v not in out["views"] and not any(f["check"] == "files" for f in out["flags"]):
            _flag(out, "files", "error", f"view {v} missing")
    return out
