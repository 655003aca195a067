"""Reading real GCD sample folders exactly (GCD_FORMAT §2), and their failure modes."""

import shutil

import numpy as np
import pytest

from gcdts.errors import MeshError, SampleError
from gcdts.gcd import find_body_mesh, read_body, read_sample
from gcdts.gcd.check import check_sample
from gcdts.io import read_ply, write_ply
from gcdts.pattern import to_local


@pytest.fixture(scope="module")
def samples(gcd_sample_dirs):
    return [read_sample(d) for d in gcd_sample_dirs]


def test_duplication_map_matches_segmentation(samples):
    for s in samples:
        seg = (s.folder / f"{s.name}_sim_segmentation.txt").read_text().splitlines()
        assert s.orig_id[-1] + 1 == len(seg)
        # copies are consecutive and identical in position
        v = s.box_vertices
        assert np.all(np.diff(s.orig_id) >= 0) and np.all(np.diff(s.orig_id) <= 1)
        dup = np.flatnonzero(np.diff(s.orig_id) == 0)
        assert np.array_equal(v[dup], v[dup + 1])
        # stitch vertices first, then panel blocks in panel_order
        panel_of_line = [line for line in seg if not line.startswith("stitch_")]
        names = [n for n in s.panel_names]
        firsts = [panel_of_line.index(n) for n in names]
        assert firsts == sorted(firsts)


def test_every_ply_vertex_belongs_to_one_panel_island(samples):
    for s in samples:
        ns = ~s.is_stitch_vertex(np.arange(len(s.orig_id)))
        seg = np.array((s.folder / f"{s.name}_sim_segmentation.txt").read_text().splitlines())
        names = np.array(s.panel_names)
        assert np.array_equal(names[s.vertex_panel[ns]], seg[s.orig_id[ns]])
        # faces never cross islands
        fp = s.vertex_panel[s.faces]
        assert np.all(fp[:, 0] == fp[:, 1]) and np.all(fp[:, 1] == fp[:, 2])


def test_recovered_2d_equals_placement_inverse_for_non_stitch_vertices(samples):
    for s in samples:
        ns = np.flatnonzero(~s.is_stitch_vertex(np.arange(len(s.orig_id))))
        for p, name in enumerate(s.panel_names):
            idx = ns[s.vertex_panel[ns] == p]
            loc = to_local(s.pattern.panels[name], s.box_vertices[idx])
            assert np.abs(loc[:, :2] - s.uv2d[idx]).max() < 1e-4, (s.name, name)


def test_two_panel_stitch_vertex_is_mean_of_its_placed_copies(samples):
    """GCD_FORMAT §2.1: a stitch vertex is the mean of its panel copies' 3D positions. This holds
    exactly for the seam vertices with two copies (≥ 95% of them); seam junctions joining three or
    more panels were merged pairwise by GCD and are not a plain mean."""
    from gcdts.pattern import to_world
    for s in samples:
        st = np.flatnonzero(s.is_stitch_vertex(np.arange(len(s.orig_id))))
        groups = {}
        for i in st:
            groups.setdefault(int(s.orig_id[i]), []).append(i)
        pairs = [ids for ids in groups.values() if len(ids) == 2]
        assert len(pairs) >= 0.95 * len(groups)
        worst = 0.0
        for ids in pairs:
            pos = np.mean([to_world(s.pattern.panels[s.panel_names[s.vertex_panel[i]]], s.uv2d[i])
                           for i in ids], axis=0)
            worst = max(worst, float(np.linalg.norm(pos - s.box_vertices[ids[0]])))
        assert worst < 1e-4, s.name


def test_boundary_on_spec_curves_and_t_pairing(samples):
    for s in samples:
        c = check_sample(s)
        assert c.boundary_max_cm < 0.05, s.name
        assert c.t_pairing_max < 0.01, s.name
        assert not c.issues


def test_edge_chains_cover_each_panel_boundary_in_order(samples):
    for s in samples:
        chains = s.edge_chains()
        assert len(chains) == s.pattern.n_edges
        for name in s.panel_names:
            panel = s.pattern.panels[name]
            ks = range(len(panel.edges))
            for k in ks:
                ch = chains[(name, k)].vertices
                e = panel.edges[k]
                assert np.linalg.norm(s.uv2d[ch[0]] - panel.vertices[e.start]) < 0.05
                assert np.linalg.norm(s.uv2d[ch[-1]] - panel.vertices[e.end]) < 0.05
                nxt = chains[(name, (k + 1) % len(panel.edges))].vertices
                assert ch[-1] == nxt[0]
            total = sum(len(chains[(name, k)].vertices) - 1 for k in ks)
            assert total == len(set(np.concatenate([chains[(name, k)].vertices for k in ks])))


def test_stitch_vertices_carry_their_stitch_tag(samples):
    for s in samples:
        for (name, k), ch in s.edge_chains().items():
            if ch.stitch is None:
                continue
            inner = s.orig_id[ch.vertices[1:-1]]
            assert np.all(inner < s.n_stitch_vertices), (s.name, name, k)
            assert all(ch.stitch in s.stitch_tags[o] for o in inner), (s.name, name, k)


def test_sim_mesh_and_body(samples):
    for s in samples:
        sim = s.sim_vertices
        assert sim.shape == s.box_vertices.shape
        path, note = find_body_mesh(s.folder, s.measurements)
        assert path is not None and path.suffix == ".obj"
        body = read_body(path)
        assert len(body.vertices) == 23752 and body.y_shift_cm == 0.0
        # GCD sims rest on their bodies: median sim-vertex distance to the body is a few cm
        from scipy.spatial import cKDTree
        d, _ = cKDTree(body.vertices).query(sim)
        assert 0.2 < np.median(d) < 4.0, s.name


def test_body_y_shift_rule(garmentcode_assets):
    b = read_body(garmentcode_assets / "body_samples/garment-first-samples/meshes/00000_straight.obj")
    assert b.y_shift_cm == pytest.approx(1.6, abs=0.1)
    assert b.vertices[:, 1].min() == pytest.approx(0.0, abs=1e-9)
    m = read_body(garmentcode_assets / "bodies/mean_all.obj")
    assert m.y_shift_cm == 0.0 and m.uv is None
    smpl = read_body(garmentcode_assets / "bodies/f_smpl_average_A40.obj")
    assert len(smpl.vertices) == 6890 and smpl.uv is not None and smpl.face_uv.shape == smpl.faces.shape


# ---------------------------------------------------------------------------- bad sample folders

def copy_sample(src, tmp_path):
    dst = tmp_path / src.name
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("*.png", "*.pickle", "*.obj"))
    return dst


def test_segmentation_length_mismatch(gcd_sample_dirs, tmp_path):
    d = copy_sample(gcd_sample_dirs[2], tmp_path)
    seg = d / f"{d.name}_sim_segmentation.txt"
    lines = seg.read_text().splitlines()
    seg.write_text("\n".join(lines[:-5]) + "\n")
    with pytest.raises(SampleError) as info:
        read_sample(d)
    assert "segmentation has" in str(info.value) and d.name in str(info.value)


def test_segmentation_naming_unknown_panel(gcd_sample_dirs, tmp_path):
    d = copy_sample(gcd_sample_dirs[2], tmp_path)
    seg = d / f"{d.name}_sim_segmentation.txt"
    lines = seg.read_text().splitlines()
    lines[-1] = "mystery_panel"
    seg.write_text("\n".join(lines) + "\n")
    with pytest.raises(SampleError) as info:
        read_sample(d)
    assert "unknown panel 'mystery_panel'" in str(info.value)
    assert f"line {len(lines)}" in str(info.value)


def test_corrupt_and_empty_ply(gcd_sample_dirs, tmp_path):
    d = copy_sample(gcd_sample_dirs[2], tmp_path)
    box = d / f"{d.name}_boxmesh.ply"
    raw = box.read_bytes()
    box.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(MeshError, match="truncated") as info:
        read_sample(d)
    assert str(box) in str(info.value)
    box.write_bytes(b"")
    with pytest.raises(MeshError, match="empty file"):
        read_sample(d)


def test_folder_without_spec_or_mesh(tmp_path):
    (tmp_path / "rand_X").mkdir()
    with pytest.raises(SampleError, match="no \\*_specification.json"):
        read_sample(tmp_path / "rand_X")


def test_ply_round_trip_keeps_order_and_uvs(gcd_sample_dirs, tmp_path):
    src = gcd_sample_dirs[1] / f"{gcd_sample_dirs[1].name}_boxmesh.ply"
    m = read_ply(src)
    out = tmp_path / "x.ply"
    write_ply(out, m.vertices.astype(np.float32), m.faces, m.uv)
    n = read_ply(out)
    assert np.array_equal(n.vertices, m.vertices) and np.array_equal(n.faces, m.faces)
    assert np.array_equal(n.uv, m.uv)
    assert out.read_bytes()[-100:] == src.read_bytes()[-100:]


def test_unsafe_body_name_is_refused(tmp_path):
    from gcdts.gcd.body import body_name_of
    with pytest.raises(SampleError, match="unsafe"):
        body_name_of({"body_sample": "../../etc/passwd"})


def test_apart_mesh_of_a_straight_body_is_reposed(garmentcode_assets, gcd_sample_dirs, tmp_path):
    """Two GCD folders hold the _apart mesh of the _straight body their garment was draped on
    (SOURCES.md). Reposed with the template bodies, GCD's own sim no longer cuts into the legs:
    the reposed body is the one GCD draped on, to within what the sim's contact gap allows."""
    from gcdts.drape.metrics import BodySDF
    from gcdts.gcd import read_sample_body
    for sid, before in (("rand_0AAY3NQH8J", 0.05), ("rand_ZQFHURJ27G", 0.001)):
        s = read_sample(next(d for d in gcd_sample_dirs if d.name == sid))
        assert s.measurements["body_sample"].endswith("_straight")
        apart, note0 = read_sample_body(s.folder, s.measurements)      # no templates: as found
        assert "not found; using" in note0 and apart.name.endswith("_apart")
        body, note = read_sample_body(s.folder, s.measurements, [garmentcode_assets / "bodies"])
        assert "reposed apart → straight" in note and body.name == s.measurements["body_sample"]
        assert np.array_equal(body.faces, apart.faces)
        inside0 = np.mean(BodySDF(apart.vertices, apart.faces)(s.sim_vertices) < -0.05)
        inside = np.mean(BodySDF(body.vertices, body.faces)(s.sim_vertices) < -0.05)
        assert inside0 > before and inside < 1e-4, (sid, inside0, inside)
        # the legs swing in by up to a few cm; the rest rises by under 1 cm (legs apart stand
        # lower); the feet still stand on y = 0
        moved = np.linalg.norm(body.vertices - apart.vertices, axis=1)
        assert 2.0 < moved.max() < 10.0 and np.median(moved) < 1.0 and np.mean(moved > 1.0) > 0.1
        assert body.vertices[:, 1].min() == pytest.approx(0.0, abs=0.05)
    # a body of another topology is not reposed: the note says so and the mesh is unchanged
    from gcdts.gcd.body import read_body as rb, repose
    smpl = rb(garmentcode_assets / "bodies/f_smpl_average_A40.obj")
    tpl = rb(garmentcode_assets / "bodies/mean_all.obj")
    assert repose(smpl.vertices, smpl.faces, tpl, tpl) is None
    folder = tmp_path / "rand_X"
    folder.mkdir()
    shutil.copy(garmentcode_assets / "bodies/f_smpl_average_A40.obj", folder / "07000_apart.obj")
    b, note = read_sample_body(folder, {"body_sample": "07000_straight"}, [garmentcode_assets / "bodies"])
    assert "not reposed" in note and np.array_equal(b.vertices, smpl.vertices)
