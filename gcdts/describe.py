"""Plain-data summaries of patterns and GCD sample folders (``gcdts inspect``)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from gcdts.pattern import Pattern, load_pattern, pattern_edges
from gcdts.pattern.curves import panel_areas


def describe_pattern(pattern: Pattern) -> dict:
    batch, rows = pattern_edges(pattern)
    areas = panel_areas(batch, rows)
    lengths = dict(zip(rows, batch.lengths.tolist()))
    stitched = pattern.edge_stitch()
    panels = []
    for name in pattern.panel_order:
        p = pattern.panels[name]
        kinds = Counter(e.kind for e in p.edges)
        panels.append({
            "name": name, "label": p.label, "edges": len(p.edges),
            "curvature": dict(sorted(kinds.items())),
            "free_edges": sum((name, k) not in stitched for k in range(len(p.edges))),
            "area_cm2": round(abs(areas[name]), 3),
            "winding": "ccw" if areas[name] > 0 else "cw",
            "perimeter_cm": round(sum(lengths[(name, k)] for k in range(len(p.edges))), 3),
            "translation": [round(float(x), 3) for x in p.translation],
            "rotation": [round(float(x), 3) for x in p.rotation],
        })
    kinds = Counter(e.kind for p in pattern.panels.values() for e in p.edges)
    n_free = pattern.n_edges - 2 * len(pattern.stitches)
    ratio = []
    for s in pattern.stitches:
        la, lb = lengths[(s.a.panel, s.a.edge)], lengths[(s.b.panel, s.b.edge)]
        ratio.append(max(la, lb) / max(min(la, lb), 1e-9))
    return {
        "name": pattern.name, "source": pattern.source,
        "panels": len(pattern.panels), "edges": pattern.n_edges,
        "stitches": len(pattern.stitches),
        "right_wrong_stitches": sum(s.right_wrong for s in pattern.stitches),
        "self_stitches": sum(s.a.panel == s.b.panel for s in pattern.stitches),
        "gathered_stitches": int(sum(r > 1.02 for r in ratio)),
        "curves": len(pattern.stitches) + n_free,
        "free_edges": n_free,
        "curvature": {k: kinds.get(k, 0) for k in ("straight", "quadratic", "cubic", "circle")},
        "panel_order_in_file": pattern.panel_order_given,
        "warnings": list(pattern.warnings),
        "panel_list": panels,
    }


def describe_path(path: str | Path) -> dict:
    """A spec file or a sample folder → summary dict (sample folders add meshes and body)."""
    path = Path(path)
    if path.is_file():
        return {"kind": "spec", **describe_pattern(load_pattern(path))}
    from gcdts.gcd import check_body, find_body_mesh, read_body, read_sample, spec_path_of
    from gcdts.gcd.sample import SampleError
    spec = spec_path_of(path)
    box = next(iter(path.glob("*_boxmesh.ply")), None)
    if box is None:
        out = {"kind": "spec folder", **describe_pattern(load_pattern(spec))}
        meas = next(iter(path.glob("*_body_measurements.yaml")), None)
        if meas is not None:
            from gcdts.gcd import read_measurements
            m = read_measurements(meas)
            out["body"] = {"measurements": len(m), "height_cm": m.get("height"),
                           "body_sample": m.get("body_sample", "mean_all")}
        return out
    sample = read_sample(path)
    if sample.sim_path is not None:
        _ = sample.sim_vertices          # "draped: yes" only for a sim mesh that reads and fits
    out = {"kind": "gcd sample", **describe_pattern(sample.pattern)}
    out["mesh"] = {
        "ply_vertices": int(len(sample.box_vertices)),
        "vertices": int(sample.orig_id[-1] + 1),
        "stitch_vertices": int(sample.n_stitch_vertices),
        "faces": int(len(sample.faces)),
        "draped": sample.sim_path is not None,
        "uv_scale_cm": [round(float(x), 5) for x in sample.uv_scale],
        "uv_residual_cm": float(sample.uv_residual),
        "vertices_per_panel": {name: int(np.sum(sample.vertex_panel == i))
                               for i, name in enumerate(sample.panel_names)},
    }
    body = {"measurements": len(sample.measurements), "height_cm": sample.measurements.get("height")}
    try:
        bpath, note = find_body_mesh(sample.folder, sample.measurements)
    except SampleError as exc:
        bpath, note = None, str(exc)
    body["note"] = note
    if bpath is not None:
        b = read_body(bpath)
        check_body(b, sample.measurements)
        body.update({"mesh": str(bpath), "vertices": int(len(b.vertices)), "faces": int(len(b.faces)),
                     "has_uv": b.uv is not None, "y_shift_cm": round(b.y_shift_cm, 4),
                     "height_mesh_cm": round(float(np.ptp(b.vertices[:, 1])), 3)})
    out["body"] = body
    return out


def format_summary(d: dict) -> str:
    lines = [f"{d['name']}  ({d['kind']}: {d['source']})",
             f"  panels {d['panels']}, edges {d['edges']}, stitches {d['stitches']} "
             f"({d['right_wrong_stitches']} right_wrong, {d['self_stitches']} self, "
             f"{d['gathered_stitches']} gathered >2%), curves {d['curves']} "
             f"(= stitches + {d['free_edges']} free edges)",
             "  curvature: " + ", ".join(f"{k} {v}" for k, v in d["curvature"].items())]
    if not d["panel_order_in_file"]:
        lines.append("  panel_order: not in file (GarmentCode's default order used)")
    lines.append("  panel                         edges free  area cm²  winding  curvature")
    for p in d["panel_list"]:
        kinds = " ".join(f"{k}:{v}" for k, v in p["curvature"].items())
        label = f" [{p['label']}]" if p["label"] else ""
        lines.append(f"  {(p['name'] + label)[:30]:30s} {p['edges']:5d} {p['free_edges']:4d} "
                     f"{p['area_cm2']:9.1f}  {p['winding']:7s}  {kinds}")
    if "mesh" in d:
        m = d["mesh"]
        lines.append(f"  mesh: {m['vertices']} vertices ({m['ply_vertices']} in PLY with UV copies, "
                     f"{m['stitch_vertices']} on seams), {m['faces']} faces, "
                     f"draped: {'yes' if m['draped'] else 'no'}, 2D residual {m['uv_residual_cm']:.2g} cm")
    if "body" in d:
        b = d["body"]
        text = f"  body: {b.get('note') or b.get('body_sample', '')}, {b['measurements']} measurements"
        if b.get("height_cm"):
            text += f", height {b['height_cm']:.1f} cm"
        if "vertices" in b:
            text += (f"; mesh {b['vertices']} vertices, UVs {'yes' if b['has_uv'] else 'no'}, "
                     f"y-shift {b['y_shift_cm']} cm")
        lines.append(text)
    for w in d["warnings"]:
        lines.append(f"  warning: {w}")
    return "\n".join(lines)
