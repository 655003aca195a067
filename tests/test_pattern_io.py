"""Loading every spec form, writing back, and the bad-input errors."""

import copy
import json

import numpy as np
import pytest

from gcdts.errors import PatternError
from gcdts.pattern import (isclose_pattern, load_pattern, pattern_edges, pattern_from_dict,
                           pattern_to_json, save_pattern)
from gcdts.pattern.curves import panel_areas

SQUARE = {
    "pattern": {
        "panels": {
            "front": {"translation": [0, 100, 20], "rotation": [0, 0, 0],
                      "vertices": [[0, 0], [40, 0], [40, 50], [0, 50]],
                      "edges": [{"endpoints": [0, 1]},
                                {"endpoints": [1, 2], "curvature": {"type": "quadratic",
                                                                    "params": [[0.5, 0.1]]}},
                                {"endpoints": [2, 3], "curvature": {"type": "circle",
                                                                    "params": [30, False, True]}},
                                {"endpoints": [3, 0], "curvature": {"type": "cubic",
                                                                    "params": [[0.3, 0.1], [0.7, -0.1]]}}]},
            "back": {"translation": [0, 100, -20], "rotation": [0, 180, 0],
                     "vertices": [[0, 0], [40, 0], [40, 50], [0, 50]],
                     "edges": [{"endpoints": [0, 1]}, {"endpoints": [1, 2]},
                               {"endpoints": [2, 3]}, {"endpoints": [3, 0]}]},
        },
        "stitches": [[{"panel": "front", "edge": 1}, {"panel": "back", "edge": 3}],
                     [{"panel": "front", "edge": 3}, {"panel": "back", "edge": 1}, "right_wrong"]],
        "panel_order": ["back", "front"],
    },
    "parameters": {}, "parameter_order": [],
    "properties": {"curvature_coords": "relative", "normalize_panel_translation": False,
                   "normalized_edge_loops": True, "units_in_meter": 100},
}


def write(tmp_path, data, name="x_specification.json"):
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else json.dumps(data))
    return p


def spec(**changes):
    d = copy.deepcopy(SQUARE)
    for path, value in changes.items():
        node = d
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[int(k)] if isinstance(node, list) else node[k]
        last = keys[-1]
        if value is KeyError:
            del node[last]
        elif isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    return d


# ------------------------------------------------------------------------------ round trips

def test_round_trip_is_identical_on_real_specs(tmp_path, gcd_spec_files, garmentcode_assets, legacy_dir):
    files = gcd_spec_files[:200] + sorted((garmentcode_assets / "specs").glob("*.json")) + \
        [legacy_dir / "skirt_2_panels.json"]
    for f in files:
        a = load_pattern(f)
        out = tmp_path / "rt_specification.json"
        save_pattern(a, out)
        b = load_pattern(out)
        assert isclose_pattern(a, b), f
        assert pattern_to_json(a) == pattern_to_json(b), f


def test_round_trip_keeps_flags_order_and_extra_keys(tmp_path):
    d = spec()
    d["parameters"] = {"length": {"type": "length", "range": [0.5, 1.5], "value": 1}}
    p = pattern_from_dict(d)
    assert p.stitches[1].right_wrong and not p.stitches[0].right_wrong
    assert p.panel_order == ["back", "front"]
    out = json.loads(pattern_to_json(p))
    assert out["parameters"] == d["parameters"]
    assert out["pattern"]["stitches"][1][2] == "right_wrong"
    assert list(out["pattern"]["panels"]) == ["front", "back"]


def test_absolute_curvature_coordinates_convert_to_relative():
    rel = pattern_from_dict(spec())
    d = spec()
    d["properties"]["curvature_coords"] = "absolute"
    # absolute control points of the same curves, in panel coordinates
    e = d["pattern"]["panels"]["front"]["edges"]
    s, t = np.array([40.0, 0.0]), np.array([40.0, 50.0])
    ev = t - s
    perp = np.array([-ev[1], ev[0]])
    e[1]["curvature"]["params"] = [list(s + 0.5 * ev + 0.1 * perp)]
    s, t = np.array([0.0, 50.0]), np.array([0.0, 0.0])
    ev = t - s
    perp = np.array([-ev[1], ev[0]])
    e[3]["curvature"]["params"] = [list(s + 0.3 * ev + 0.1 * perp), list(s + 0.7 * ev - 0.1 * perp)]
    ab = pattern_from_dict(d)
    assert isclose_pattern(rel, ab, tol=1e-9)


def test_legacy_bare_list_curvature_and_units_in_meter():
    d = spec()
    d["properties"]["units_in_meter"] = 300       # 1 unit = 1/3 cm
    d["pattern"]["panels"]["front"]["edges"][1]["curvature"] = [0.5, 0.1]
    p = pattern_from_dict(d)
    ref = pattern_from_dict(spec())
    f, g = p.panels["front"], ref.panels["front"]
    assert np.allclose(f.vertices, g.vertices / 3.0)
    assert np.allclose(f.translation, g.translation / 3.0)
    assert f.edges[1].kind == "quadratic" and f.edges[1].params == [[0.5, 0.1]]
    assert f.edges[2].params[0] == pytest.approx(10.0)     # circle radius scales with units


def test_legacy_template_file(legacy_dir):
    p = load_pattern(legacy_dir / "skirt_2_panels.json")
    assert set(p.panels) == {"front", "back"} and len(p.stitches) == 4
    assert "parameters" in p.extra and p.extra["parameters"]


def test_missing_panel_order_uses_garmentcode_sort(garmentcode_assets):
    p = load_pattern(garmentcode_assets / "specs" / "hoody_mean_specification.json")
    assert not p.panel_order_given and sorted(p.panel_order) == sorted(p.panels)


# ---------------------------------------------------------------------------------- bad input

BAD = [
    ("truncated", lambda: json.dumps(SQUARE)[:300], "invalid JSON", "line 1"),
    ("invalid", lambda: "{'pattern': }", "invalid JSON", "line 1, column 2"),
    ("empty", lambda: "", "empty file", None),
    ("no pattern", lambda: {"properties": {}}, "missing 'pattern'", None),
    ("no panels", lambda: {"pattern": {"stitches": []}}, "missing 'pattern.panels'", "pattern"),
    ("unknown curvature", lambda: spec(pattern__panels__front__edges__1__curvature={"type": "spline", "params": []}),
     "unknown curvature type 'spline'", "panels.front.edges[1].curvature"),
    ("nan vertex", lambda: json.dumps(spec()).replace("[40, 50]", "[NaN, 50]", 1),
     "NaN or infinite", "panels.front.vertices"),
    ("inf translation", lambda: json.dumps(spec()).replace("[0, 100, 20]", "[0, Infinity, 20]"),
     "NaN or infinite", "panels.front.translation"),
    ("nan control point", lambda: json.dumps(spec()).replace("[0.5, 0.1]", "[NaN, 0.1]"),
     "NaN or infinite", "panels.front.edges[1].curvature.params[0]"),
    ("endpoint range", lambda: spec(pattern__panels__front__edges__2__endpoints=[2, 7]),
     "endpoint index out of range: [2, 7]", "panels.front.edges[2]"),
    ("loop open", lambda: spec(pattern__panels__back__edges__2__endpoints=[2, 1]),
     "edge loop does not close", "panels.back.edges[2]"),
    ("zero length", lambda: spec(pattern__panels__back__vertices=[[0, 0], [40, 0], [40, 0], [0, 50]]),
     "zero-length edge", "panels.back.edges[1]"),
    ("stitch panel", lambda: spec(pattern__stitches__0__1={"panel": "sleeve", "edge": 0}),
     "missing panel 'sleeve'", "stitches[0]"),
    ("stitch edge", lambda: spec(pattern__stitches__0__1={"panel": "back", "edge": 9}),
     "missing edge 9 of panel 'back'", "stitches[0]"),
    ("edge twice", lambda: spec(pattern__stitches__1__0={"panel": "front", "edge": 1}),
     "edge 1 of panel 'front' is used by stitches 0 and 1", "stitches[1]"),
    ("negative radius", lambda: spec(pattern__panels__front__edges__2__curvature={"type": "circle", "params": [-3, False, True]}),
     "radius must be positive", "panels.front.edges[2].curvature"),
    ("zero area", lambda: spec(pattern__panels__back__vertices=[[0, 0], [40, 0], [80, 0], [20, 0]]),
     "zero area", "panels.back"),
]


@pytest.mark.parametrize("make", [
    lambda: spec(pattern__panels__back__vertices=[[0, 0], [40, 50], [40, 0], [0, 30]]),
    lambda: spec(pattern__panels__back__edges__0={
        "endpoints": [0, 1], "curvature": {"type": "quadratic", "params": [[0.5, 3.0]]}}),
], ids=["straight edges crossing", "curve crossing its panel"])
def test_a_self_crossing_outline_is_a_warning_naming_the_panel(tmp_path, make):
    from gcdts.pattern.validate import check_pattern
    pattern = load_pattern(write(tmp_path, make()))     # loads: GCD's own data has a few
    found = [i for i in check_pattern(pattern) if "crosses itself" in i.message]
    assert [(i.severity, i.location) for i in found] == [("warning", "panels.back")]
    assert not [i for i in check_pattern(load_pattern(write(tmp_path, spec(), "ok_specification.json")))
                if "crosses itself" in i.message]


@pytest.mark.parametrize("name,make,message,location", BAD, ids=[b[0] for b in BAD])
def test_bad_input_names_file_and_location(tmp_path, name, make, message, location):
    path = write(tmp_path, make())
    with pytest.raises(PatternError) as info:
        load_pattern(path)
    err = info.value
    assert message in err.message
    assert err.file == str(path)
    if location:
        assert err.location is not None and err.location.startswith(location)
    assert str(path) in str(err)


def test_small_circle_radius_is_corrected_with_warning(tmp_path):
    d = spec(pattern__panels__front__edges__2__curvature={"type": "circle", "params": [5, False, True]})
    p = load_pattern(write(tmp_path, d))
    assert any("smaller than half the chord" in w and "edges[2]" in w for w in p.warnings)
    batch, rows = pattern_edges(p)
    i = rows.index(("front", 2))
    # corrected to a half circle over the 40 cm chord: length π·20
    assert batch.lengths[i] == pytest.approx(np.pi * 20.0)


def test_unreadable_and_missing_files(tmp_path):
    with pytest.raises(PatternError, match="cannot read"):
        load_pattern(tmp_path / "nope_specification.json")
    p = tmp_path / "bin_specification.json"
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(PatternError):
        load_pattern(p)


# ------------------------------------------------------------------------------- real specs

def test_all_real_specs_load_validate_and_are_well_oriented(gcd_spec_files, garmentcode_assets, legacy_dir):
    files = list(gcd_spec_files) + sorted((garmentcode_assets / "specs").glob("*.json")) + \
        [legacy_dir / "skirt_2_panels.json"]
    assert len(gcd_spec_files) == 3036
    from gcdts.pattern import rotation_matrix
    for f in files:
        p = load_pattern(f)              # raises on any validation error
        batch, rows = pattern_edges(p)
        pts = batch.sample(50)
        # every panel loop closes: each edge ends where the next begins
        for name, panel in p.panels.items():
            idx = [i for i, r in enumerate(rows) if r[0] == name]
            ends, starts = pts[idx, -1], np.roll(pts[idx, 0], -1, axis=0)
            assert np.abs(ends - starts).max() < 1e-9, (f, name)
        areas = panel_areas(batch, rows)
        for name, panel in p.panels.items():
            a = areas[name]
            assert abs(a) > 1.0, (f, name)                     # positive after orientation
            n = rotation_matrix(panel.rotation) @ np.array([0, 0, np.sign(a)])
            assert n @ panel.translation >= 0, (f, name)       # outward normal points away
