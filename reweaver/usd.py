"""A reconstructed ``Garment`` as a USD stage (usd-core), for viewing next to its pattern.

World frame in metres, y up (``metersPerUnit`` 1, ``upAxis`` Y): unit-ball points are mapped back
with ``X = x · scale + center``. Prims under ``/Garment``:

- ``Curves``: one ``BasisCurves`` (linear), one curve per 3D curve, its ``n`` points in order;
- ``Patches/patch_<k>``: one ``Points`` per patch (its sampled surface points);
- ``Mesh`` (optional): a draped triangle mesh, vertices [V, 3] metres and faces [F, 3].
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from reweaver.errors import ReweaverError
from reweaver.structures import Garment


def write_usd(path: str | os.PathLike, garment: Garment, center, scale: float, mesh=None,
              width: float = 0.004) -> Path:
    """Write ``garment`` (unit-ball frame; ``center`` (3,) m, ``scale`` m) to ``path`` (.usda or
    .usd/.usdc), atomically. ``mesh``: optional ``(vertices [V, 3] m, faces [F, 3] int)``;
    ``width``: curve and point display width (m)."""
    try:
        from pxr import Usd, UsdGeom, Vt
    except ImportError as exc:                       # pragma: no cover - usd-core is a dependency
        raise ReweaverError("writing USD needs usd-core (pip install usd-core)") from exc
    path = Path(path)
    center = np.asarray(center, float).reshape(3)
    world = lambda x: np.asarray(x, float) * scale + center            # noqa: E731
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, "/Garment")
    stage.SetDefaultPrim(root.GetPrim())
    curves = world(garment.curve_points)                               # [C, n, 3]
    if len(curves):
        bc = UsdGeom.BasisCurves.Define(stage, "/Garment/Curves")
        bc.CreateTypeAttr(UsdGeom.Tokens.linear)
        bc.CreateCurveVertexCountsAttr(Vt.IntArray([int(curves.shape[1])] * len(curves)))
        bc.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(curves.reshape(-1, 3).astype(np.float32)))
        bc.CreateWidthsAttr(Vt.FloatArray([width]))
        bc.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    UsdGeom.Scope.Define(stage, "/Garment/Patches")
    for k, pts in enumerate(world(garment.patch_points)):
        pp = UsdGeom.Points.Define(stage, f"/Garment/Patches/patch_{k}")
        pp.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
        pp.CreateWidthsAttr(Vt.FloatArray([width]))
        pp.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    if mesh is not None:
        v, f = np.asarray(mesh[0], np.float32), np.asarray(mesh[1], np.int32)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or \
                (f.size and (f.min() < 0 or f.max() >= len(v))):
            raise ReweaverError(f"mesh must be vertices [V, 3] and triangle faces [F, 3] indexing "
                                f"them, got {v.shape} and {f.shape}", file=path)
        m = UsdGeom.Mesh.Define(stage, "/Garment/Mesh")
        m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(v))
        m.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(f)))
        m.CreateFaceVertexIndicesAttr(Vt.IntArray(f.reshape(-1).tolist()))
        m.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        if not stage.GetRootLayer().Export(str(tmp)):
            raise ReweaverError("USD export failed", file=path)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
