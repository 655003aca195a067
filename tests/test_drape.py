"""Draping end to end with Newton's cloth solvers (CPU): a small garment drapes within the quality
gates and reads back through gcdts.gcd and gcdts.annotate; missed gates are failed samples;
reruns skip finished work. The fidelity run on GCD's own samples is `slow`."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import EXAMPLES, GC_ASSETS

SKIRT = EXAMPLES / "skirt_2panel_specification.json"
# A small real GCD design (2,034 box-mesh vertices, ~30 s) that passes every gate on mean_all.
SMALL_GCD = "rand_10XSDFMD58"


def _manifest(out):
    return [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def mean_all(garmentcode_assets):
    return garmentcode_assets / "bodies" / "mean_all.obj"


@pytest.fixture(scope="module")
def small_spec(gcd_spec_files):
    (spec,) = [p for p in gcd_spec_files if p.parent.name == SMALL_GCD]
    return spec.parent


@pytest.fixture(scope="module")
def draped_skirt(tmp_path_factory, small_spec, garmentcode_assets):
    """A small GCD spec draped by `gcdts drape` on mean_all found by `--body auto`."""
    from gcdts.cli import main
    out = tmp_path_factory.mktemp("drape")
    res = CliRunner().invoke(main, ["drape", str(small_spec), "--body-dir",
                                    str(garmentcode_assets / "bodies"), "--out", str(out)])
    return out, res


def test_small_garment_drapes_within_the_gates(draped_skirt):
    from gcdts.drape import metrics
    out, res = draped_skirt
    assert res.exit_code == 0, res.output
    (rec,) = _manifest(out)
    assert rec["status"] == "done" and rec["stage"] == "drape"
    q = rec["quality"]
    assert q["ok"] and q["failures"] == []
    assert q["seam_gap_cm"] < metrics.MAX_SEAM_GAP_CM
    assert q["inside_fraction"] < metrics.MAX_INSIDE_FRACTION
    assert q["stretch_ok_fraction"] >= metrics.MIN_STRETCH_OK
    assert q["body_crossings"] <= metrics.MAX_BODY_CROSSINGS
    assert q["self_crossings"] <= metrics.MAX_SELF_CROSSINGS
    assert q["median_body_cm"] > 0      # recorded (no gate)
    sid = rec["id"]
    assert rec["body_note"] == "body mean_all"
    assert set(rec["files"]) == {f"{sid}_specification.json", f"{sid}_boxmesh.ply",
                                 f"{sid}_sim.ply", f"{sid}_sim_segmentation.txt",
                                 f"{sid}_body_measurements.yaml", "mean_all.obj",
                                 "body_meta.json"}
    # the first recipe: VBD on a 3 cm mesh, carried to the full mesh and settled with Style3D
    solver = rec["solver"]
    assert solver["recipe"] == "coarse-vbd" and solver["attempts"][0]["ok"]
    assert solver["coarse"]["spacing_cm"] == 3.0 and solver["coarse"]["frames"] > 0
    assert 0 < solver["coarse"]["n_vertices"] < solver["n_vertices"] / 4


def test_drape_output_reads_back_and_annotates(draped_skirt):
    from gcdts.annotate import AnnotationParams, annotate, read_gcd_folder
    from gcdts.drape.metrics import BodySDF, measure
    from gcdts.gcd import read_sample
    from gcdts.gcd.body import find_body_mesh, read_body
    from gcdts.gcd.check import check_sample
    out, _ = draped_skirt
    folder = next((out / "samples").iterdir())
    s = read_sample(folder)
    assert check_sample(s).issues == []
    sim = s.sim_vertices
    # the sim mesh moved (draped), keeps the box mesh's indexing, and lies in the body's frame
    assert np.median(np.linalg.norm(sim - s.box_vertices, axis=1)) > 1.0
    path, _ = find_body_mesh(folder, s.measurements)
    assert path is not None and path.name == "mean_all.obj"
    body = read_body(path)
    q = measure(sim, s.faces, s.uv2d, s.orig_id, s.n_stitch_vertices,
                BodySDF(body.vertices, body.faces), 0.0)
    assert q.ok, q.failures          # the gates hold on the file as written (float32)
    ann = annotate(read_gcd_folder(folder), AnnotationParams())
    assert ann.arrays["patch_points"].shape[0] == len(s.panel_names)


def test_rerun_skips_finished_samples(draped_skirt, small_spec, garmentcode_assets):
    from gcdts.cli import main
    out, _ = draped_skirt
    res = CliRunner().invoke(main, ["drape", str(small_spec), "--body-dir",
                                    str(garmentcode_assets / "bodies"), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "1 skipped" in res.output
    assert len(_manifest(out)) == 1


def test_missed_gates_are_failed_samples(tmp_path, mean_all):
    """Two frames of simulation leave the skirt in its box-mesh placement, off the body and
    moving: the sample fails with the reasons, nothing lands in samples/, exit code 1."""
    from gcdts.cli import main
    res = CliRunner().invoke(main, ["drape", str(SKIRT), "--body", str(mean_all), "--out",
                                    str(tmp_path), "--max-frames", "2",
                                    "--solver-set", "settle_frames=2"])
    assert res.exit_code == 1
    (rec,) = _manifest(tmp_path)
    assert rec["status"] == "failed" and rec["error"]["type"] == "DrapeError"
    assert "did not settle" in rec["error"]["message"]
    assert "GCD's static rule needs under 1.5%" in rec["error"]["message"]
    assert "settle" in rec["quality"]["failure_kinds"]
    assert rec["quality"]["ok"] is False and rec["quality"]["failures"]
    assert not (tmp_path / "samples").exists() or not any((tmp_path / "samples").iterdir())


def test_solver_options_are_typed_and_checked(tmp_path):
    """--solver-set values take the NewtonConfig field's type; unknown names, bad values and
    unknown recipes are usage errors (exit 2) that name the problem."""
    import click

    from gcdts.cli import main
    from gcdts.cli.drape import parse_solver_set
    got = parse_solver_set(["solver=vbd", "floor=true", "sew_frames=12", "friction=0.02"])
    assert got == {"solver": "vbd", "floor": True, "sew_frames": 12, "friction": 0.02}
    assert parse_solver_set(["floor=0"]) == {"floor": False}
    for bad in ["floor=maybe", "sew_frames=1.5", "nonsense=1", "friction"]:
        with pytest.raises(click.BadParameter):
            parse_solver_set([bad])
    res = CliRunner().invoke(main, ["drape", str(SKIRT), "--body", str(SKIRT), "--out",
                                    str(tmp_path), "--recipes", "staged,vbd2"])
    assert res.exit_code == 2 and "unknown drape recipe(s) vbd2" in res.output


def test_auto_body_needs_a_body_folder(tmp_path):
    """`--body auto` on a bare spec resolves mean_all through --body-dir, and says so when it
    cannot find it (a failed sample, not a crash)."""
    from gcdts.drape.job import find_jobs, resolve_body
    from gcdts.errors import SampleError
    from gcdts.pattern import load_pattern
    (job,) = find_jobs([SKIRT])
    pattern = load_pattern(SKIRT)
    with pytest.raises(SampleError, match="mean_all not found"):
        resolve_body(job, pattern, "auto", [])
    if (GC_ASSETS / "bodies").is_dir():
        body, body_id, _ = resolve_body(job, pattern, "auto", [str(GC_ASSETS / "bodies")])
        assert body_id == "mean_all" and body.path.name == "mean_all.obj"


def test_gcd_folder_with_the_other_pose_drapes_on_its_reposed_body(gcd_sample_dirs,
                                                                    garmentcode_assets, tmp_path):
    """rand_ZQFHURJ27G names 02540_straight but holds 02540_apart.obj: `gcdts drape` resolves the
    reposed straight body (GCD's own sim lies outside it), and the sample it writes carries that
    mesh under the name asked for, so reading the output back finds it without substitution."""
    from gcdts.drape.boxmesh import box_mesh_from_sample
    from gcdts.drape.job import find_jobs, resolve_body
    from gcdts.drape.writer import write_gcd_sample
    from gcdts.gcd import find_body_mesh, read_body, read_sample
    from gcdts.pattern import load_pattern
    folder = next(d for d in gcd_sample_dirs if d.name == "rand_ZQFHURJ27G")
    (job,) = find_jobs([folder])
    body, body_id, note = resolve_body(job, load_pattern(job.spec), "auto",
                                       [str(garmentcode_assets / "bodies")])
    assert body_id == "02540_straight" and "reposed apart → straight" in note
    assert body.path.name == "02540_apart.obj"
    s = read_sample(folder)
    out = tmp_path / s.name
    out.mkdir()
    write_gcd_sample(out, s.name, box_mesh_from_sample(s), s.sim_vertices,
                     measurements=s.measurements, body_id=body_id, body_obj=body)
    path, found = find_body_mesh(out, read_sample(out).measurements)
    assert path == out / "02540_straight.obj" and "not found" not in found
    back = read_body(path)
    assert np.allclose(back.vertices, body.vertices, atol=1e-4)
    assert np.array_equal(back.faces, body.faces)


def test_pants_use_the_legs_apart_body(gcd_spec_files, garmentcode_assets):
    from gcdts.drape.job import _job_for_spec, resolve_body
    from gcdts.pattern import load_pattern
    import yaml
    for spec in gcd_spec_files[:200]:
        job = _job_for_spec(spec)
        design = yaml.safe_load(open(job.design_params))["design"]["meta"]["bottom"]["v"]
        if design == "Pants":
            _, body_id, _ = resolve_body(job, load_pattern(spec), "auto",
                                            [str(garmentcode_assets / "bodies")])
            assert body_id == "mean_all_apart"
            return
    pytest.skip("no pants among the first 200 GCD specs")


@pytest.mark.slow
@pytest.mark.parametrize("recipe", ["staged", "snap", "coarse-vbd", "limited-vbd", "soft-vbd",
                                    "hang-vbd"])
def test_fidelity_to_gcd_sims(gcd_sample_dirs, garmentcode_assets, recipe):
    """Drape GCD's own box meshes on their bodies with each recipe; compare with GCD's sims
    (docs/benchmarks.md has the table). Bounds sit just above the Chamfer measured, so a
    regression fails. Staged sewing is close on the three pants (0.49-1.20 cm) and far off on
    the gored dress rand_0AAY3NQH8J, whose flared skirt stays standing (15.2 cm; snap: 5.5);
    coarse-vbd is as close or closer on all five (0.43-0.83 cm on the pants, 1.64 and 3.22 cm
    on the dresses, draped on their reposed bodies). With strain limiting (limited-vbd) the
    pants stay as close (0.49-0.88 cm) though two of them then miss the stretch gate; soft-vbd
    brings the dresses closer (1.53 and 2.84 cm), and hang-vbd (its coarse stage run on until
    the skirts have folded in) brings the gored dress to 1.21 cm (1.53 on the tiered one): every
    sample within 2 cm with the best recipe. hang-vbd runs on the dresses only (6-8 min each;
    the pants never reach it in the default chain)."""
    bound = {"staged": {"rand_2CU0AIB2VI": 0.7, "rand_0YN1FIW5GU": 1.0, "rand_3MX8P0MTR6": 1.6,
                        "rand_0AAY3NQH8J": 16.0, "rand_ZQFHURJ27G": 5.0},
             "snap": {"rand_2CU0AIB2VI": 1.0, "rand_0YN1FIW5GU": 2.0, "rand_3MX8P0MTR6": 3.0,
                      "rand_0AAY3NQH8J": 6.0, "rand_ZQFHURJ27G": 6.0},
             "coarse-vbd": {"rand_2CU0AIB2VI": 0.6, "rand_0YN1FIW5GU": 0.9,
                            "rand_3MX8P0MTR6": 1.1, "rand_0AAY3NQH8J": 3.5,
                            "rand_ZQFHURJ27G": 1.9},
             "limited-vbd": {"rand_2CU0AIB2VI": 0.6, "rand_0YN1FIW5GU": 1.0,
                             "rand_3MX8P0MTR6": 1.0, "rand_0AAY3NQH8J": 3.5,
                             "rand_ZQFHURJ27G": 1.9},
             "soft-vbd": {"rand_2CU0AIB2VI": 0.6, "rand_0YN1FIW5GU": 1.0,
                          "rand_3MX8P0MTR6": 1.0, "rand_0AAY3NQH8J": 3.1,
                          "rand_ZQFHURJ27G": 1.8},
             "hang-vbd": {"rand_0AAY3NQH8J": 1.5, "rand_ZQFHURJ27G": 1.8}}[recipe]
    from gcdts.drape.boxmesh import box_mesh_from_sample
    from gcdts.drape.metrics import fidelity
    from gcdts.drape.newton_solver import NewtonConfig
    from gcdts.drape.pipeline import RECIPES, drape_box_mesh
    from gcdts.gcd import read_sample
    from gcdts.gcd.body import read_sample_body
    for d in gcd_sample_dirs:
        if d.name not in bound:
            continue
        s = read_sample(d)
        # the dresses' folders hold the _apart mesh of their _straight body: reposed
        body, _ = read_sample_body(d, s.measurements, [garmentcode_assets / "bodies"])
        r = drape_box_mesh(box_mesh_from_sample(s), body.vertices, body.faces,
                           config=NewtonConfig(**RECIPES[recipe]),
                           waist_level_cm=s.measurements["_waist_level"] + body.y_shift_cm)
        f = fidelity(r.vertices, s.sim_vertices)
        assert f["chamfer_cm"] < bound[d.name], (d.name, f)
        assert r.quality.inside_fraction < 0.01


@pytest.mark.slow
def test_strain_limiting_spreads_contact_stretch(gcd_spec_files, garmentcode_assets):
    """A fitted top with sleeves (rand_GEDWLHM0VX) whose sleeves the contact leaves stretched:
    limited-vbd (coarse-vbd with strain limiting) passes the stretch gate (measured 96.0%),
    coarse-vbd misses it (92.8%); every other gate met by both."""
    from gcdts.drape.boxmesh import build_box_mesh
    from gcdts.drape.newton_solver import NewtonConfig
    from gcdts.drape.pipeline import RECIPES, drape_box_mesh
    from gcdts.gcd.body import read_body
    from gcdts.pattern import load_pattern
    (spec,) = [p for p in gcd_spec_files if p.parent.name == "rand_GEDWLHM0VX"]
    body = read_body(garmentcode_assets / "bodies" / "mean_all.obj")
    box = build_box_mesh(load_pattern(spec), 1.0)
    got = {}
    for recipe in ("limited-vbd", "coarse-vbd"):
        r = drape_box_mesh(box, body.vertices, body.faces, config=NewtonConfig(**RECIPES[recipe]))
        got[recipe] = r.quality
        assert all("edges within" in f for f in r.failures), r.failures
    assert got["limited-vbd"].ok and got["limited-vbd"].stretch_ok_fraction >= 0.955
    assert got["coarse-vbd"].stretch_ok_fraction < 0.94


def test_find_jobs_ids_and_duplicates(tmp_path, gcd_sample_dirs):
    from gcdts.drape.job import find_jobs
    from gcdts.errors import GcdtsError
    jobs = find_jobs([gcd_sample_dirs[0].parent])
    assert [j.id for j in jobs] == sorted(d.name for d in gcd_sample_dirs)
    assert all(j.folder and j.measurements for j in jobs)       # GCD folders: own box mesh + body
    # the same id from two places would overwrite one sample with another: refused
    other = tmp_path / "x"
    other.mkdir()
    spec = next(gcd_sample_dirs[0].glob("*_specification.json"))
    (other / spec.name).write_bytes(spec.read_bytes())
    with pytest.raises(GcdtsError, match="sample id"):
        find_jobs([gcd_sample_dirs[0], other])


def test_synth_ids_are_stable():
    from gcdts.drape.synth_job import sample_ids
    assert sample_ids(3, 7) == ["synth_7_00000", "synth_7_00001", "synth_7_00002"]
    assert sample_ids(2, 7, start=5) == ["synth_7_00005", "synth_7_00006"]


@pytest.mark.slow
def test_synth_makes_a_gcd_folder(tmp_path):
    """`gcdts synth --n 1`: an Anny body and a built-in skirt, draped, read back by gcdts.gcd
    (minutes: builds the Anny model cache on first use)."""
    from gcdts.cli import main
    from gcdts.gcd import read_sample
    from gcdts.gcd.body import find_body_mesh
    from gcdts.gcd.check import check_sample
    res = CliRunner().invoke(main, ["synth", "--n", "1", "--seed", "3", "--family", "skirt",
                                    "--out", str(tmp_path)])
    (rec,) = _manifest(tmp_path)
    if res.exit_code != 0:
        pytest.fail(f"synth sample failed its gates: {rec.get('error')}")
    folder = tmp_path / "samples" / rec["id"]
    s = read_sample(folder)
    assert check_sample(s).issues == []
    path, _ = find_body_mesh(folder, s.measurements)
    assert path is not None and path.name.startswith("anny_")
    assert json.loads((folder / "body_meta.json").read_text())["source"] == "anny"
    assert (folder / f"{rec['id']}_design_params.yaml").is_file()
