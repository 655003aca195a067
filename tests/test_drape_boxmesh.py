"""Box-mesh builder and GCD-format writer: our meshes follow GCD's conventions and read back
through gcdts.gcd exactly (real GCD specs from ../shared/data and the built-in examples)."""

from __future__ import annotations

import numpy as np
import pytest

from gcdts.drape.boxmesh import build_box_mesh
from gcdts.drape.triangulate import triangulate_panel
from gcdts.drape.writer import write_gcd_sample
from gcdts.gcd import read_sample
from gcdts.gcd.check import check_sample
from gcdts.pattern import load_pattern, outward_normal, pattern_edges, to_world
from gcdts.pattern.curves import panel_areas

from conftest import EXAMPLES


def _signed_area(poly):
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@pytest.mark.parametrize("shape", ["L", "star"])
def test_triangulation_recovers_concave_outlines(shape):
    if shape == "L":
        corners = np.array([[0, 0], [30, 0], [30, 10], [10, 10], [10, 40], [0, 40]], float)
    elif shape == "star":
        ang = np.linspace(0, 2 * np.pi, 11)[:-1]
        r = np.where(np.arange(10) % 2 == 0, 20.0, 6.0)
        corners = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    # ~1 cm boundary sampling of the polygon
    pts = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0)):
        n = max(1, int(round(np.linalg.norm(b - a))))
        pts.append(a + (b - a) * np.linspace(0, 1, n + 1)[:-1, None])
    boundary = np.concatenate(pts)
    pm = triangulate_panel(boundary, 1.0)
    assert pm.missing.size == 0
    p = pm.points[pm.triangles]
    area = 0.5 * ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                  - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    assert np.all(np.sign(area) == np.sign(_signed_area(boundary)))   # wound like the loop
    assert abs(abs(area.sum()) - abs(_signed_area(boundary))) < 1e-6 * abs(area.sum())
    assert np.array_equal(pm.points[:len(boundary)], boundary)      # boundary first, in order


def _check_conventions(box, pattern):
    """GCD_FORMAT §2.1-2.4 on a box mesh we built."""
    # stitch vertices first, in order of first appearance along each stitch's second side
    seen, order = set(), []
    for st in pattern.stitches:
        for o in box.orig_id[box.edge_vertices[(st.b.panel, st.b.edge)]]:
            if o not in seen:
                seen.add(o)
                order.append(o)
    assert order == list(range(box.n_stitch_vertices))
    # then the non-stitch vertices panel by panel in panel_order
    first = box.first_copy
    panels = box.vertex_panel[first[box.n_stitch_vertices:]]
    assert np.all(np.diff(panels) >= 0)
    # both sides of every stitch carry the same number of vertices, paired by the t-rule
    for st in pattern.stitches:
        a = box.orig_id[box.edge_vertices[(st.a.panel, st.a.edge)]]
        b = box.orig_id[box.edge_vertices[(st.b.panel, st.b.edge)]]
        assert len(a) == len(b)
        assert np.array_equal(a, b if st.right_wrong else b[::-1])
    # copies consecutive; non-stitch vertices exactly at R·[x, y, 0] + t of their panel
    same = np.all(box.vertices[1:] == box.vertices[:-1], axis=1)
    assert np.array_equal(np.concatenate([[0], np.cumsum(~same)]), box.orig_id)
    ns = box.orig_id >= box.n_stitch_vertices
    for p, name in enumerate(box.panel_names):
        m = ns & (box.vertex_panel == p)
        assert np.allclose(to_world(pattern.panels[name], box.uv2d[m]), box.vertices[m], atol=1e-9)
    # faces wound like the panel's outward normal (computed on the flat, unsewn panels)
    batch, rows = pattern_edges(pattern)
    areas = panel_areas(batch, rows)
    for p, name in enumerate(box.panel_names):
        panel = pattern.panels[name]
        f = box.faces[box.vertex_panel[box.faces[:, 0]] == p]
        flat = to_world(panel, box.uv2d)
        n = np.cross(flat[f[:, 1]] - flat[f[:, 0]], flat[f[:, 2]] - flat[f[:, 0]])
        assert np.all(n @ outward_normal(panel, areas[name]) > 0)
    # UVs inside [0, 1]
    assert box.uv.min() >= 0 and box.uv.max() <= 1


def _roundtrip(tmp_path, box, name="x"):
    folder = tmp_path / name
    folder.mkdir()
    write_gcd_sample(folder, name, box, box.vertices, body_id="mean_all")
    back = read_sample(folder)
    check = check_sample(back)
    assert check.issues == [], [i.message for i in check.issues]
    assert np.array_equal(back.orig_id, box.orig_id)
    assert back.n_stitch_vertices == box.n_stitch_vertices
    assert back.stitch_tags == box.stitch_tags
    assert np.array_equal(back.vertex_panel, box.vertex_panel)
    assert np.abs(back.uv2d - box.uv2d).max() < 1e-4
    assert np.array_equal(back.faces, box.faces)
    assert np.allclose(back.sim_vertices, box.vertices, atol=1e-4)
    return back


def test_gcd_specs_build_and_read_back(gcd_sample_dirs, tmp_path):
    for d in gcd_sample_dirs:
        gcd = read_sample(d)
        box = build_box_mesh(gcd.pattern, 1.0)
        _check_conventions(box, gcd.pattern)
        # GCD meshes at ~1 cm: same order of size (GCD samples edges slightly finer than 1 cm)
        assert 0.8 < box.n_orig / (gcd.orig_id[-1] + 1) < 1.1
        _roundtrip(tmp_path, box, d.name)


def test_dart_example_splits_dart_copies(tmp_path):
    pattern = load_pattern(EXAMPLES / "top_dart_specification.json")
    box = build_box_mesh(pattern, 1.0)
    _check_conventions(box, pattern)
    back = _roundtrip(tmp_path, box)
    # a self-stitched dart joins two boundary points of one panel: two UV copies on one island
    darts = [st for st in pattern.stitches if st.a.panel == st.b.panel]
    assert darts
    st = darts[0]
    ids = box.orig_id[box.edge_vertices[(st.a.panel, st.a.edge)]]
    counts = np.bincount(back.orig_id)[ids]
    assert np.all(counts[1:-1] >= 2) or np.all(counts[:-1] >= 2) or np.all(counts[1:] >= 2)


def test_spacing_sets_resolution():
    pattern = load_pattern(EXAMPLES / "skirt_2panel_specification.json")
    fine = build_box_mesh(pattern, 1.0)
    coarse = build_box_mesh(pattern, 2.0)
    assert 3.0 < fine.n_orig / coarse.n_orig < 5.0


def test_narrow_slots_are_refined_until_the_outline_is_recovered(tmp_path):
    """A comb with 1 cm slots at 1 cm spacing: boundary points of one tooth encroach on the next
    tooth's segments, so plain Delaunay misses boundary edges; the builder splits them (on both
    sides of a seam) until every boundary segment is a mesh edge."""
    from gcdts.pattern import pattern_from_dict
    comb = [[0, 0], [20, 0], [20, 10], [15.3, 10], [15.3, 2], [14.2, 2], [14.2, 10],
            [6.1, 10], [6.1, 2], [5.2, 2], [5.2, 10], [0, 10]]
    n = len(comb)
    spec = {"pattern": {"panels": {
        "comb": {"translation": [0, 100, 20], "rotation": [0, 0, 0], "vertices": comb,
                 "edges": [{"endpoints": [i, (i + 1) % n]} for i in range(n)]},
        "back": {"translation": [0, 100, -20], "rotation": [0, 0, 0],
                 "vertices": [[0, 0], [20, 0], [20, 10], [0, 10]],
                 "edges": [{"endpoints": [i, (i + 1) % 4]} for i in range(4)]}},
        "stitches": [[{"panel": "comb", "edge": 0}, {"panel": "back", "edge": 0}, "right_wrong"]],
        "panel_order": ["back", "comb"]},
        "properties": {"curvature_coords": "relative", "units_in_meter": 100}}
    pattern = pattern_from_dict(spec, name="comb")
    box = build_box_mesh(pattern, 1.0)
    _check_conventions(box, pattern)
    _roundtrip(tmp_path, box)


def test_a_panel_sewn_all_round_gets_a_vertex_of_its_own(tmp_path):
    """A narrow cuff sewn along every edge (as rand_YBV26UQUBL's sleeve cuffs): no lattice point
    fits inside it, so every vertex of it would be a stitch vertex and GCD's format could not
    name its UV island (gcdts.gcd rejects such a box mesh). The builder adds one interior point;
    the coarse drape meshes of the pipeline (own_vertex=False) do without."""
    from gcdts.errors import SampleError
    from gcdts.pattern import pattern_from_dict

    def rect(w, h, t):
        return {"translation": t, "rotation": [0, 0, 0],
                "vertices": [[0, 0], [w, 0], [w, h], [0, h]],
                "edges": [{"endpoints": [i, (i + 1) % 4]} for i in range(4)]}
    spec = {"pattern": {"panels": {
        "sleeve": rect(20, 30, [0, 100, 0]),
        "cuff": rect(20, 1.2, [0, 98, 0]),            # 1.2 cm: under 2 x 0.6 cm of clearance
        "skirt": rect(20, 6, [0, 90, 0]),
        "tab_l": rect(3, 1.2, [-5, 98, 0]), "tab_r": rect(3, 1.2, [22, 98, 0])},
        "stitches": [[{"panel": "cuff", "edge": 2}, {"panel": "sleeve", "edge": 0}],
                     [{"panel": "cuff", "edge": 0}, {"panel": "skirt", "edge": 2}],
                     [{"panel": "cuff", "edge": 3}, {"panel": "tab_l", "edge": 1}],
                     [{"panel": "cuff", "edge": 1}, {"panel": "tab_r", "edge": 3}]],
        "panel_order": ["sleeve", "cuff", "skirt", "tab_l", "tab_r"]},
        "properties": {"curvature_coords": "relative", "units_in_meter": 100}}
    pattern = pattern_from_dict(spec, name="cuffed")
    cuff = pattern.panel_order.index("cuff")
    plain = build_box_mesh(pattern, 1.0, own_vertex=False)
    assert np.all(plain.orig_id[plain.vertex_panel == cuff] < plain.n_stitch_vertices)
    with pytest.raises(SampleError, match="no non-stitch vertex"):
        _roundtrip(tmp_path, plain, "plain")
    box = build_box_mesh(pattern, 1.0)
    own = box.orig_id[box.vertex_panel == cuff] >= box.n_stitch_vertices
    assert own.sum() == 1                            # one interior point, the rest unchanged
    _check_conventions(box, pattern)
    _roundtrip(tmp_path, box, "own")
    # panels with a free edge or room for the lattice are built as before
    for name in ("sleeve", "skirt"):
        p = pattern.panel_order.index(name)
        assert (np.sum(box.vertex_panel == p) == np.sum(plain.vertex_panel == p))
