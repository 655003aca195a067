"""The bad-input corpus (gcdts/testing/bad_inputs.py): every broken garment, body, texture,
template and dataset through every command it applies to. Each case must exit non-zero without a
traceback, name the broken file (and sample) and what is wrong, process the other samples of its
batch and change no input nor any sample written before.

Default run: the first command of each broken input (the cheapest one that runs a whole batch);
its other commands are ``slow`` (QA renders report plots: ~10 s a case), Cycles ones ``blender``.
``tools/bench_reliability.py`` runs them all."""

from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import REPO, SHARED_DATA
from gcdts.testing import bad_inputs as bi
from gcdts.testing.bad_inputs import BAD_INPUTS, CASES, BadInput, Case, Prepared, Workspace, run_case


def _params():
    seen, out = set(), []
    for c in CASES:
        marks = []
        if c.needs_blender:
            marks.append(pytest.mark.blender)
        elif c.input.name in seen:
            marks.append(pytest.mark.slow)
        if c.known_failure:
            marks.append(pytest.mark.xfail(reason=c.known_failure, strict=True))
        seen.add(c.input.name)
        out.append(pytest.param(c, id=c.id, marks=marks))
    return out


@pytest.fixture(scope="module")
def ws(tmp_path_factory, gcd_sample_dirs) -> Workspace:
    return Workspace(tmp_path_factory.mktemp("bad_inputs"), SHARED_DATA)


def test_the_corpus_covers_every_kind_of_input():
    kinds = {b.name.split("/")[0] for b in BAD_INPUTS}
    assert kinds == {"garment", "body", "texture", "template", "dataset"}
    assert len(BAD_INPUTS) >= 20
    assert len({b.name for b in BAD_INPUTS}) == len(BAD_INPUTS)
    commands = {c.command for c in CASES}
    assert commands >= {"validate", "inspect", "annotate", "render", "qa", "export",
                        "check-dataset", "train"}


@pytest.mark.parametrize("case", _params())
def test_bad_input_fails_alone_and_clearly(case: Case, ws: Workspace):
    out = run_case(case, ws)
    assert out.ok, "\n".join(out.problems) + "\n--- output:\n" + out.output


# ------------------------------------------------------------------- the runner catches defects

def _unbroken(ws, where, command):
    """A 'broken' input that is not broken: the runner must say so."""
    garments, bad = ws.garments(where)
    return Prepared("gcdts", ["inspect", str(bad)], bad / f"{bi.BAD}_specification.json",
                    bi.BAD, [], ["invalid json"], None, {})


def _clobber(ds):
    """Breaks dataset.json as a case should, and also rewrites a good sample's file."""
    victim = ds / "samples" / bi.GOOD[0] / "annotation.json"
    victim.write_text(victim.read_text() + " ")
    return bi._ds_json_truncated(ds)


def test_the_runner_reports_a_command_that_accepts_the_input(ws):
    out = run_case(Case(BadInput("garment/unbroken", "nothing", _unbroken, ("inspect",)),
                        "inspect"), ws)
    assert not out.ok
    assert "exit status 0" in out.problems
    assert "the message does not say 'invalid json'" in out.problems


def test_the_runner_reports_a_changed_sample(ws):
    out = run_case(Case(BadInput("dataset/clobber", "a rewritten good sample",
                                 bi.dataset_breaker(_clobber), ("export",)), "export"), ws)
    assert not out.ok
    assert [p for p in out.problems if p.startswith("changed: ") and "annotation.json" in p]


def test_the_real_cli_names_a_torn_manifest_line(ws, tmp_path):
    """The warning for a non-JSON manifest line reaches a real terminal (stderr of the CLI
    process, no logging configured), not only the in-process runner's log capture."""
    ds = ws.dataset(tmp_path)
    bad_file, _, expect, _ = bi._manifest_line_not_json(ds)
    r = subprocess.run([sys.executable, "-m", "gcdts", "export", str(ds), "--layout",
                        "reweaver-reference", "--out", str(tmp_path / "exp"), "--split", "all"],
                       capture_output=True, text=True, cwd=REPO, timeout=120)
    assert r.returncode == 1
    err = r.stderr.lower()
    assert "manifest.jsonl" in err and expect[0] in err, r.stderr


def test_the_runner_reports_a_traceback(ws, monkeypatch):
    """A command that crashes (here: inspect's reader raising a bare RuntimeError) is a crash,
    not a clear error."""
    import gcdts.describe

    def boom(path):
        raise RuntimeError("unexpected")
    monkeypatch.setattr(gcdts.describe, "describe_path", boom)
    case = next(c for c in CASES if c.id == "garment/spec_truncated:inspect")
    out = run_case(case, ws)
    assert not out.ok
    assert any(p.startswith("crashed: RuntimeError: unexpected") for p in out.problems)


def test_an_obj_without_faces_is_an_error_naming_it(tmp_path):
    from gcdts.errors import MeshError
    from gcdts.io import read_obj
    p = tmp_path / "points.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(MeshError, match="no faces") as err:
        read_obj(p)
    assert err.value.file == str(p)
