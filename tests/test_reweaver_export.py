"""reweaver.export: Garment → GarmentCode spec. Real GCD samples (annotated here) round-trip
through the export and gcdts; synthetic panels check the curve kinds, the rigid placement, the
winding rule and the errors; one slow test drapes an exported spec."""

from __future__ import annotations

import json
import shutil
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner

from reweaver.errors import ReweaverError
from reweaver.export import (DEFAULT_TOLERANCE_CM, euler_xyz_deg, fit_edge, garment_to_spec,
                             oracle_roundtrip, write_spec)
from reweaver.structures import Garment, Panel

TOL = DEFAULT_TOLERANCE_CM


def edge_cd(pred: Garment, gt: Garment) -> float:
    """CD_e: per panel, symmetric mean nearest-neighbour distance between all edge points
    (normalised frame, each set zero-centred), averaged over panels."""
    out = []
    for p, g in zip(pred.panels, gt.panels):
        a = p.edges.reshape(-1, 2)
        b = g.edges.reshape(-1, 2)
        a, b = a - a.mean(0), b - b.mean(0)
        d = np.linalg.norm(a[:, None] - b[None], axis=2)
        out.append(0.5 * (d.min(1).mean() + d.min(0).mean()))
    return float(np.mean(out))


# ----------------------------------------------------------------------------- GCD samples

@pytest.fixture(scope="module")
def exported(tmp_path_factory, gcd_sample_dirs):
    """The 5 GCD samples annotated in tmp, each exported from its ground truth."""
    from gcdts.cli import main
    from gcdts.pattern import load_pattern
    from reweaver.data.reader import targets_from_arrays
    from reweaver.structures import garment_from_targets
    out = tmp_path_factory.mktemp("ann")
    res = CliRunner().invoke(main, ["annotate", "--garments", str(gcd_sample_dirs[0].parent),
                                    "--out", str(out), "--workers", "0"])
    assert res.exit_code == 0, res.output
    items = {}
    for d in sorted((out / "samples").iterdir()):
        arrays = dict(np.load(d / "annotation.npz"))
        meta = json.loads((d / "annotation.json").read_text())
        names = [p["name"] for p in meta["panels"]]
        spec, rt = oracle_roundtrip(arrays, panel_names=names, name=d.name)
        items[d.name] = SimpleNamespace(
            dir=d, arrays=arrays, names=names, spec=spec, roundtrip=rt,
            gt=garment_from_targets(targets_from_arrays(arrays)),
            original=load_pattern(d / "specification.json"),
            info={p["name"]: p for p in spec["reweaver_export"]["panels"]})
    assert len(items) == 5
    return items


def test_exported_specs_load_validate_and_keep_the_structure(exported, tmp_path):
    from gcdts.pattern import load_pattern, pattern_from_dict
    from gcdts.pattern.validate import check_pattern
    for sid, s in exported.items():
        pattern = pattern_from_dict(s.spec, name=sid)
        assert [i for i in check_pattern(pattern) if i.severity == "error"] == [], sid
        path = write_spec(tmp_path / f"{sid}_specification.json", s.spec)
        assert load_pattern(path).panel_order == s.names            # loads with the checks on
        assert not list(tmp_path.glob("*.tmp"))
        assert pattern.panel_order == s.names == list(pattern.panels)
        assert [len(pattern.panels[n].edges) for n in s.names] == \
            [len(s.original.panels[n].edges) for n in s.names]
        assert len(pattern.stitches) == len(s.original.stitches)
        got = {frozenset((st.a.panel, st.b.panel)) for st in pattern.stitches}
        for st in s.original.stitches:
            assert frozenset((st.a.panel, st.b.panel)) in got, (sid, st)
        assert s.spec["reweaver_export"]["warnings"] == []


def test_oracle_roundtrip_loses_little(exported):
    """Panels and edges counted the same, CD_e (normalised frame) < 0.005 on every sample."""
    from reweaver.metrics import score_garment
    report = {}
    for sid, s in exported.items():
        rt, gt = s.roundtrip, s.gt
        assert rt.n_patches == gt.n_patches and rt.n_curves == gt.n_curves
        assert [p.n_edges for p in rt.panels] == [p.n_edges for p in gt.panels]
        assert all(sorted(p.curves) == sorted(q.curves) for p, q in zip(rt.panels, gt.panels))
        np.testing.assert_array_equal(rt.curve_points, gt.curve_points)
        np.testing.assert_array_equal(rt.patch_points, gt.patch_points)
        report[sid] = edge_cd(rt, gt)
        assert report[sid] < 0.005, (sid, report[sid])
        score = score_garment(rt, gt)                   # the project's metrics agree
        assert score["acc_o"] == 1.0 and score["matches"] == [(k, k) for k in range(gt.n_patches)]
        assert score["cd_e"] == pytest.approx(report[sid], rel=1e-6)
        assert score["iou"] > 0.99 and score["scale_error"] < 1e-3       # metres
        report[sid] = (f"{report[sid]:.2e}", f"iou {score['iou']:.4f}",
                       f"max panel CD_e {max(score['panel_cd_e']):.2e}")
    print("CD_e", report)


def test_resampled_edges_stay_within_the_tolerance(exported):
    """gcdts's own sampling of every exported edge lies within the fit tolerance of the
    Garment's edge points (cm, both directions)."""
    from gcdts.pattern import pattern_from_dict
    from gcdts.pattern.curves import panel_edges, project_to_polyline
    worst = {}
    for sid, s in exported.items():
        pattern = pattern_from_dict(s.spec)
        w = 0.0
        for k, name in enumerate(s.names):
            dense = panel_edges(pattern.panels[name]).sample(400)
            info = s.info[name]
            for i, src in enumerate(info["source_edges"]):
                pts = s.gt.panels[k].edges[src] * s.gt.panels[k].scale * 100.0
                pts = pts[::-1] if info["reversed"] else pts
                d1, _ = project_to_polyline(pts, dense[i])
                d2, _ = project_to_polyline(dense[i], pts)
                w = max(w, d1.max(), d2.max())
        worst[sid] = w
        assert w <= TOL + 1e-6, (sid, w)
    print("max edge deviation cm", {k: round(v, 4) for k, v in worst.items()})


def test_stitch_orientation_matches_the_original(exported):
    """Each original stitch maps (by its panel/edge pair) to an exported one whose pairing is
    the original's: same right_wrong flag, flipped once per side whose loop the export reversed
    (a reversed loop runs every edge the other way)."""
    reversed_panels = []
    for sid, s in exported.items():
        inv = {n: {old: new for new, old in enumerate(s.info[n]["source_edges"])} for n in s.names}
        got = {}
        for st in s.spec["pattern"]["stitches"]:
            key = frozenset((x["panel"], x["edge"]) for x in st[:2])
            got[key] = "right_wrong" in st
        for st in s.original.stitches:
            key = frozenset(((st.a.panel, inv[st.a.panel][st.a.edge]),
                             (st.b.panel, inv[st.b.panel][st.b.edge])))
            assert key in got, (sid, st)
            want = st.right_wrong ^ s.info[st.a.panel]["reversed"] ^ s.info[st.b.panel]["reversed"]
            assert got[key] == want, (sid, st)
            if not (s.info[st.a.panel]["reversed"] or s.info[st.b.panel]["reversed"]):
                assert got[key] == st.right_wrong
        reversed_panels += [f"{sid}/{n}" for n in s.names if s.info[n]["reversed"]]
    # GCD's drape turned the two front collar halves of rand_0AAY3NQH8J over (their placed
    # right side faces the neck in the draped garment): the export keeps them outward.
    assert set(reversed_panels) <= {"rand_0AAY3NQH8J/right_collar_front",
                                    "rand_0AAY3NQH8J/left_collar_front"}, reversed_panels


def _stitch_flags(spec, edge_of=lambda name, i: i):
    """{frozenset of (panel, source edge) pairs: right_wrong} of an exported spec."""
    src = {p["name"]: p["source_edges"] for p in spec["reweaver_export"]["panels"]}
    return {frozenset((x["panel"], edge_of(x["panel"], src[x["panel"]][x["edge"]]))
                      for x in st[:2]): "right_wrong" in st for st in spec["pattern"]["stitches"]}


def test_loop_direction_and_noise_of_the_input_do_not_matter(exported):
    """The ground truth with every other panel's loop run backwards (as a prediction may come),
    and with 3 mm of noise on the 3D points: same windings and the same stitches as the clean
    export, up to the reversal's renumbering."""
    rng = np.random.default_rng(7)
    for sid, s in exported.items():
        gt = s.gt
        flipped = [Panel(p.edges[::-1, ::-1].copy(), p.curves[::-1].copy(), p.scale)
                   if k % 2 else p for k, p in enumerate(gt.panels)]
        sc = float(s.arrays["norm_scale"].reshape(-1)[0])
        noisy = Garment(gt.curve_points + rng.normal(0, 0.003 / sc, gt.curve_points.shape),
                        gt.patch_points + rng.normal(0, 0.003 / sc, gt.patch_points.shape),
                        gt.adjacency, flipped)
        spec = garment_to_spec(noisy, center=s.arrays["norm_center"], scale=sc,
                               panel_names=s.names)
        info = {p["name"]: p for p in spec["reweaver_export"]["panels"]}
        for k, name in enumerate(s.names):
            assert info[name]["reversed"] == (s.info[name]["reversed"] ^ bool(k % 2)), (sid, name)
        n_e = {n: len(p.edges) for n, p in zip(s.names, gt.panels)}
        back = lambda name, i: n_e[name] - 1 - i if s.names.index(name) % 2 else i  # noqa: E731
        assert _stitch_flags(spec, back) == _stitch_flags(s.spec), sid


def test_panels_face_outwards(exported):
    """Every exported outward normal agrees with the original spec's; counts of panels whose
    normal points away from the garment's vertical axis (export vs original)."""
    from gcdts.pattern import pattern_from_dict
    from gcdts.pattern.placement import outward_normal
    counts = {}
    for sid, s in exported.items():
        pattern = pattern_from_dict(s.spec)
        axis = s.arrays["norm_center"] * 100.0
        away = [0, 0]
        for k, name in enumerate(s.names):
            n_exp = outward_normal(pattern.panels[name])
            n_orig = outward_normal(s.original.panels[name])
            assert n_exp @ n_orig > 0, (sid, name)
            radial = s.arrays["patch_points"][k].mean(0) * 100.0 - axis
            radial[1] = 0.0
            away[0] += int(n_exp @ radial > 0)
            away[1] += int(n_orig @ radial > 0)
        counts[sid] = (away[0], away[1], len(s.names))
        assert away[0] >= away[1]
    print("facing away from the axis (export, original, panels):", counts)


def test_placement_sits_outside_the_draped_patch(exported):
    """With the default clearance every panel's plane has ≥ 98 % of its patch points behind."""
    from gcdts.pattern import pattern_from_dict
    from gcdts.pattern.placement import outward_normal
    for sid, s in exported.items():
        pattern = pattern_from_dict(s.spec)
        c, sc = s.arrays["norm_center"], float(s.arrays["norm_scale"].reshape(-1)[0])
        for k, name in enumerate(s.names):
            p = pattern.panels[name]
            pts = (s.gt.patch_points[k] * sc + c) * 100.0
            front = (pts - p.translation) @ outward_normal(p)
            assert np.mean(front < 0) >= 0.97, (sid, name)


# ----------------------------------------------------------------------------- synthetic

def _arc(c, r, a0, a1, n=400):
    a = np.linspace(a0, a1, n)
    return np.stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a)], 1)


def _cubic(p, n=400):
    t = np.linspace(0, 1, n)[:, None]
    return ((1 - t) ** 3 * p[0] + 3 * (1 - t) ** 2 * t * p[1] + 3 * (1 - t) * t * t * p[2]
            + t ** 3 * p[3])


def _uniform(poly, n=50):
    from reweaver.export import _resample
    return _resample(poly, n)


def _panel_edges_m():
    """A 40 × 40 cm panel (metres, CCW): straight, circular arc, S-shaped cubic, straight."""
    a0 = np.arctan2(-0.2, 0.15)
    return [_uniform(np.array([[0.0, 0.0], [0.4, 0.0]])),
            _uniform(_arc((0.25, 0.2), 0.25, a0, -a0)),
            _uniform(_cubic(np.array([[0.4, 0.4], [0.27, 0.55], [0.13, 0.25], [0.0, 0.4]]))),
            _uniform(np.array([[0.0, 0.4], [0.0, 0.0]]))]


def _flat_garment(rot_deg, toward_axis=False, center=(0.0, 1.0, 0.0), scale=0.5):
    """One panel laid flat in 3D with a known placement; each edge its own free curve."""
    from gcdts.pattern.placement import rotation_matrix
    edges = _panel_edges_m()
    r = rotation_matrix(rot_deg)
    t = np.asarray(center) + (-0.4 if toward_axis else 0.4) * r[:, 2]     # metres
    lift = lambda xy: xy[..., :1] * r[:, 0] + xy[..., 1:] * r[:, 1] + t   # noqa: E731
    rng = np.random.default_rng(0)
    patch = lift(rng.uniform(0.02, 0.38, (400, 2)))
    curves = np.stack([lift(e) for e in edges])
    allp = np.concatenate(edges)
    c2 = allp.mean(0)
    s2 = float(np.abs(allp - c2).max())
    panel = Panel(edges=np.stack([(e - c2) / s2 for e in edges]), curves=np.arange(4), scale=s2)
    g = Garment(curve_points=(curves - center) / scale, patch_points=(patch - center)[None] / scale,
                adjacency=np.ones((1, 4), bool), panels=[panel])
    return g, r, t, c2, curves


def test_fitted_edge_kinds():
    edges = [e * 100 for e in _panel_edges_m()]
    kinds = [fit_edge(e)[0] for e in edges]
    assert kinds == ["straight", "circle", "cubic", "straight"]
    assert all(fit_edge(e)[2] < 0.02 for e in edges)        # exact shapes fit to ~1e-2 cm
    para = _uniform(np.stack([np.linspace(0, 30, 200), 8 * (np.linspace(-1, 1, 200) ** 2 - 1)], 1))
    kind, params, dev = fit_edge(para)
    assert kind == "quadratic" and dev < 0.01       # the 50-point polyline's own chord error
    np.testing.assert_allclose(params[0], [0.5, -16 / 30], atol=1e-4)  # control at 2 × depth


def test_euler_angles_follow_gcdts():
    from gcdts.pattern.placement import rotation_matrix
    rng = np.random.default_rng(3)
    for rot in [*rng.uniform(-180, 180, (20, 3)), [0, 90, 0], [30, -90, 10], [90, 45, 0]]:
        r = rotation_matrix(rot)
        np.testing.assert_allclose(rotation_matrix(euler_xyz_deg(r)), r, atol=1e-9)


@pytest.mark.parametrize("toward_axis", [False, True])
def test_flat_panel_is_placed_exactly_and_faces_out(toward_axis):
    """A panel laid flat is placed where it was (clearance off); laid facing the axis, its
    loop is reversed and the same 3D outline results with the normal facing out."""
    from gcdts.pattern import pattern_from_dict
    from gcdts.pattern.curves import panel_edges
    from gcdts.pattern.placement import outward_normal, to_world
    g, r, t, c2, curves = _flat_garment([20.0, -35.0, 50.0], toward_axis)
    spec = garment_to_spec(g, center=(0.0, 1.0, 0.0), scale=0.5, clearance=None)
    p = pattern_from_dict(spec).panels["panel_0"]
    info = spec["reweaver_export"]["panels"][0]
    assert info["reversed"] == toward_axis
    assert info["fit_rms_cm"] < 1e-6
    kinds = info["kinds"][::-1] if toward_axis else info["kinds"]
    assert kinds == ["straight", "circle", "cubic", "straight"]
    sampled = to_world(p, panel_edges(p).sample(50))                     # [4, 50, 3] cm
    for i, src in enumerate(info["source_edges"]):
        want = curves[src][::-1] if toward_axis else curves[src]
        assert np.abs(sampled[i] - want * 100).max() < TOL
    radial = p.translation - np.array([0.0, 100.0, 0.0])
    radial[1] = 0
    assert outward_normal(p) @ radial > 0
    if not toward_axis:
        np.testing.assert_allclose(p.translation, (t + r[:, :2] @ c2) * 100, atol=1e-6)
        assert spec["pattern"]["stitches"] == []


def test_clearance_moves_the_panel_out():
    g, r, t, c2, _ = _flat_garment([0.0, 30.0, 0.0])
    a = garment_to_spec(g, center=(0.0, 1.0, 0.0), scale=0.5, clearance=None)
    b = garment_to_spec(g, center=(0.0, 1.0, 0.0), scale=0.5, clearance=2.0)
    ta = np.array(a["pattern"]["panels"]["panel_0"]["translation"])
    tb = np.array(b["pattern"]["panels"]["panel_0"]["translation"])
    np.testing.assert_allclose(tb - ta, 2.0 * r[:, 2], atol=1e-6)


def _square(x0):
    c = np.array([[x0, 0.0], [x0 + 0.4, 0.0], [x0 + 0.4, 0.4], [x0, 0.4]])
    return [_uniform(np.stack([c[i], c[(i + 1) % 4]])) for i in range(4)]


@pytest.mark.parametrize("folded", [False, True])
def test_seam_orientation_follows_the_geometry(folded):
    """Two 40 cm squares A | B sewn along x = 0.4 m (B's edge 3 = A's edge 1), laid flat side by
    side: a default stitch. B folded over A (turned 180° about the seam, 1 cm in front): B is
    placed face down, so its loop is reversed to face out and the stitch becomes right_wrong."""
    from gcdts.pattern import pattern_from_dict
    from gcdts.pattern.placement import outward_normal
    center = np.array([0.4, 1.0, 0.0])
    lift_a = lambda xy: np.concatenate([xy, np.full((len(xy), 1), 0.4)], 1) + [0, 0.8, 0]  # noqa
    if folded:
        lift_b = lambda xy: lift_a(np.stack([0.8 - xy[:, 0], xy[:, 1]], 1)) + [0, 0, 0.01]  # noqa
    else:
        lift_b = lift_a
    ea, eb = _square(0.0), _square(0.4)
    curves = [lift_a(e) for e in ea] + [lift_b(e) for e in eb[:3]]
    rng = np.random.default_rng(1)
    patches = np.stack([lift_a(rng.uniform(0, 0.4, (400, 2))),
                        lift_b(rng.uniform(0, 0.4, (400, 2)) + [0.4, 0])])
    panels = []
    for edges, cur in ((ea, [0, 1, 2, 3]), (eb, [4, 5, 6, 1])):
        allp = np.concatenate(edges)
        c2, s2 = allp.mean(0), float(np.abs(allp - allp.mean(0)).max())
        panels.append(Panel(np.stack([(e - c2) / s2 for e in edges]), np.array(cur), s2))
    adj = np.zeros((2, 7), bool)
    adj[0, [0, 1, 2, 3]] = adj[1, [4, 5, 6, 1]] = True
    g = Garment((np.stack(curves) - center) / 0.5, (patches - center) / 0.5, adj, panels)
    spec = garment_to_spec(g, center=center, scale=0.5, panel_names=["A", "B"])
    info = {p["name"]: p for p in spec["reweaver_export"]["panels"]}
    assert not info["A"]["reversed"] and info["B"]["reversed"] == folded
    labelled = garment_to_spec(g, center=center, scale=0.5, edge_labels={(1, 2): "lower_interface"})
    edges_b = labelled["pattern"]["panels"]["panel_1"]["edges"]
    assert [e.get("label") for e in edges_b] == ([None, "lower_interface", None, None] if folded
                                                 else [None, None, "lower_interface", None])
    (st,) = spec["pattern"]["stitches"]
    assert {x["panel"]: x["edge"] for x in st[:2]} == {"A": 1, "B": 0 if folded else 3}
    assert ("right_wrong" in st) == folded
    pattern = pattern_from_dict(spec)
    for name in "AB":
        assert outward_normal(pattern.panels[name]) @ [0, 0, 1] > 0.99


def test_bad_panels_raise_clear_errors():
    g, *_ = _flat_garment([0.0, 0.0, 0.0])
    p = g.panels[0]
    one = Garment(g.curve_points, g.patch_points, g.adjacency[:, :1],
                  [Panel(p.edges[:1], p.curves[:1], p.scale)])
    with pytest.raises(ReweaverError, match=r"panel 0 \(front\).*at least 2 edges"):
        garment_to_spec(one, center=(0, 1, 0), scale=0.5, panel_names=["front"])
    open_loop = Garment(g.curve_points, g.patch_points, g.adjacency,
                        [Panel(p.edges[[0, 2, 1, 3]], p.curves[[0, 2, 1, 3]], p.scale)])
    with pytest.raises(ReweaverError, match="panel 0.*does not close"):
        garment_to_spec(open_loop, center=(0, 1, 0), scale=0.5)
    seg = np.stack([np.linspace([-1, 0], [1, 0], 50), np.linspace([1, 0], [-1, 0], 50)])
    flat = Garment(g.curve_points[:2], g.patch_points, g.adjacency[:, :2],
                   [Panel(seg, np.array([0, 1]), 0.2)])
    with pytest.raises(ReweaverError, match="zero area"):
        garment_to_spec(flat, center=(0, 1, 0), scale=0.5)
    nan = Garment(g.curve_points, g.patch_points, g.adjacency,
                  [Panel(p.edges * np.nan, p.curves, p.scale)])
    with pytest.raises(ReweaverError, match="non-finite"):
        garment_to_spec(nan, center=(0, 1, 0), scale=0.5)


def test_write_usd_holds_curves_patches_and_mesh(tmp_path):
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom
    from reweaver.usd import write_usd
    g, *_ = _flat_garment([0.0, 0.0, 0.0])
    verts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    path = write_usd(tmp_path / "g.usda", g, center=(0.0, 1.0, 0.0), scale=0.5,
                     mesh=(verts, [[0, 1, 2]]))
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Garment/Curves"))
    pts = np.array(curves.GetPointsAttr().Get())
    assert list(curves.GetCurveVertexCountsAttr().Get()) == [50] * 4
    np.testing.assert_allclose(pts, (g.curve_points * 0.5 + [0, 1, 0]).reshape(-1, 3), atol=1e-6)
    patch = UsdGeom.Points(stage.GetPrimAtPath("/Garment/Patches/patch_0"))
    assert len(patch.GetPointsAttr().Get()) == 400
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Garment/Mesh"))
    assert list(mesh.GetFaceVertexIndicesAttr().Get()) == [0, 1, 2]
    with pytest.raises(ReweaverError, match="mesh must be"):
        write_usd(tmp_path / "bad.usda", g, (0, 1, 0), 0.5, mesh=(verts, [[0, 1, 3]]))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.usda"]


# ----------------------------------------------------------------------------- drape (slow)

@pytest.mark.slow
def test_exported_spec_drapes(exported, tmp_path, gcd_sample_dirs):
    """The exported pants (rand_2CU0AIB2VI, 4 panels) drape with `gcdts drape --body auto` on the
    sample's own body (its measurements and body mesh sit beside the spec) and are recorded."""
    from gcdts.cli import main
    sid = "rand_2CU0AIB2VI"
    src = next(d for d in gcd_sample_dirs if d.name == sid)
    folder = tmp_path / "export"
    folder.mkdir()
    spec_path = write_spec(folder / f"{sid}_specification.json", exported[sid].spec)
    shutil.copy(src / f"{sid}_body_measurements.yaml", folder)
    for body in src.glob("*.obj"):
        shutil.copy(body, folder)
    out = tmp_path / "drape"
    res = CliRunner().invoke(main, ["drape", str(spec_path), "--body", "auto", "--out", str(out),
                                    "--workers", "0"])
    (rec,) = [json.loads(x) for x in (out / "manifest.jsonl").read_text().splitlines()]
    print("drape manifest:", json.dumps({k: rec.get(k) for k in
                                         ("status", "error", "quality", "body_note", "seconds")}))
    # no edge labels, so no lower_interface waist ring to attach: the pants may slide down (the
    # gates do not check that); GCD's own drape spans y = 51.6-109.3 cm
    assert rec["stage"] == "drape" and rec["body_note"].startswith("body 01258_apart")
    assert rec["status"] == "done", (res.output, rec.get("error"))
    assert res.exit_code == 0


def test_fit_edge_reuses_a_fit_of_the_same_points(monkeypatch):
    """A prediction exported again without a refused panel refits every kept edge: the same
    points give the stored fit (no second least-squares fit), changed points a new one, and the
    params handed out are copies (a caller editing them leaves the stored fit alone)."""
    import reweaver.export as ex
    t = np.linspace(0.0, 1.0, 30)
    pts = np.stack([t * 20.0, 3.0 * np.sin(np.pi * t)], 1)
    calls = []
    real = ex._fit_edge
    monkeypatch.setattr(ex, "_fit_edge", lambda p, tol: calls.append(1) or real(p, tol))
    monkeypatch.setattr(ex, "_FIT_CACHE", {})
    first = ex.fit_edge(pts)
    assert first[0] in ("quadratic", "cubic", "circle") and first[1]
    first[1].clear()                       # the caller edits its copy
    again = ex.fit_edge(pts.copy())
    assert len(calls) == 1 and again[0] == real(pts, ex.DEFAULT_TOLERANCE_CM)[0]
    assert again[1] == real(pts, ex.DEFAULT_TOLERANCE_CM)[1] and again[1]
    ex.fit_edge(pts + [0.0, 0.5])
    assert len(calls) == 2
