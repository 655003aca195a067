"""One garment → its annotation (arrays + names). The format is documented in docs/format.md."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import numpy as np

from gcdts import __version__
from gcdts.annotate.curves import curve_points, polyline_length
from gcdts.annotate.edges import edge_points, loop_signed_areas, panel_normalisation
from gcdts.annotate.garment import Garment
from gcdts.annotate.patches import sample_patches, surface_normalisation
from gcdts.annotate.topology import build_topology
from gcdts.annotate.views import DEPTH_TOL_M, View, project_curves
from gcdts.dataset.store import FORMAT_VERSION, sha256_file

ANNOTATOR_VERSION = 1        # bump whenever the same inputs would give different output
N_PATCH_POINTS = 400
N_CURVE_POINTS = 50
N_EDGE_POINTS = 50
SEED_PURPOSE = "annotate/patches"


@dataclass
class AnnotationParams:
    seed: int = 0                    # the 63-bit per-sample seed actually used for patches
    n_patch: int = N_PATCH_POINTS
    n_curve: int = N_CURVE_POINTS
    n_edge: int = N_EDGE_POINTS
    depth_tol: float = DEPTH_TOL_M

    def to_dict(self) -> dict:
        return {"annotator": ANNOTATOR_VERSION, "seed": int(self.seed), "n_patch": self.n_patch,
                "n_curve": self.n_curve, "n_edge": self.n_edge, "depth_tol": self.depth_tol}


@dataclass
class Annotation:
    arrays: dict[str, np.ndarray]     # annotation.npz, in writing order
    meta: dict                        # annotation.json


def inputs_digest(files: dict, params: AnnotationParams) -> tuple[str, dict]:
    """sha256 over the annotator version, the parameters and every input file's content."""
    shas = {name: sha256_file(path) for name, path in sorted(files.items())}
    return digest_of(params.to_dict(), shas), shas


def digest_of(params: dict, shas: dict[str, str]) -> str:
    """The inputs digest from ``annotation.json``'s ``params`` (annotator version included) and
    the sha256 of every input by name: what :func:`inputs_digest` records, recomputable by QA
    from the recorded parameters and the files as they are now."""
    blob = json.dumps({"params": params, "files": dict(sorted(shas.items()))}, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()


def annotate(garment: Garment, params: AnnotationParams, views: list[View] | None = None) -> Annotation:
    """Patches, curves, edges, adjacency, normalisations (and projections when ``views``)."""
    pattern = garment.pattern
    topo = build_topology(pattern)
    rng = np.random.Generator(np.random.PCG64(params.seed))
    p_pts, p_uv, p_face, p_bary = sample_patches(garment, rng, params.n_patch)
    c_pts, seam_gap = curve_points(garment, topo, params.n_curve)
    e_pts, e_len, e_kind = edge_points(pattern, topo, params.n_edge)
    center2d, scale2d = panel_normalisation(e_pts, topo.loop_offsets)
    center3d, radius = surface_normalisation(garment)
    f32 = np.float32
    arrays = {
        "patch_points": p_pts.astype(f32),
        "patch_uv": p_uv.astype(f32),
        "patch_face": p_face.astype(np.int32),
        "patch_bary": p_bary.astype(f32),
        "curve_points": c_pts.astype(f32),
        "curve_stitch": topo.curve_stitch,
        "curve_edges": topo.curve_edges,
        "adjacency": topo.adjacency,
        "edge_points": e_pts.astype(f32),
        "edge_panel": topo.edge_panel,
        "edge_index": np.array([k for _, k in topo.edge_keys], np.int32),
        "edge_curve": topo.edge_curve,
        "edge_reversed": topo.edge_reversed,
        "edge_length": e_len.astype(f32),
        "panel_loop": np.arange(len(topo.edge_keys), dtype=np.int32),
        "panel_loop_offsets": topo.loop_offsets,
        "panel_center": center2d.astype(f32),
        "panel_scale": scale2d.astype(f32),
        "panel_area": loop_signed_areas(e_pts, topo.loop_offsets).astype(f32),
        "norm_center": center3d.astype(f32),
        "norm_scale": radius.astype(f32),
    }
    view_names = []
    if views:
        pix, dep, vis = project_curves(c_pts, views, params.depth_tol)
        arrays["curve_pixels"] = pix.astype(f32)
        arrays["curve_depth"] = dep.astype(f32)
        arrays["curve_visible"] = vis
        view_names = [v.name for v in views]
    meta = _names(garment, topo, e_len, e_kind, polyline_length(c_pts), seam_gap, params,
                  view_names)
    return Annotation(arrays, meta)


def _r(x: float) -> float:
    return round(float(x), 7)


def _names(garment, topo, e_len, e_kind, c_len, seam_gap, params, view_names) -> dict:
    pattern = garment.pattern
    names = pattern.panel_order
    edges = []
    for e, (pname, k) in enumerate(topo.edge_keys):
        edge = pattern.panels[pname].edges[k]
        edges.append({"panel": pname, "edge": k, "curve": int(topo.edge_curve[e]),
                      "reversed": bool(topo.edge_reversed[e]), "kind": e_kind[e],
                      "label": edge.label, "length_m": _r(e_len[e])})
    curves = []
    for j, (ea, eb) in enumerate(topo.curve_edges):
        pa, ka = topo.edge_keys[ea]
        if eb >= 0:
            s = int(topo.curve_stitch[j])
            st = pattern.stitches[s]
            pb, kb = topo.edge_keys[eb]
            curves.append({"kind": "stitch", "stitch": s, "edges": [int(ea), int(eb)],
                           "sides": [{"panel": pa, "edge": ka}, {"panel": pb, "edge": kb}],
                           "right_wrong": bool(st.right_wrong), "self_stitch": pa == pb,
                           "length_m": _r(c_len[j]), "seam_gap_m": _r(seam_gap[j])})
        else:
            curves.append({"kind": "boundary", "panel": pa, "edge": ka, "edges": [int(ea)],
                           "label": pattern.panels[pa].edges[ka].label,
                           "length_m": _r(c_len[j])})
    panels = [{"name": n, "label": pattern.panels[n].label,
               "edges": [int(topo.loop_offsets[k]), int(topo.loop_offsets[k + 1])]}
              for k, n in enumerate(names)]
    return {
        "format_version": FORMAT_VERSION,
        "generator": f"gcdts {__version__}",
        "annotator": ANNOTATOR_VERSION,
        "sample": garment.name,
        "units": "metres",
        "params": params.to_dict(),
        "counts": {"patches": len(names), "curves": topo.n_curves, "edges": len(topo.edge_keys),
                   "stitches": len(pattern.stitches), "patch_points": params.n_patch,
                   "curve_points": params.n_curve, "edge_points": params.n_edge,
                   "views": len(view_names)},
        "panels": panels,
        "curves": curves,
        "edges": edges,
        "views": view_names,
        "source": garment.source,
    }
