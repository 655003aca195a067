"""Annotation invariants on the 5 real GCD samples (../shared/data via ``gcd_sample_dirs``)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path as PolyPath

from gcdts.annotate import AnnotationParams, annotate, build_topology, read_gcd_folder
from gcdts.annotate import invariants as inv
from gcdts.annotate.curves import polyline_length
from gcdts.annotate.store import npz_bytes
from gcdts.geometry import point_triangle_distance
from gcdts.pattern import panel_outline, pattern_edges, project_to_polyline, to_world

N_CHECK = 48      # patch points per panel checked by brute force (exact distances are O(points·faces))


@pytest.fixture(scope="module")
def annotated(gcd_sample_dirs):
    out = []
    for d in gcd_sample_dirs:
        g = read_gcd_folder(d)
        out.append((g, annotate(g, AnnotationParams(seed=11))))
    return out


def test_shapes_and_counts_match_the_spec(annotated):
    for g, ann in annotated:
        a, meta = ann.arrays, ann.meta
        p = g.pattern
        n_p, n_e, n_s = len(p.panel_order), p.n_edges, len(p.stitches)
        stitched = {(s.panel, s.edge) for st in p.stitches for s in st.sides}
        n_c = n_s + (n_e - len(stitched))
        assert a["patch_points"].shape == (n_p, 400, 3) and a["patch_uv"].shape == (n_p, 400, 2)
        assert a["curve_points"].shape == (n_c, 50, 3)
        assert a["edge_points"].shape == (n_e, 50, 2)
        assert a["adjacency"].shape == (n_p, n_c) and a["adjacency"].dtype == np.uint8
        assert a["panel_loop_offsets"][-1] == n_e
        assert meta["counts"] == {"patches": n_p, "curves": n_c, "edges": n_e, "stitches": n_s,
                                  "patch_points": 400, "curve_points": 50, "edge_points": 50,
                                  "views": 0}
        assert [q["name"] for q in meta["panels"]] == p.panel_order
        for key in ("patch_points", "patch_uv", "curve_points", "edge_points", "panel_center"):
            assert a[key].dtype == np.float32


def test_names_link_back_to_the_spec(annotated):
    for g, ann in annotated:
        a, meta = ann.arrays, ann.meta
        p = g.pattern
        for e, rec in enumerate(meta["edges"]):
            assert p.panel_order[a["edge_panel"][e]] == rec["panel"]
            assert a["edge_index"][e] == rec["edge"] < len(p.panels[rec["panel"]].edges)
            assert rec["curve"] == a["edge_curve"][e]
        for j, rec in enumerate(meta["curves"]):
            if rec["kind"] == "stitch":
                st = p.stitches[rec["stitch"]]
                assert a["curve_stitch"][j] == rec["stitch"] == j
                assert rec["sides"] == [{"panel": st.a.panel, "edge": st.a.edge},
                                        {"panel": st.b.panel, "edge": st.b.edge}]
                assert [a["edge_reversed"][e] for e in rec["edges"]] == [False, not st.right_wrong]
            else:
                assert a["curve_stitch"][j] == -1 and j >= len(p.stitches)
                assert (rec["panel"], rec["edge"]) not in p.edge_stitch()


def test_adjacency(annotated):
    for g, ann in annotated:
        a = ann.arrays
        adj = a["adjacency"]
        # exactly the (panel, curve) pairs that some edge connects
        want = np.zeros_like(adj)
        want[a["edge_panel"], a["edge_curve"]] = 1
        assert np.array_equal(adj, want)
        col = adj.sum(axis=0)
        self_stitch = [j for j, st in enumerate(g.pattern.stitches) if st.a.panel == st.b.panel]
        assert set(np.flatnonzero(col == 1)) == set(range(len(g.pattern.stitches),
                                                          len(col))) | set(self_stitch)
        assert np.all(col[[j for j in range(len(g.pattern.stitches)) if j not in self_stitch]] == 2)


def test_2d_loops_close_and_edges_have_spec_lengths(annotated):
    for g, ann in annotated:
        a = ann.arrays
        assert inv.loop_gaps_2d(a).max() < 1e-3
        batch, rows = pattern_edges(g.pattern)
        row = {r: i for i, r in enumerate(rows)}
        spec = np.array([batch.lengths[row[k]] for k in build_topology(g.pattern).edge_keys]) / 100
        l2 = inv.edge_lengths_2d(a)
        assert np.abs(l2 / spec - 1).max() < 0.005
        # ... and GCD's own mesh boundary along each edge has that length too (chord error only)
        chain = np.array([polyline_length(g.uv2d[g.chains[k]])
                          for k in build_topology(g.pattern).edge_keys])
        assert np.abs(chain / l2 - 1).max() < 0.005
        # stitched edges keep the spec's length ratio (gathers included)
        _, la, lb, _ = inv.stitch_table(a)
        _, sa, sb, _ = inv.stitch_table(a, spec)
        assert np.abs((la / lb) / (sa / sb) - 1).max() < 0.005


def test_3d_curve_ends_meet_at_shared_corners(annotated):
    for g, ann in annotated:
        assert inv.corner_gaps_3d(ann.arrays).max() < 0.005           # 0.5 cm


def test_orientation_follows_the_mesh(annotated):
    for g, ann in annotated:
        a = ann.arrays
        for e, key in enumerate(build_topology(g.pattern).edge_keys):
            chain = g.vertices[g.chains[key]]
            c = a["curve_points"][a["edge_curve"][e]]
            first, last = (c[-1], c[0]) if a["edge_reversed"][e] else (c[0], c[-1])
            assert np.linalg.norm(chain[0] - first) < 1e-6
            assert np.linalg.norm(chain[-1] - last) < 1e-6


def test_3d_curve_lengths_within_fabric_stretch(annotated):
    """GCD's sims stretch and compress the fabric: measured 3D/2D ratios are 0.68–1.51 on
    these samples (stretched cuffs, compressed long skirt seams); see docs/benchmarks.md."""
    lo, hi = inv.STRETCH_RANGE
    pooled = {"free": [], "seam": [], "gathered": []}
    for _, ann in annotated:
        for k, r in inv.curve_stretch(ann.arrays).items():
            pooled[k] += list(r)
    for k, r in pooled.items():
        r = np.asarray(r)
        assert len(r) > 10, k
        assert np.all((r > lo) & (r < hi)), (k, r.min(), r.max())
        assert 0.95 < np.median(r) < 1.12, (k, np.median(r))
    assert len(pooled["gathered"]) > 20


def test_patch_points_lie_on_the_draped_surface_of_their_panel(annotated):
    for g, ann in annotated:
        a = ann.arrays
        face_panel = g.vertex_panel[g.faces[:, 0]]
        for k in range(len(g.pattern.panel_order)):
            tri = g.vertices[g.faces[face_panel == k]] * 100.0             # cm
            d, _ = point_triangle_distance(a["patch_points"][k, :N_CHECK] * 100.0, tri)
            assert d.max() < 1e-4, (g.name, k, d.max())


def test_patch_uv_inside_panel_and_maps_onto_the_box_mesh(annotated):
    n_far = 0
    for g, ann in annotated:
        a = ann.arrays
        face_panel = g.vertex_panel[g.faces[:, 0]]
        for k, name in enumerate(g.pattern.panel_order):
            panel = g.pattern.panels[name]
            uv = a["patch_uv"][k].astype(np.float64) * 100.0
            outline = panel_outline(panel, 60)
            closed = np.vstack([outline, outline[:1]])
            inside = PolyPath(closed).contains_points(uv)
            d, _ = project_to_polyline(uv, closed)
            # outside only by the mesh's chords across concave curves (≪ 0.05 cm)
            assert np.all(inside | (d < 0.05)), (g.name, name, d[~inside].max())
            # Away from the seams (whose vertices sit at the mean of both panels in the box
            # mesh) the box mesh is the panel placed flat: R·[u, v, 0] + t lies on it.
            far = np.flatnonzero(d > 3.0)[:N_CHECK]
            if len(far):
                box = g.box_vertices[g.faces[face_panel == k]] * 100.0
                db, _ = point_triangle_distance(to_world(panel, uv[far]), box)
                assert db.max() < 1e-3, (g.name, name, db.max())
                n_far += len(far)
    assert n_far > 500


def test_patch_points_are_area_uniform(annotated):
    """Chi-square over 8 equal-area bins per panel (cumulative draped area in face order)."""
    from scipy.stats import chisquare

    from gcdts.geometry import triangle_areas
    counts = []
    for g, ann in annotated:
        a = ann.arrays
        areas = triangle_areas(g.vertices[g.faces])
        face_panel = g.vertex_panel[g.faces[:, 0]]
        for k in range(len(g.pattern.panel_order)):
            own = np.flatnonzero(face_panel == k)
            cum = np.cumsum(areas[own]) / areas[own].sum()
            pos = np.searchsorted(own, a["patch_face"][k])
            assert np.all(own[pos] == a["patch_face"][k])
            # the point's position in the area order: cumulative area before its face + its share
            at = cum[pos] - areas[own][pos] / areas[own].sum() * 0.5
            counts.append(np.histogram(at, bins=8, range=(0, 1))[0])
    counts = np.concatenate(counts)
    assert chisquare(counts).pvalue > 1e-3


def test_normalisations(annotated):
    for _, ann in annotated:
        a = ann.arrays
        off = a["panel_loop_offsets"]
        for k in range(len(off) - 1):
            pts = a["edge_points"][off[k]:off[k + 1]].reshape(-1, 2).astype(np.float64)
            assert np.allclose(pts.mean(axis=0), a["panel_center"][k], atol=1e-6)
            norm = (pts - a["panel_center"][k]) / a["panel_scale"][k]
            assert abs(np.abs(norm).max() - 1.0) < 1e-5
            uvn = (a["patch_uv"][k] - a["panel_center"][k]) / a["panel_scale"][k]
            assert np.abs(uvn).max() <= 1.0 + 1e-3
        allp = np.concatenate([a["patch_points"].reshape(-1, 3), a["curve_points"].reshape(-1, 3)])
        r = np.linalg.norm(allp - a["norm_center"], axis=1) / a["norm_scale"][0]
        assert r.max() <= 1.0 + 1e-5 and r.max() > 0.9
        assert a["norm_scale"].shape == (1,) and a["norm_center"].shape == (3,)


def test_same_seed_same_bytes_other_seed_other_patches(gcd_sample_dirs, annotated):
    g, ann = annotated[2]
    again = annotate(read_gcd_folder(gcd_sample_dirs[2]), AnnotationParams(seed=11))
    assert npz_bytes(ann.arrays) == npz_bytes(again.arrays)
    other = annotate(g, AnnotationParams(seed=12)).arrays
    assert not np.allclose(other["patch_points"], ann.arrays["patch_points"])
    for key in ("curve_points", "edge_points", "adjacency", "norm_center"):
        assert np.array_equal(other[key], ann.arrays[key])


def test_a_degenerate_stitch_side_is_a_named_annotation_error(gcd_sample_dirs):
    """Side b of a stitch whose mesh vertices coincide (zero 3D length) while side a is fine:
    an AnnotationError naming the stitch, the curve and both sides, not a JSON ValueError."""
    from gcdts.annotate import AnnotationError
    g = read_gcd_folder(gcd_sample_dirs[1])
    topo = build_topology(g.pattern)
    j = int(np.flatnonzero(topo.curve_stitch >= 0)[0])
    key_b = topo.edge_keys[topo.curve_edges[j, 1]]
    chain = g.chains[key_b]
    g.chains[key_b] = np.array([chain[0], chain[0]])
    with pytest.raises(AnnotationError, match=rf"stitch {topo.curve_stitch[j]} \(curve {j}\): side b") as e:
        annotate(g, AnnotationParams(seed=1))
    assert repr(key_b[0]) in str(e.value) and gcd_sample_dirs[1].name in str(e.value)
