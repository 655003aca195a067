"""Reproducible installs and honest tooling: ``constraints.txt`` pins every dependency inside
pyproject's bounds and ``make install`` uses it; ``make bench`` runs every benchmark with
arguments its parser accepts (it used to exit 2 at ``bench_drape.py``, which needs a
subcommand)."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.utils import canonicalize_name

REPO = Path(__file__).resolve().parents[1]


def _recipe(target: str) -> list[str]:
    """The command lines of a Makefile target's recipe (tab-indented lines after ``target:``)."""
    lines = (REPO / "Makefile").read_text().splitlines()
    start = next(i for i, ln in enumerate(lines) if re.match(rf"^{re.escape(target)}:", ln))
    out = []
    for ln in lines[start + 1:]:
        if not ln.startswith("\t"):
            break
        out.append(ln.strip())
    return out


def _pins() -> dict[str, str]:
    pins = {}
    for ln in (REPO / "constraints.txt").read_text().splitlines():
        ln = ln.split("#", 1)[0].strip()
        if ln:
            name, _, version = ln.partition("==")
            assert version, f"constraints.txt: {ln!r} is not an exact pin"
            pins[canonicalize_name(name)] = version
    return pins


def _requirements() -> list[Requirement]:
    """Every requirement ``pip install -e '.[all]'`` resolves from pyproject.toml."""
    proj = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    extras = proj["optional-dependencies"]
    reqs = [Requirement(r) for r in proj["dependencies"]]
    todo, seen = ["all"], set()
    while todo:
        e = todo.pop()
        if e in seen:
            continue
        seen.add(e)
        for r in map(Requirement, extras[e]):
            if canonicalize_name(r.name) == canonicalize_name(proj["name"]):
                todo += sorted(r.extras)
            else:
                reqs.append(r)
    return reqs


def test_constraints_pin_every_dependency_inside_pyprojects_bounds():
    pins = _pins()
    reqs = _requirements()
    assert len(reqs) >= 10
    for r in reqs:
        name = canonicalize_name(r.name)
        assert name in pins, f"{r.name} is not pinned in constraints.txt"
        assert r.specifier.contains(pins[name], prereleases=True), (str(r), pins[name])
    # a known API break is bounded: the code is written for OpenImageIO 3
    oiio = next(r for r in reqs if canonicalize_name(r.name) == "openimageio")
    assert not oiio.specifier.contains("2.5.0") and not oiio.specifier.contains("4.0.0"), oiio
    assert "mapbox-earcut" not in {canonicalize_name(r.name) for r in reqs}   # never imported


def test_make_install_passes_the_constraints_to_every_pip_install():
    installs = [c for c in _recipe("$(STAMP)") if "pip install" in c]
    assert len(installs) >= 3
    for cmd in installs:
        assert "-c $(CONSTRAINTS)" in cmd, cmd
    assert re.search(r"^CONSTRAINTS\s*:?=\s*constraints\.txt\s*$", (REPO / "Makefile").read_text(), re.M)


def test_the_installed_environment_is_the_pinned_one():
    """What the tests run on is what constraints.txt says (torch's local ``+cpu`` tag allowed)."""
    wrong = []
    for name, version in _pins().items():
        try:
            have = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue                     # pip / setuptools of another interpreter, say
        if not SpecifierSet(f"=={version}").contains(have, prereleases=True):
            wrong.append(f"{name} {have} (pinned {version})")
    assert not wrong, wrong


_PARSE_ONLY = """
import argparse, runpy, sys
parse = argparse.ArgumentParser.parse_args
def parse_only(self, *a, **k):
    ns = parse(self, *a, **k)        # exits 2 on a bad or missing argument, as `make bench` would
    print("PARSED", sorted(vars(ns)))
    raise SystemExit(0)
argparse.ArgumentParser.parse_args = parse_only
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def _bench_lines():
    lines = [c for c in _recipe("bench") if "tools/bench_" in c]
    return [c.split("tools/", 1)[1] for c in lines]


def test_make_bench_runs_every_benchmark():
    ran = {c.split()[0] for c in _bench_lines()}
    assert ran == {p.name for p in (REPO / "tools").glob("bench_*.py")}


@pytest.mark.parametrize("line", _bench_lines(), ids=lambda c: c.split()[0])
def test_each_make_bench_line_parses_its_arguments(line, tmp_path):
    """Run each benchmark's own argument parser on the Makefile's arguments (and nothing else):
    exit 0 and the parsed names printed, where ``bench_drape.py`` alone would exit 2."""
    script, *args = line.replace("$(BENCH_OUT)", str(tmp_path)).split()
    res = subprocess.run([sys.executable, "-c", _PARSE_ONLY, str(REPO / "tools" / script), *args],
                         capture_output=True, text=True, cwd=REPO, timeout=300)
    assert res.returncode == 0 and "PARSED" in res.stdout, res.stdout + res.stderr
    if script == "bench_drape.py":
        bare = subprocess.run([sys.executable, "-c", _PARSE_ONLY, str(REPO / "tools" / script)],
                              capture_output=True, text=True, cwd=REPO, timeout=300)
        assert bare.returncode == 2       # the defect this guards against: no subcommand


def test_readme_pictures_exist_and_are_small():
    """The README shows committed pictures (the demo's), each under 300 KB."""
    import re
    readme = (REPO / "README.md").read_text()
    pics = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", readme)
    assert pics, "the README shows no picture"
    for rel in pics:
        path = REPO / rel
        assert path.is_file(), rel
        assert path.stat().st_size < 300 * 1024, (rel, path.stat().st_size)


def test_bench_drape_manifest_reports_the_late_self_collision_frames(tmp_path):
    """``bench_drape.py manifest`` on a run: the contact recipes' late frames are their frames
    past the first attempt's (whose settle they resume), split by passed and failed."""
    import json

    def att(recipe, frames, ok, self_x, seconds):
        return {"recipe": recipe, "frames": frames, "ok": ok, "self_crossings": self_x,
                "body_crossings": 0, "failure_kinds": [] if ok else ["settle"],
                "seconds": seconds}

    q = {"body_crossings": 0, "self_crossings": 9, "median_body_cm": 1.0,
         "stretch_ok_fraction": 0.97, "failure_kinds": []}
    recs = [
        {"id": "a", "status": "done", "time": 1.0, "seconds": {"total": 50.0}, "n_vertices": 10,
         "quality": q, "solver": {"recipe": "coarse-vbd",
                                  "attempts": [att("coarse-vbd", 120, True, 9, 50.0)]}},
        {"id": "b", "status": "done", "time": 2.0, "seconds": {"total": 90.0}, "n_vertices": 20,
         "quality": q, "solver": {"recipe": "contact-vbd",
                                  "attempts": [att("coarse-vbd", 130, False, 900, 40.0),
                                               att("contact-vbd", 207, True, 9, 50.0)]}},
        {"id": "c", "status": "failed", "time": 3.0, "seconds": {"total": 300.0},
         "n_vertices": 30, "error": {"message": "quality gates missed: did not settle"},
         "quality": {**q, "failure_kinds": ["settle"]},
         "solver": {"attempts": [att("coarse-vbd", 100, False, 700, 30.0),
                                 att("contact-vbd", 300, False, 20, 270.0)]}},
    ]
    (tmp_path / "manifest.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    res = subprocess.run([sys.executable, str(REPO / "tools" / "bench_drape.py"), "manifest",
                          str(tmp_path)], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "3 garments, 2 passed" in out
    assert "| b | 900 | 9 | 0 | True | [] | 50.0 | 40.0 | 77 |" in out
    assert "contact-vbd passed (1): late frames p10 / median / p90 / max 77 / 77 / 77 / 77; 50 s" in out
    assert "contact-vbd failed (1): late frames p10 / median / p90 / max 200 / 200 / 200 / 200; 270 s" in out


def test_bench_drape_variants_refuses_a_field_of_the_shared_coarse_stage():
    """``bench_drape.py variants`` simulates the coarse VBD stage once per design for every
    variant: a variant setting a field that stage reads would be timed and compared on a coarse
    drape it did not make, so it is refused before anything is draped; a bad NAME:K=V too."""
    tool = [sys.executable, str(REPO / "tools" / "bench_drape.py"), "variants", "no-such-design"]
    res = subprocess.run([*tool, "--variant", "now:", "--variant", "vbd6:vbd_iterations=6"],
                         capture_output=True, text=True, cwd=REPO, timeout=300)
    assert res.returncode != 0 and "vbd_iterations would change the shared coarse stage" in res.stderr
    res = subprocess.run([*tool, "--variant", "settle_substeps=2"], capture_output=True,
                         text=True, cwd=REPO, timeout=300)
    assert res.returncode != 0 and "expected NAME:K=V" in res.stderr
    sys.path.insert(0, str(REPO / "tools"))
    try:
        import bench_drape
        assert bench_drape._parse_variant("before:settle_substeps=0,late_broadphase_every=1") == \
            ("before", {"settle_substeps": 0, "late_broadphase_every": 1})
        assert bench_drape._parse_variant("now:") == ("now", {})
    finally:
        sys.path.remove(str(REPO / "tools"))


def test_bench_drape_vbd_prints_both_bending_paths():
    """``bench_drape.py vbd`` on a GCD design: one row with our bending beside Newton's (their
    force difference at float precision, both substep timings); ``--no-stage`` skips the
    whole coarse stages."""
    spec = REPO.parent / "shared" / "data" / "gcd" / "specs" / "rand_BNWSZNFQ6F"
    res = subprocess.run([sys.executable, str(REPO / "tools" / "bench_drape.py"), "vbd", str(spec),
                          "--substeps", "2", "--no-stage"],
                         capture_output=True, text=True, cwd=REPO, timeout=600)
    assert res.returncode == 0, res.stderr
    row = [line for line in res.stdout.splitlines() if line.startswith("| rand_BNWSZNFQ6F |")]
    assert len(row) == 1
    cells = [c.strip() for c in row[0].strip("|").split("|")]
    force, hessian = (float(x) for x in cells[2].split(" / "))
    assert force < 1e-5 and hessian < 1e-5
    own, newton = (float(x) for x in cells[3].split(" / "))
    assert own > 0 and newton > 0
    assert "ratio own / newton, median over 1" in res.stdout

