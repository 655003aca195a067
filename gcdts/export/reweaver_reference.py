"""The ReWeaver reference code's sample layout: what one exported sample holds and how each of
its arrays is made from ours. The mapping (and every frame change) is documented in
``docs/format.md``, section "Export: ReWeaver reference layout".

One sample ``<name>`` (= our sample id) under the export root::

    <name>/render_output/rgb/<i>_<view>.png   our views/<view>.png, byte for byte, VIEWS order
                                              (tileable garment texture)
    <name>/render_output_ori_texture/rgb/...  the same for a ``gcd`` garment texture render
                                              (the dataset's own or the --paired one's)
    <name>/<name>_2d_panel.json               panel names, per-panel normalised edge points
    <name>/<name>_3d_geo.npz                  patch points, labels, patch–curve matrix, curves
    <name>/.gcdts_export.json                 our marker: inputs digest and output hashes

Only the layout is taken from the reference code (it has no licence); this is our own code.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np

from gcdts.dataset.store import DEFAULT_GARMENT_TEXTURE, VIEWS, scene_garment_texture
from gcdts.errors import GcdtsError

LAYOUT = "reweaver-reference"
EXPORTER_VERSION = 1          # bump whenever the same inputs would give different files

# Render garment texture mode → the folder the reference reader expects that mode's views in.
# A sample's mode is read from its scene.json (``scene["render"]["garment_texture"]``, written by
# ``gcdts render --garment-texture``) and defaults to "tileable" (renders made before the option).
# One dataset holds one mode; ``gcdts export --paired OTHER`` adds the same samples' views from a
# dataset rendered in the other mode (:func:`gcdts.export.batch.check_paired`).
VIEW_FOLDERS = {
    "tileable": "render_output",                  # our tileable fabric textures
    "gcd": "render_output_ori_texture",           # GCD's own garment textures
}
DEFAULT_TEXTURE_MODE = DEFAULT_GARMENT_TEXTURE
RGB_SUBFOLDER = "rgb"
MARKER = ".gcdts_export.json"

PC_LABEL_DTYPE = np.int64     # torch's index / class-label type: usable without a cast
PC_MAT_DTYPE = np.float32     # exact 0/1, directly usable as a float target or in float matmuls


class ExportError(GcdtsError):
    """A sample cannot be exported (incomplete, stale, inconsistent arrays, bad name)."""


def geo_name(name: str) -> str:
    return f"{name}_3d_geo.npz"


def panel_name(name: str) -> str:
    return f"{name}_2d_panel.json"


def view_file_names(views=VIEWS) -> list[str]:
    """``0_front.png, 1_back.png, …``: the index (zero-padded when there are more than ten
    views) makes the names sort in our view order, which the reader takes as its view order."""
    width = len(str(max(len(views) - 1, 0)))
    return [f"{i:0{width}d}_{v}.png" for i, v in enumerate(views)]


def texture_mode(scene: dict) -> str:
    """The garment texture mode a sample's ``scene.json`` records (default: tileable)."""
    mode = scene_garment_texture(scene)
    if mode not in VIEW_FOLDERS:
        raise ExportError(f"unknown garment texture mode {mode!r} in scene.json (known: "
                          f"{', '.join(sorted(VIEW_FOLDERS))})")
    return mode


def view_sets(sample_dir: Path, scene: dict) -> list[tuple[str, str]]:
    """[(our views folder inside the sample, the reference layout's folder)]: a sample holds one
    set of renders (``views/``) in one garment texture mode."""
    return [("views", VIEW_FOLDERS[texture_mode(scene)])]


# ------------------------------------------------------------------------------- conversion

def pc_normalize(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reference code's 3D normalisation of a point set [N, 3]: centroid = the mean of the
    points, scale = their largest distance from it → (centroid float32 [3], scale float32 [])."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    center = p.mean(axis=0).astype(np.float32)
    scale = np.float32(np.linalg.norm(p - center.astype(np.float64), axis=1).max())
    return center, np.asarray(scale, np.float32)


def _normalised(x: np.ndarray, center, scale) -> np.ndarray:
    return ((np.asarray(x, np.float64) - np.asarray(center, np.float64))
            / np.float64(scale)).astype(np.float32)


def _short(a) -> list:
    """Nested lists of the shortest decimals that read back as the same float32 values."""
    a = np.asarray(a, np.float32)
    flat = np.array([float(str(v)) for v in a.ravel()], np.float64)
    return flat.reshape(a.shape).tolist()


def _check(cond: bool, what: str) -> None:
    if not cond:
        raise ExportError(f"annotation.npz: {what}")


def convert(arrays: dict[str, np.ndarray], meta: dict) -> tuple[dict[str, np.ndarray], dict]:
    """Our ``annotation.npz`` arrays + ``annotation.json`` → (the ``_3d_geo.npz`` arrays, the
    ``_2d_panel.json`` object)."""
    need = ("patch_points", "curve_points", "adjacency", "edge_points", "edge_panel",
            "panel_loop", "panel_loop_offsets", "panel_center", "panel_scale")
    missing = [k for k in need if k not in arrays]
    _check(not missing, f"missing {', '.join(missing)}")
    pp, cp, adj = arrays["patch_points"], arrays["curve_points"], arrays["adjacency"]
    ep, loop, off = arrays["edge_points"], arrays["panel_loop"], arrays["panel_loop_offsets"]
    center2, scale2 = arrays["panel_center"], arrays["panel_scale"]
    _check(pp.ndim == 3 and pp.shape[2] == 3 and pp.shape[0] >= 1 and pp.shape[1] >= 1,
           f"patch_points has shape {pp.shape}")
    n_p = pp.shape[0]
    _check(cp.ndim == 3 and cp.shape[2] == 3, f"curve_points has shape {cp.shape}")
    _check(adj.shape == (n_p, cp.shape[0]), f"adjacency {adj.shape} vs {n_p} patches, "
                                           f"{cp.shape[0]} curves")
    _check(ep.ndim == 3 and ep.shape[2] == 2, f"edge_points has shape {ep.shape}")
    _check(off.shape == (n_p + 1,) and off[0] == 0 and off[-1] == len(loop)
           and np.all(np.diff(off) >= 1), "panel_loop_offsets do not split panel_loop into "
                                           "one loop per panel")
    _check(loop.shape == (ep.shape[0],) and np.array_equal(np.sort(loop), np.arange(len(ep))),
           "panel_loop is not a permutation of the edges")
    _check(center2.shape == (n_p, 2) and scale2.shape == (n_p,) and np.all(scale2 > 0),
           "panel_center / panel_scale")
    panels = meta.get("panels") or []
    _check(len(panels) == n_p, f"annotation.json names {len(panels)} panels, the npz has {n_p}")
    for x in (pp, cp, ep, center2, scale2):
        _check(bool(np.isfinite(x).all()), "non-finite points")

    pc = pp.reshape(-1, 3)
    pc_mean, pc_scale = pc_normalize(pc)
    _check(float(pc_scale) > 0, "all patch points coincide")
    geo = {
        "pc_sampled": _normalised(pc, pc_mean, pc_scale),
        "pc_labels": np.repeat(np.arange(n_p, dtype=PC_LABEL_DTYPE), pp.shape[1]),
        "PC_mat": adj.astype(PC_MAT_DTYPE),
        "curves_sampled": _normalised(cp, pc_mean, pc_scale),
        "pc_mean": pc_mean,
        "pc_scale": pc_scale,
    }
    out_panels = {}
    for k in range(n_p):
        ids = loop[off[k]:off[k + 1]]
        _check(bool(np.all(arrays["edge_panel"][ids] == k)), f"panel {k}'s loop holds edges of "
                                                             "other panels")
        norm = _normalised(ep[ids], center2[k], scale2[k])
        out_panels[str(k)] = {"edge_points": _short(norm), "mean": _short(center2[k]),
                              "scale": _short(scale2[k])}
    panel_json = {"panel_order": [p["name"] for p in panels], "panels": out_panels}
    return geo, panel_json


def geo_bytes(geo: dict[str, np.ndarray]) -> bytes:
    """The ``_3d_geo.npz`` file: byte-deterministic (uncompressed, fixed member dates, keys in
    order), no pickle; 0-d arrays (``pc_scale``) stay 0-d."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for key, arr in geo.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.array(arr, order="C"), allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            info.create_system = 3
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def panel_bytes(panel_json: dict) -> bytes:
    return (json.dumps(panel_json, allow_nan=False, separators=(",", ":")) + "\n").encode()


# ----------------------------------------------------------------------------------- reading

def read_sample(root: str | Path, name: str, view_folder: str = VIEW_FOLDERS[DEFAULT_TEXTURE_MODE]):
    """Read one exported sample back (for checks): (geo arrays, panel json, sorted image paths)."""
    folder = Path(root) / name
    with np.load(folder / geo_name(name), allow_pickle=False) as z:
        geo = {k: z[k] for k in z.files}
    panels = json.loads((folder / panel_name(name)).read_text())
    images = sorted((folder / view_folder / RGB_SUBFOLDER).glob("*.png"))
    return geo, panels, images


__all__ = ["DEFAULT_TEXTURE_MODE", "EXPORTER_VERSION", "LAYOUT", "MARKER", "VIEW_FOLDERS",
           "ExportError", "convert", "geo_name", "panel_name", "pc_normalize", "read_sample",
           "texture_mode", "view_file_names", "view_sets"]
