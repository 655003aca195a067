"""`gcdts verify` and `gcdts merge`, on mock-rendered, annotated datasets of the five GCD samples
(no Blender): each defect verify exists to catch is built and seen caught; a dataset generated
in three shards and merged equals the one generated whole, byte for byte."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from gcdts.annotate.batch import Settings, annotate_dataset
from gcdts.cli import main
from gcdts.dataset import select_shard
from gcdts.dataset.verify import verify_dataset
from gcdts.testing.fake_render import fake_rendered_dataset

N_SHARDS = 3


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted((root / "samples").rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def datasets(tmp_path_factory, gcd_sample_dirs):
    """(whole, [shard 0, 1, 2]): the same garments rendered and annotated in one dataset, and
    in three shard datasets (render and annotate of shard i into its own folder, as job-array
    tasks on separate disks would)."""
    base = tmp_path_factory.mktemp("vm")
    whole = base / "whole"
    fake_rendered_dataset(gcd_sample_dirs, whole, size=40, record_files=True)
    s, _ = annotate_dataset(whole, Settings(seed=3))
    assert not s.failed
    shards = []
    for i in range(N_SHARDS):
        root = base / f"shard{i}"
        mine = select_shard(gcd_sample_dirs, (i, N_SHARDS), key=lambda p: p.name)
        fake_rendered_dataset(mine, root, size=40, record_files=True)
        s, _ = annotate_dataset(root, Settings(seed=3), shard=(i, N_SHARDS))
        assert not s.failed and len(s.done) == len(mine)
        shards.append(root)
    return whole, shards


@pytest.fixture()
def clean(datasets, tmp_path) -> Path:
    root = tmp_path / "ds"
    shutil.copytree(datasets[0], root)
    return root


def _verify(root, *args):
    return CliRunner().invoke(main, ["verify", str(root), *args])


def _sample(root: Path, k: int = 0) -> tuple[str, Path]:
    sid = sorted(p.name for p in (root / "samples").iterdir())[k]
    return sid, root / "samples" / sid


def test_clean_dataset_passes(clean):
    res = _verify(clean)
    assert res.exit_code == 0, res.output
    assert "5 samples" in res.output and "OK" in res.output
    rep = verify_dataset(clean)
    assert rep.ok and rep.samples == 5 and rep.hashed >= rep.files   # every file's hash checked


def test_deleted_file(clean):
    sid, folder = _sample(clean)
    (folder / "views" / "left_depth.exr").unlink()
    res = _verify(clean)
    assert res.exit_code == 1
    line = next(ln for ln in res.output.splitlines() if ln.startswith("MISSING"))
    assert sid in line and "views/left_depth.exr" in line and "file missing" in line


def test_corrupt_byte_in_view_and_npz(clean):
    sid, folder = _sample(clean, 1)
    for rel in ("views/front.png", "annotation.npz", "views/back_depth.exr"):
        data = bytearray((folder / rel).read_bytes())
        data[len(data) // 2] ^= 0xFF
        (folder / rel).write_bytes(bytes(data))
    res = _verify(clean)
    assert res.exit_code == 1
    bad = [ln for ln in res.output.splitlines() if ln.startswith(f"HASH {sid}:")]
    assert any("views/front.png" in ln and "manifest.jsonl" in ln for ln in bad)
    assert any("annotation.npz" in ln and "npz_sha256" in ln for ln in bad)
    # a depth map is an annotation input too: annotation.json's sha256 of it no longer holds
    assert any("views/back_depth.exr" in ln and "annotation.json" in ln for ln in bad)
    assert any("views/back_depth.exr" in ln and "manifest.jsonl" in ln for ln in bad)
    # --no-hash does not read the bytes: presence only
    assert _verify(clean, "--no-hash").exit_code == 0


def _drop_lines(root: Path, keep) -> None:
    path = root / "manifest.jsonl"
    lines = [ln for ln in path.read_text().splitlines(keepends=True) if keep(json.loads(ln))]
    path.write_text("".join(lines))


def test_dropped_manifest_lines(clean):
    sid, _ = _sample(clean, 2)
    _drop_lines(clean, lambda r: not (r["id"] == sid and r["stage"] == "annotate"))
    res = _verify(clean)
    assert res.exit_code == 1
    stray = [ln for ln in res.output.splitlines() if ln.startswith(f"STRAY {sid}:")]
    assert {Path(ln.rsplit("[", 1)[1].rstrip("]")).name for ln in stray} == \
        {"annotation.npz", "annotation.json"}
    assert all("no manifest line lists" in ln for ln in stray)
    _drop_lines(clean, lambda r: r["id"] != sid)                      # every line of the sample
    res = _verify(clean)
    assert res.exit_code == 1
    assert f"STRAY {sid}: sample folder with no `done` line" in res.output


def test_stray_sample_folder_and_stray_file(clean):
    sid, folder = _sample(clean)
    shutil.copytree(folder, clean / "samples" / "rand_NOTLISTED")
    (folder / "notes.txt").write_text("x")
    res = _verify(clean)
    assert res.exit_code == 1
    assert "STRAY rand_NOTLISTED: sample folder with no `done` line" in res.output
    assert f"STRAY {sid}: file no manifest line lists [{folder / 'notes.txt'}]" in res.output


def test_truncated_json(clean):
    sid, folder = _sample(clean, 3)
    for name in ("cameras.json", "annotation.json"):
        text = (folder / name).read_bytes()
        (folder / name).write_bytes(text[: len(text) // 2])
    res = _verify(clean)
    assert res.exit_code == 1
    out = res.output
    assert f"INVALID {sid}: invalid JSON" in out and str(folder / "cameras.json") in out
    assert str(folder / "annotation.json") in out
    assert f"HASH {sid}: sha256 differs from the one manifest.jsonl records [{folder / 'cameras.json'}]" in out


def test_missing_sample_folder_and_splits(clean):
    sid, folder = _sample(clean, 4)
    shutil.rmtree(folder)
    res = _verify(clean)
    assert res.exit_code == 1
    assert f"MISSING {sid}: the manifest says done but the sample folder is missing" in res.output
    assert f"SPLITS {sid}: split" in res.output and "not complete in samples/" in res.output


def test_torn_last_line_is_a_note_and_not_a_dataset_is_exit_2(clean, tmp_path):
    with open(clean / "manifest.jsonl", "ab") as fh:
        fh.write(b'{"id": "rand_X", "stage": "ren')                 # a writer killed mid-line
    res = _verify(clean)
    assert res.exit_code == 0 and "torn line" in res.output
    (tmp_path / "empty").mkdir()
    res = _verify(tmp_path / "empty")
    assert res.exit_code == 2 and "no dataset.json" in res.output


# ------------------------------------------------------------------------------------- merge

def test_three_shards_merge_to_the_whole_dataset(datasets, tmp_path):
    whole, shards = datasets
    ids = [{p.name for p in (s / "samples").iterdir()} for s in shards]
    assert set().union(*ids) == {p.name for p in (whole / "samples").iterdir()}
    assert sum(map(len, ids)) == 5                                  # disjoint
    out = tmp_path / "merged"
    res = CliRunner().invoke(main, ["merge", str(out), *map(str, shards)])
    assert res.exit_code == 0, res.output
    assert "verify: 5 samples" in res.output and "OK" in res.output
    assert _files(out) == _files(whole)                               # byte for byte
    assert json.loads((out / "splits.json").read_text()) == \
        json.loads((whole / "splits.json").read_text())
    for stage in ("render", "annotate"):
        from gcdts.dataset import Manifest
        a = {i: r["files"] for i, r in Manifest(out / "manifest.jsonl").latest(stage).items()}
        b = {i: r["files"] for i, r in Manifest(whole / "manifest.jsonl").latest(stage).items()}
        assert a == b
    # same filesystem: hard links, so no second copy of the bytes
    sid = sorted(ids[0])[0]
    assert os.path.samefile(out / "samples" / sid / "annotation.npz",
                            shards[0] / "samples" / sid / "annotation.npz")
    # a rerun (e.g. after a kill) changes nothing and writes no manifest line twice
    n_lines = len((out / "manifest.jsonl").read_text().splitlines())
    res = CliRunner().invoke(main, ["merge", str(out), *map(str, shards)])
    assert res.exit_code == 0 and "merged 0 samples" in res.output and "5 already in OUT" in res.output
    assert len((out / "manifest.jsonl").read_text().splitlines()) == n_lines
    # --copy: separate files
    out2 = tmp_path / "copied"
    assert CliRunner().invoke(main, ["merge", "--copy", str(out2), *map(str, shards)]).exit_code == 0
    assert not os.path.samefile(out2 / "samples" / sid / "annotation.npz",
                                shards[0] / "samples" / sid / "annotation.npz")
    assert _files(out2) == _files(whole)


def test_merge_refuses_other_settings(datasets, tmp_path):
    _, shards = datasets
    other = tmp_path / "other"
    shutil.copytree(shards[1], other)
    info = json.loads((other / "dataset.json").read_text())
    info["config"]["annotate"]["seed"] = 4
    (other / "dataset.json").write_text(json.dumps(info))
    out = tmp_path / "merged"
    res = CliRunner().invoke(main, ["merge", str(out), str(shards[0]), str(other)])
    assert res.exit_code == 2
    assert "config.annotate.seed" in res.output
    assert str(shards[0]) in res.output and str(other) in res.output
    assert not out.exists()                                           # nothing written


def test_merge_duplicate_ids(datasets, tmp_path):
    whole, shards = datasets
    twin = tmp_path / "twin"
    shutil.copytree(shards[0], twin)
    out = tmp_path / "m1"                                 # identical copies: taken once
    res = CliRunner().invoke(main, ["merge", str(out), str(shards[0]), str(twin), str(shards[1])])
    assert res.exit_code == 0, res.output
    n0 = len(list((shards[0] / "samples").iterdir()))
    assert f"{n0} identical duplicates taken once" in res.output
    assert {p.name for p in (out / "samples").iterdir()} == \
        {p.name for s in shards[:2] for p in (s / "samples").iterdir()}
    sid, folder = _sample(twin)
    png = folder / "views" / "back.png"
    data = bytearray(png.read_bytes())
    data[-20] ^= 1
    png.write_bytes(bytes(data))
    out = tmp_path / "m2"
    res = CliRunner().invoke(main, ["merge", str(out), str(shards[0]), str(twin)])
    assert res.exit_code == 2
    assert f"sample {sid} is in {shards[0]} and {twin} with different content" in res.output
    assert "views/back.png differs" in res.output
    assert not out.exists()


def test_render_settings_compared_as_render_does():
    from gcdts.dataset.merge import config_mismatches

    def info(**settings):
        s = {"resolution": 518, "seed": 0, "texture_cache": "/node1/cache", **settings}
        return {"format_version": "1.0", "views": ["front", "back", "left", "right"],
                "config": {"render": {"settings": s, "templates": {"studio": {"k": 1}}}}}
    assert config_mismatches(info(), info(texture_cache="/node2/cache")) == []   # runtime only
    assert config_mismatches(info(), info(seed=1)) == ["config.render.settings.seed"]
    assert config_mismatches(info(), info(resolution=256)) == ["config.render.settings.resolution"]
    other = info()
    other["config"]["render"]["templates"]["studio"]["k"] = 2
    assert config_mismatches(info(), other) == ["config.render.templates (content)"]
    other = info()
    other["views"] = ["front", "back"]
    assert config_mismatches(info(), other) == ["views"]


def test_merge_refuses_bad_outs_and_a_changed_input_on_rerun(datasets, tmp_path):
    _, shards = datasets
    res = CliRunner().invoke(main, ["merge", str(shards[0]), str(shards[0]), str(shards[1])])
    assert res.exit_code == 2 and "OUT is (inside) an input dataset" in res.output
    before = sorted(p.name for p in (shards[0] / "samples").iterdir())
    res = CliRunner().invoke(main, ["merge", str(shards[0]), str(shards[1])])
    assert res.exit_code == 2 and "a dataset `gcdts merge` did not write" in res.output
    assert sorted(p.name for p in (shards[0] / "samples").iterdir()) == before
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "file.txt").write_text("x")
    res = CliRunner().invoke(main, ["merge", str(junk), str(shards[0])])
    assert res.exit_code == 2 and "is not empty and is not a dataset" in res.output
    src = tmp_path / "src"
    shutil.copytree(shards[0], src)
    out = tmp_path / "out"
    assert CliRunner().invoke(main, ["merge", "--copy", str(out), str(src)]).exit_code == 0
    sid, folder = _sample(src)
    (folder / "scene.json").write_text((folder / "scene.json").read_text() + " ")
    res = CliRunner().invoke(main, ["merge", str(out), str(src)])
    assert res.exit_code == 2
    assert f"sample {sid} is in OUT and in {src} with different content (scene.json differs)" in res.output


def test_truncated_stats_json(clean):
    (clean / "stats.json").write_text('{"mean": [0.5, 0.')
    res = _verify(clean)
    assert res.exit_code == 1 and "INVALID: invalid JSON" in res.output
    assert str(clean / "stats.json") in res.output


def test_hidden_folder_under_samples_is_stray(clean):
    (clean / "samples" / ".partial").mkdir()
    res = _verify(clean)
    assert res.exit_code == 1 and "STRAY .partial: not a sample folder" in res.output
