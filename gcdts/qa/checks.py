"""Per-sample QA: annotation geometry, images, annotation ↔ render agreement, seam-cue leakage.

:func:`check_sample` reads one ``samples/<id>/`` folder and returns a plain dict (picklable, so
worker processes can stream results to the aggregator): figures under ``metrics``, flags with
severity, topology and coverage facts, per-view image figures and a few value lists for the
distributions. Nothing here holds more than one sample in memory.

Pixel convention (``docs/format.md``): OpenCV, integer pixel centres; the pixel containing a
projected point is :func:`gcdts.geometry.camera.pixel_index` (floor(u + ½), floor(v + ½)), the
rule annotation's visibility test uses too.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections import Counter
from pathlib import Path

import numpy as np

from gcdts.annotate import invariants as inv
from gcdts.dataset import VIEWS
from gcdts.dataset.store import sample_garment_texture
from gcdts.errors import GcdtsError
from gcdts.geometry.camera import PinholeCamera, pixel_index
from gcdts.io.images import read_depth, read_index, read_rgb
from gcdts.qa.thresholds import Thresholds

CM = 0.01                    # metres per cm (specs are in cm)
# A cloth point counts as touching the body when it lies inside the body or at most this far
# outside (signed distance): there the renderer may show skin (GCD's rand_0AAY3NQH8J has its
# arms through its tight cuffs: 98% of the cuff points seen on body pixels lie inside the skin
# or within 2 mm of it, median 1.1–2.4 mm inside). Cloth resting on the body sits ~4 mm out (the
# drape's contact thickness), so a garment wrongly labelled body in an index map is not excused.
BODY_CONTACT_M = 0.002


def _flag(out, check, severity, message):
    out["flags"].append({"check": check, "severity": severity, "message": message})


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

def _finite_checks(out, a: dict):
    """NaN / inf in the annotation arrays. ``curve_pixels`` is NaN exactly where the point is
    behind the camera (``curve_depth`` ≤ 0, docs/format.md): that is the format, not a defect."""
    behind = None
    if "curve_depth" in a:
        behind = ~(a["curve_depth"] > 0)
    for key, arr in a.items():
        if arr.dtype.kind != "f":
            continue
        if key == "curve_pixels" and behind is not None and arr.shape[:-1] == behind.shape:
            nan = np.isnan(arr).any(axis=-1)
            bad = int(np.sum(nan & ~behind)) + int(np.sum(np.isinf(arr)))
            if bad:
                _flag(out, "finite", "error", f"{bad} values of curve_pixels are NaN or infinite "
                      "for points in front of the camera")
        elif not np.all(np.isfinite(arr)):
            n = int(np.sum(~np.isfinite(arr)))
            _flag(out, "finite", "error", f"{n} NaN or infinite values in {key}")


def _spec_lengths(a: dict, meta: dict, pattern) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per annotation edge, from the spec alone: (exact arc length [E] m, start vertex [E, 2] m,
    end vertex [E, 2] m), in the annotation's edge order (``annotation.json`` edges)."""
    from gcdts.pattern import pattern_edges
    batch, rows = pattern_edges(pattern)
    row_of = {r: i for i, r in enumerate(rows)}
    keys = [(e["panel"], int(e["edge"])) for e in meta["edges"]]
    missing = [k for k in keys if k not in row_of]
    if missing:
        raise KeyError(f"annotation edge {missing[0][0]}[{missing[0][1]}] is not in the spec")
    length = batch.lengths[[row_of[k] for k in keys]] * CM
    start = np.array([pattern.panels[p].vertices[pattern.panels[p].edges[k].start] for p, k in keys]) * CM
    end = np.array([pattern.panels[p].vertices[pattern.panels[p].edges[k].end] for p, k in keys]) * CM
    return length, start.reshape(-1, 2), end.reshape(-1, 2)


def _edge_checks(out, a: dict, meta: dict, pattern, th: Thresholds, keys) -> np.ndarray:
    """The stored 2D edges against the spec: polyline length of ``edge_points`` vs the exact
    edge length, their ends vs the spec's vertices (metres), the ``edge_length`` field vs the
    exact length. Returns the spec lengths [E] (metres)."""
    m = out["metrics"]
    spec_len, v0, v1 = _spec_lengths(a, meta, pattern)
    spec_len = np.maximum(spec_len, 1e-12)
    poly = inv.edge_lengths_2d(a)
    ratio = poly / spec_len
    rel = np.abs(ratio - 1.0)
    pts = a["edge_points"].astype(np.float64)
    end_off = np.maximum(np.linalg.norm(pts[:, 0] - v0, axis=1),
                         np.linalg.norm(pts[:, -1] - v1, axis=1)) / spec_len
    field = np.abs(a["edge_length"].astype(np.float64) / spec_len - 1.0)
    m["edge_length_rel"] = float(rel.max(initial=0.0))
    m["edge_end_rel"] = float(end_off.max(initial=0.0))
    m["edge_length_field_rel"] = float(field.max(initial=0.0))

    def name(e):
        return f"edge {e} ({keys[e][0]}[{keys[e][1]}])"
    if m["edge_length_rel"] > th.edge_length_rel:
        e = int(np.argmax(rel))
        n_bad = int(np.sum(rel > th.edge_length_rel))
        hint = ""
        if np.isclose(np.median(ratio[rel > th.edge_length_rel]), 100.0, rtol=0.02):
            hint = ": the edge points look like centimetres, not metres"
        _flag(out, "edge_length", "error", f"{n_bad} of {len(rel)} edges: the 2D edge points are "
              f"{ratio[e]:.4g}× the spec's length at worst ({name(e)}, max ±{th.edge_length_rel * 100:g}%)"
              + hint)
    if m["edge_end_rel"] > th.edge_end_rel:
        e = int(np.argmax(end_off))
        _flag(out, "edge_length", "error", f"{name(e)}: its 2D points end {end_off[e] * 100:.3g}% of "
              f"its length away from the spec's vertices (max {th.edge_end_rel * 100:g}%)")
    if m["edge_length_field_rel"] > th.edge_length_rel:
        e = int(np.argmax(field))
        _flag(out, "edge_length", "error", f"{name(e)}: edge_length is {a['edge_length'][e]:.4g} m, "
              f"the spec says {spec_len[e]:.4g} m")
    return spec_len


def _annotation_checks(out, a: dict, meta: dict, pattern, th: Thresholds):
    """Every annotation-only check. ``pattern`` is the sample's spec (``None``: the caller has
    flagged it missing; the checks that need it are skipped)."""
    m = out["metrics"]
    _finite_checks(out, a)
    P = a["patch_points"].shape[0]
    C = a["curve_points"].shape[0]
    E = a["edge_points"].shape[0]
    off = a["panel_loop_offsets"]
    kinds = Counter(e.get("kind", "?") for e in meta.get("edges", []))
    out["topology"] = {"panels": int(P), "curves": int(C), "edges": int(E),
                       "stitches": int(np.sum(a["curve_stitch"] >= 0)),
                       "edges_per_panel": np.diff(off).tolist(), "curvature": dict(kinds),
                       "family": garment_family([p["name"] for p in meta.get("panels", [])])}
    counts_ok = True
    if pattern is not None:
        n_st = len(pattern.stitches)
        exp_c = n_st + (pattern.n_edges - 2 * n_st)
        if (P, C, E) != (len(pattern.panels), exp_c, pattern.n_edges):
            counts_ok = False
            _flag(out, "counts", "error", f"counts (patches {P}, curves {C}, edges {E}) differ from the "
                  f"spec ({len(pattern.panels)}, {exp_c} = stitches + free edges, {pattern.n_edges})")
    shapes = {"patch_points": (P, None, 3), "patch_uv": (P, None, 2), "curve_points": (C, None, 3),
              "edge_points": (E, None, 2), "adjacency": (P, C), "curve_edges": (C, 2),
              "edge_curve": (E,), "edge_reversed": (E,), "edge_length": (E,),
              "panel_loop_offsets": (P + 1,), "panel_scale": (P,)}
    for key, shape in shapes.items():
        got = a[key].shape
        if len(got) != len(shape) or any(s is not None and s != g for s, g in zip(shape, got)):
            counts_ok = False
            _flag(out, "counts", "error", f"{key} has shape {got}, expected {shape}")
    if len(meta.get("edges", [])) != E:
        counts_ok = False
        _flag(out, "counts", "error", f"annotation.json lists {len(meta.get('edges', []))} edges, "
              f"the arrays {E}")
    if P > th.max_patches:
        _flag(out, "budget", "warning", f"{P} patches exceed the model's budget of {th.max_patches}")
    if C > th.max_curves:
        _flag(out, "budget", "warning", f"{C} curves exceed the model's budget of {th.max_curves}")
    if not counts_ok:
        return                      # the geometry checks index these arrays by each other

    m["loop_closure_rel"] = worst_loop = float(inv.loop_gaps_2d(a).max(initial=0.0))
    m["corner_gap_m"] = worst_corner = float(inv.corner_gaps_3d(a).max(initial=0.0))
    if worst_loop > th.loop_closure_rel:
        _flag(out, "loop_closure", "error", f"a panel's 2D edges leave a gap of {worst_loop:.2g} "
              f"of its size (max {th.loop_closure_rel:g})")
    if worst_corner > th.corner_gap_m:
        _flag(out, "corner_gap", "error", f"3D curves meeting at a corner are {worst_corner * 100:.2f} cm "
              f"apart (max {th.corner_gap_m * 100:g} cm)")

    if pattern is not None:
        keys = [(e["panel"], e["edge"]) for e in meta["edges"]]
        spec_len = _edge_checks(out, a, meta, pattern, th, keys)
        # seam ratio: the two stored 2D edges of each stitch keep the spec's length ratio
        _, la, lb, _ = inv.stitch_table(a)
        _, sa, sb, _ = inv.stitch_table(a, spec_len)
        ratio_err = np.abs((la / np.maximum(lb, 1e-12)) / (sa / sb) - 1.0)
        m["seam_ratio_rel"] = float(ratio_err.max(initial=0.0))
        if m["seam_ratio_rel"] > th.seam_ratio_rel:
            _flag(out, "seam_ratio", "error", f"{int(np.sum(ratio_err > th.seam_ratio_rel))} stitches: "
                  f"their 2D edges break the spec's length ratio by up to {m['seam_ratio_rel'] * 100:.2f}% "
                  f"(max {th.seam_ratio_rel * 100:g}%)")

    st = inv.curve_stretch(a)
    stretch = np.concatenate([st["free"], st["seam"]])
    stretch_g = st["gathered"]
    out["values"]["stretch"] = stretch.tolist()
    out["values"]["stretch_gathered"] = stretch_g.tolist()
    allst = np.concatenate([stretch, stretch_g])
    if len(allst):
        m["stretch_min"], m["stretch_max"] = float(allst.min()), float(allst.max())
        bad = int(np.sum((allst < th.stretch_low) | (allst > th.stretch_high)))
        if bad:
            _flag(out, "stretch", "warning", f"{bad} of {len(allst)} curves are stretched outside "
                  f"[{th.stretch_low}, {th.stretch_high}] of their 2D edge (range "
                  f"{allst.min():.2f}–{allst.max():.2f})")
    m["gathered_seams"] = len(stretch_g)


def _staleness(out, folder: Path, meta: dict):
    """Is the annotation the one its inputs give today? Recomputes the inputs digest from the
    recorded parameters and the input files as they are now (a failed re-annotation keeps the
    old files while the inputs changed), and checks the npz against ``npz_sha256``."""
    from gcdts.annotate.build import ANNOTATOR_VERSION, digest_of
    from gcdts.annotate.store import NPZ
    from gcdts.dataset.store import sha256_file
    inputs, digest, params = meta.get("inputs"), meta.get("inputs_digest"), meta.get("params")
    if not isinstance(inputs, dict) or not inputs or not digest or not isinstance(params, dict):
        _flag(out, "stale", "error", "annotation.json records no inputs digest: cannot tell whether "
              "it matches its inputs")
        return
    if meta.get("npz_sha256") != sha256_file(folder / NPZ):
        _flag(out, "stale", "error", "annotation.npz does not match annotation.json's npz_sha256 "
              "(an interrupted or foreign write)")
    if params.get("annotator") != ANNOTATOR_VERSION:
        _flag(out, "stale", "error", f"made by annotator version {params.get('annotator')}, the "
              f"current one is {ANNOTATOR_VERSION}: re-annotate")
    shas, changed, unverifiable = {}, [], []
    for name, rec in inputs.items():
        path = Path(rec.get("file", ""))
        inside = not path.is_absolute()
        path = folder / path if inside else path
        if not path.is_file():
            (changed if inside else unverifiable).append(f"{name} ({rec.get('file')}) is gone")
            continue
        shas[name] = sha256_file(path)
        if shas[name] != rec.get("sha256"):
            changed.append(f"{name} ({rec.get('file')}) changed")
    if (folder / "garment.ply").is_file():           # rendered: these are the inputs today
        from gcdts.annotate.views import has_views, view_files
        want = {"specification", "mesh"} | (set(view_files(folder)) if has_views(folder) else set())
        extra = sorted(want - set(inputs))
        if extra:
            changed.append(f"new inputs since it was made: {', '.join(extra)}")
    if changed:
        _flag(out, "stale", "error", "the annotation is stale: " + "; ".join(changed[:4])
              + (f" (+{len(changed) - 4} more)" if len(changed) > 4 else ""))
    elif unverifiable:
        _flag(out, "stale", "warning", "cannot verify the annotation against its inputs: "
              + "; ".join(unverifiable[:4]))
    elif digest_of(params, shas) != digest:
        _flag(out, "stale", "error", "inputs_digest does not match the recorded parameters and "
              "inputs")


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
    _, _, inside = pixel_index(pixels, W, H)
    ok = visible & inside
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


def seam_cue_ratio(rgb: np.ndarray, lab: np.ndarray) -> float | None:
    """The seam-cue figure of one view: (mean colour jump across panel seams + 1) / (mean jump
    inside panels + 1), 0–255 units; None with fewer than 20 seam pixel pairs in view."""
    across, inside, n_acc = seam_leak(rgb, lab)
    if n_acc >= 20 and math.isfinite(inside):
        return (across + 1.0) / (inside + 1.0)
    return None


def seam_cue_views(folder: str | Path) -> dict[str, float]:
    """{view: seam-cue ratio} of a rendered sample's RGB views and index maps (the figure
    :func:`check_sample` computes, alone: for a paired dataset of the same samples)."""
    folder = Path(folder)
    out = {}
    for v in VIEWS:
        try:
            rgb = read_rgb(folder / "views" / f"{v}.png")
            lab = read_index(folder / "views" / f"{v}_panels.png")
        except GcdtsError:
            continue
        if rgb.shape[:2] != lab.shape:
            continue
        r = seam_cue_ratio(rgb, lab)
        if r is not None:
            out[v] = r
    return out


def _panel_proximity(mesh_path: Path, body_path: Path | None = None):
    """A function ``(points [M, 3], panels [M], radius) → [M] bool``, true where panel
    ``panels[i]`` of a rendered sample's ``garment.ply`` (metres, per-vertex ``panel``) has a
    vertex within ``radius`` of ``points[i]``; panel −1 is the body (``body.ply``): true where
    the point lies inside it or within :data:`BODY_CONTACT_M` of its surface. A mesh is read on
    its first use (most samples never need one); an unreadable mesh gives all false."""
    from scipy.spatial import cKDTree

    from gcdts.io import read_ply
    trees: dict = {}

    def tree(p: int):
        if p == -1:
            if "body" not in trees:
                from gcdts.drape.metrics import BodySDF
                try:
                    body = read_ply(body_path)
                    trees["body"] = BodySDF(body.vertices, body.faces)
                except (OSError, GcdtsError, TypeError, ValueError):
                    trees["body"] = None
            return trees["body"]
        if "mesh" not in trees:
            try:
                mesh = read_ply(mesh_path)
                trees["mesh"] = (np.asarray(mesh.vertices, np.float64),
                                 np.asarray(mesh.vertex_data["panel"]).astype(np.int64))
            except (OSError, GcdtsError, ValueError, KeyError):
                trees["mesh"] = None
        if trees["mesh"] is None or p < 0:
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
                hit[m] = (t(points[m]) <= BODY_CONTACT_M) if p == -1 else (t.query(points[m])[0] <= radius)
        return hit
    return near


def read_json_file(path: Path) -> dict:
    """A sample's JSON file (cameras.json, scene.json) as a dict; :class:`GcdtsError` naming
    the file when it is torn or not an object."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise GcdtsError(f"unreadable {Path(path).name} ({type(exc).__name__}: {exc})",
                         file=path) from None
    if not isinstance(data, dict):
        raise GcdtsError(f"{Path(path).name} is not a JSON object", file=path)
    return data


def read_cameras(folder: Path) -> list[dict]:
    """The ``views`` list of ``folder/cameras.json`` (GcdtsError naming the file if torn)."""
    path = Path(folder) / "cameras.json"
    views = read_json_file(path).get("views")
    if not isinstance(views, list):
        raise GcdtsError("cameras.json has no 'views' list", file=path)
    return views


def _view_checks(out, folder: Path, a: dict | None, th: Thresholds) -> set[str]:
    """Image, depth and annotation ↔ render checks of every view; returns the names of the
    views examined (read, whatever they were flagged for)."""
    cams_path = folder / "cameras.json"
    examined: set[str] = set()
    if not cams_path.is_file():
        return examined
    cams = read_cameras(folder)
    m = out["metrics"]
    curve_d, patch_ok, patch_vis, leak = [], 0, 0, []
    layered_n, seen_n = 0, 0
    near_panel = _panel_proximity(folder / "garment.ply", folder / "body.ply")
    for vi, cam in enumerate(cams):
        name = cam["name"]
        v = {}
        try:
            rgb = read_rgb(folder / "views" / f"{name}.png")
            lab = read_index(folder / "views" / f"{name}_panels.png")
            depth = read_depth(folder / "views" / f"{name}_depth.exr")
        except GcdtsError as exc:
            _flag(out, "files", "error", f"view {name}: {exc}")
            continue
        examined.add(name)
        H, W = lab.shape
        if rgb.shape[:2] != (H, W) or depth.shape != (H, W) or (W, H) != (cam["width"], cam["height"]):
            _flag(out, "files", "error", f"view {name}: image {rgb.shape[1]}×{rgb.shape[0]}, index map "
                  f"{W}×{H}, depth {depth.shape[1]}×{depth.shape[0]}, camera {cam['width']}×{cam['height']}")
            continue
        nan = np.isnan(depth)
        if nan.any():
            # +inf is background; NaN is no value at all: the view is corrupt
            _flag(out, "depth", "error", f"view {name}: {int(nan.sum())} NaN depth pixels (corrupt view)")
            continue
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
        bg_depth_ok = bool(np.all(np.isinf(depth[~fg]))) and bool(np.all(np.isfinite(depth[fg])))
        if not bg_depth_ok:
            _flag(out, "depth", "warning", f"view {name}: depth is not finite exactly on the foreground "
                  f"({int(np.sum(np.isfinite(depth[~fg])))} background pixels with a depth, "
                  f"{int(np.sum(~np.isfinite(depth[fg])))} foreground pixels without)")
        ratio = seam_cue_ratio(rgb, lab)
        if ratio is not None:
            v["seam_leak"] = ratio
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
            pts = a["patch_points"].reshape(-1, 3).astype(np.float64)
            pid = np.repeat(np.arange(a["patch_points"].shape[0]), a["patch_points"].shape[1])
            uv, z = PinholeCamera.from_dict(cam).project(pts)
            iu, iv, ok = pixel_index(uv, W, H)
            ok &= z > 0
            iu, iv = iu[ok], iv[ok]
            # Visible (on the depth map) and away from label boundaries: within a pixel of a
            # boundary the label is a matter of sampling, not of the annotation being right.
            near = boundary[iv, iu].copy()
            for du, dv in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                near |= boundary[np.clip(iv + dv, 0, H - 1), np.clip(iu + du, 0, W - 1)]
            seen = (np.abs(depth[iv, iu] - z[ok]) < th.patch_depth_tol_m) & ~near
            got = lab[iv[seen], iu[seen]] - 2
            agree = got == pid[ok][seen]
            # Touching layers: where another panel's cloth, or the body, lies within the depth
            # tolerance of a point that is on its own panel's cloth (a collar pressed on a
            # bodice, folds of two panels, an arm through a tight cuff), both pass the depth
            # test and the pixel shows either: the label says nothing about the annotation
            # there. Such points are counted apart and left out of the agreement; a point off
            # its own panel's cloth (a wrong label) is not.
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
                  "panel's cloth or the body, which the pixel shows (touching or crossing layers; "
                  "the index maps are ambiguous there)")
    if leak:
        m["seam_leak"] = float(np.median(leak))
        out["values"]["seam_leak"] = leak
        if m["seam_leak"] > th.seam_leak_ratio:
            why = (" (expected: rendered with GCD's garment texture, one flat colour per panel)"
                   if out["garment_texture"] == "gcd" else
                   ": the texture may show where the seams are")
            _flag(out, "seam_leak", "warning", f"colour jumps across seams are {m['seam_leak']:.1f}× those "
                  f"inside panels{why}")
    return examined


# ----------------------------------------------------------------------------------- coverage

def _coverage(out, folder: Path, nominal_azimuth: dict | None):
    cov = out["coverage"]
    scene_path = folder / "scene.json"
    if scene_path.is_file():
        scene = read_json_file(scene_path)
        cov["scene"] = _flatten(scene, keep=("materials", "lighting", "body", "garment", "render",
                                             "fabric", "light", "world"))
    cams_path = folder / "cameras.json"
    if cams_path.is_file():
        cams = read_cameras(folder)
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

def _load_pattern(out, folder: Path, meta: dict):
    """The sample's spec: ``specification.json``, else the one at the annotation's source
    folder. None, with a ``spec`` error, when there is none or it does not load: the edge
    checks need the spec's exact lengths, and a missing spec is never a pass."""
    from gcdts.pattern import load_pattern
    cands = [folder / "specification.json"]
    src = meta.get("source") if isinstance(meta, dict) else None
    if isinstance(src, dict):
        src = src.get("spec") or src.get("folder")
    if isinstance(src, str) and Path(src).is_absolute() and Path(src).resolve() != folder.resolve():
        p = Path(src)
        cands += [p] if p.suffix == ".json" else sorted(p.glob("*_specification.json"))[:1]
    for c in cands:
        if c.is_file():
            try:
                return load_pattern(c)
            except GcdtsError as exc:
                _flag(out, "spec", "error", f"the garment's spec does not load: {exc}")
                return None
    _flag(out, "spec", "error", "no specification.json in the sample (nor at the annotation's "
          "source): the 2D edges cannot be checked against the spec")
    return None


def check_sample(folder: str | Path, th: Thresholds | None = None,
                 nominal_azimuth: dict | None = None) -> dict:
    """All checks of one complete sample folder → a plain result dict."""
    folder = Path(folder)
    th = Thresholds() if th is None else th
    out = {"id": folder.name, "flags": [], "metrics": {}, "topology": {}, "coverage": {},
           "views": {}, "values": {}, "has_views": (folder / "cameras.json").is_file(),
           "garment_texture": sample_garment_texture(folder)}
    out["disk_bytes"] = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    a = meta = None
    if (folder / "annotation.npz").is_file():
        try:
            from gcdts.annotate.store import read_annotation
            a, meta = read_annotation(folder)
        except GcdtsError as exc:     # a corrupt annotation is a finding, not a crash
            _flag(out, "files", "error", str(exc))
        except Exception as exc:      # noqa: BLE001 — likewise
            _flag(out, "files", "error", f"annotation unreadable: {type(exc).__name__}: {exc}")
    else:
        _flag(out, "files", "error", "no annotation.npz")
    if a is not None:
        try:
            _staleness(out, folder, meta)
        except (OSError, KeyError, TypeError, AttributeError) as exc:
            _flag(out, "stale", "error", f"cannot check the annotation's inputs: {type(exc).__name__}: {exc}")
        try:
            _annotation_checks(out, a, meta, _load_pattern(out, folder, meta), th)
        except (KeyError, IndexError, ValueError) as exc:
            _flag(out, "annotation", "error", f"annotation is inconsistent: {type(exc).__name__}: {exc}")
    examined: set[str] = set()
    try:
        examined = _view_checks(out, folder, a, th)
    except GcdtsError as exc:
        _flag(out, "files", "error", str(exc))
    except (KeyError, IndexError, ValueError, TypeError, json.JSONDecodeError) as exc:
        _flag(out, "files", "error", f"views unreadable: {type(exc).__name__}: {exc}")
    try:
        _coverage(out, folder, nominal_azimuth)
    except GcdtsError as exc:            # torn scene.json / cameras.json
        if str(exc) not in {f["message"] for f in out["flags"]}:
            _flag(out, "files", "error", str(exc))
    if out["has_views"] and not any(f["check"] == "files" for f in out["flags"]):
        for v in VIEWS:
            if v not in examined:
                _flag(out, "files", "error", f"view {v} missing")
    return out
