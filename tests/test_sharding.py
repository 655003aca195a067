"""Job-array shards (--shard i/N) and staging folders shared by several machines."""

import os

import pytest

from gcdts.dataset import DatasetError, open_dataset, parse_shard, shard_of
from gcdts.dataset.store import staging_host
from gcdts.render.batch import clean_dead_staging, plan_run


def test_shards_partition_the_samples(gcd_sample_dirs, tmp_path):
    ds = open_dataset(tmp_path / "ds", create=True)
    root = gcd_sample_dirs[0].parent
    everything = {sid for sid, _ in plan_run(ds, [root]).todo}
    for n in (1, 2, 3, 7):
        parts = [{sid for sid, _ in plan_run(ds, [root], shard=(i, n)).todo} for i in range(n)]
        assert set().union(*parts) == everything
        assert sum(len(p) for p in parts) == len(everything)          # disjoint
    ids = [f"rand_{i:05d}" for i in range(3000)]
    counts = [sum(shard_of(i, 4) == k for i in ids) for k in range(4)]
    assert min(counts) > 650                                          # balanced


@pytest.mark.parametrize("bad", ["3", "2/2", "-1/4", "a/b", "1/0"])
def test_bad_shard_spec(bad):
    with pytest.raises(DatasetError):
        parse_shard(bad)


def test_cleaner_leaves_other_machines_staging(tmp_path):
    ds = open_dataset(tmp_path / "ds", create=True)
    stage = ds.root / ".staging"
    stage.mkdir()
    dead_pid = 2 ** 22 + 12345          # above Linux's default pid_max: never alive
    mine_dead = stage / f"s1.{dead_pid}.{staging_host()}-abcd"
    mine_alive = stage / f"s2.{os.getpid()}.{staging_host()}-abcd"
    other_host = stage / f"s3.{dead_pid}.some-other-node-abcd"
    for p in (mine_dead, mine_alive, other_host):
        p.mkdir()
    assert clean_dead_staging(ds) == 1
    assert not mine_dead.exists() and mine_alive.exists() and other_host.exists()
    with ds.staging("s4") as tmp:                    # new folders carry pid and host
        parts = tmp.name.rsplit(".", 2)
        assert parts[1] == str(os.getpid()) and parts[2].startswith(staging_host() + "-")


# ------------------------------------------------- --shard on every stage (one selection function)

def _check_partition(parts: list[list[str]], everything: list[str]) -> None:
    """Disjoint, complete, and balanced enough that no shard is idle on real ids."""
    assert sorted(i for p in parts for i in p) == sorted(everything)      # complete, disjoint
    assert all(len(set(p)) == len(p) for p in parts)


def _captured_jobs(monkeypatch):
    """Replace the drape/synth batch runner: record the job ids a command would run."""
    import gcdts.cli.drape as drape_cli
    seen: list[list[str]] = []

    def fake_run_jobs(jobs, base, out, **kw):
        seen.append([job_id for job_id, _ in jobs])
        return len(jobs), 0, 0
    monkeypatch.setattr(drape_cli, "run_jobs", fake_run_jobs)
    return seen


def test_synth_shards_partition_the_drawn_ids(monkeypatch, tmp_path):
    from click.testing import CliRunner

    from gcdts.cli import main
    from gcdts.drape.synth_job import sample_ids
    seen = _captured_jobs(monkeypatch)
    args = ["synth", "--n", "60", "--seed", "7", "--start", "5", "--out", str(tmp_path / "o")]
    for i in range(4):
        res = CliRunner().invoke(main, args + ["--shard", f"{i}/4"])
        assert res.exit_code == 0, res.output
        assert f"(shard {i}/4 of 60)" in res.output
    assert CliRunner().invoke(main, args + ["--shard", "1/4"]).exit_code == 0   # deterministic
    assert seen[4] == seen[1]
    _check_partition(seen[:4], sample_ids(60, 7, 5))
    assert all(seen[:4])
    res = CliRunner().invoke(main, args + ["--shard", "4/4"])
    assert res.exit_code == 2 and "need 0 <= i < N" in res.output


def test_drape_shards_partition_real_specs(monkeypatch, tmp_path, gcd_spec_files):
    from click.testing import CliRunner

    from gcdts.cli import main
    from gcdts.drape.job import find_jobs
    seen = _captured_jobs(monkeypatch)
    specs = str(gcd_spec_files[0].parent.parent)
    everything = [j.id for j in find_jobs([specs])]
    assert len(everything) > 1000
    for i in range(3):
        res = CliRunner().invoke(main, ["drape", specs, "--out", str(tmp_path / "o"),
                                        "--shard", f"{i}/3"])
        assert res.exit_code == 0, res.output
    _check_partition(seen, everything)
    assert min(map(len, seen)) > len(everything) / 3 * 0.85                # balanced
    # --limit takes the first N inputs, then the shard: the shards of a limited run cover it
    seen.clear()
    for i in range(3):
        CliRunner().invoke(main, ["drape", specs, "--out", str(tmp_path / "o"), "--limit", "50",
                                  "--shard", f"{i}/3"])
    _check_partition(seen, everything[:50])


def test_annotate_and_qa_shards(tmp_path, gcd_sample_dirs):
    """End to end on a small mock-rendered dataset: `annotate --shard i/2` annotates exactly
    shard i, the two cover the dataset; `qa --shard` checks and counts only its shard."""
    import json

    from click.testing import CliRunner

    from gcdts.cli import main
    from gcdts.dataset import Manifest, select_shard
    from gcdts.qa import run_qa
    from gcdts.testing.fake_render import fake_rendered_dataset
    ds = tmp_path / "ds"
    fake_rendered_dataset(gcd_sample_dirs, ds, size=32)
    ids = sorted(p.name for p in gcd_sample_dirs)
    parts = []
    for i in range(2):
        res = CliRunner().invoke(main, ["annotate", str(ds), "--shard", f"{i}/2"])
        assert res.exit_code == 0, res.output
        lines = [r for r in Manifest(ds / "manifest.jsonl").records() if r["stage"] == "annotate"]
        parts.append(sorted({r["id"] for r in lines} - {i for p in parts for i in p}))
        assert parts[-1] == select_shard(ids, (i, 2))
    _check_partition(parts, ids)
    # --garments mode: shards by folder name
    for i in range(2):
        res = CliRunner().invoke(main, ["annotate", "--garments", str(gcd_sample_dirs[0].parent),
                                        "--out", str(tmp_path / "g"), "--shard", f"{i}/2"])
        assert res.exit_code == 0, res.output
        assert f"{len(select_shard(ids, (i, 2)))} samples" in res.output
    assert sorted(p.name for p in (tmp_path / "g" / "samples").iterdir()) == ids
    # qa of shard 1 only (one run: the partition is the same function); one recorded failure
    # in each shard: the report counts its own only
    fails = {shard_of(f"rand_FAIL{k}", 2): f"rand_FAIL{k}" for k in range(20)}
    for sid in fails.values():
        Manifest(ds / "manifest.jsonl").append({"id": sid, "stage": "render", "status": "failed",
                                                "error": {"type": "X", "message": "boom"}})
    mine = select_shard(ids, (1, 2))
    res = run_qa(ds, workers=1, shard=(1, 2))
    assert res.out_dir == ds / "qa-shard-1-of-2"
    c = res.summary["counts"]
    assert c["samples_complete"] == c["samples_checked"] == len(mine)
    assert c["stages"]["annotate"]["done"] == len(mine)
    qa = json.loads((res.out_dir / "qa.json").read_text())
    flagged = {s["id"] for s in qa["samples"]}
    assert fails[1] in flagged and fails[0] not in flagged
    assert flagged <= set(mine) | {fails[1]}
    assert c["stages"]["render"] == {"done": len(mine), "failed": 1}
