"""`gcdts plan`: its arithmetic on a small rates table, the table's checks, the committed
docs/rates.json, and tools/_rates.py (what the benchmarks' --record-rates call)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from gcdts.cli import main
from gcdts.dataset.plan import DEFAULT_RATES, STAGES, RatesError, load_rates, plan

REPO = Path(__file__).resolve().parents[1]

SMALL = {"stages": {
    "drape": {"cpu_seconds_per_sample": 100.0, "pass_rate": 0.5, "disk_mb_per_sample": 2.0},
    "render": {"cpu_seconds_per_sample": 10.0, "cores_per_task": 2, "disk_mb_per_sample": 1.0,
               "gpu_seconds_per_sample": 3.0},
    "annotate": {"cpu_seconds_per_sample": 1.0, "pass_rate": 0.8, "disk_mb_per_sample": 0.5},
    "qa": {"cpu_seconds_per_sample": 0.5, "disk_mb_per_sample": 0.0},
}}


def _write(tmp_path, doc) -> Path:
    p = tmp_path / "rates.json"
    p.write_text(json.dumps(doc))
    return p


def test_arithmetic_on_a_small_table(tmp_path):
    rates = load_rates(_write(tmp_path, SMALL))
    rows = {r.stage: r for r in plan(8, 4, rates=rates)}
    # 8 samples out of annotate (pass 0.8) need 10 annotate attempts, so 10 renders, and the
    # drape (pass 0.5) 10 / 0.5 = 20 attempts
    assert [rows[s].attempts for s in STAGES] == [20, 10, 10, 8]
    assert rows["drape"].cpu_hours == pytest.approx(20 * 100 / 3600)
    assert rows["drape"].wall_hours == pytest.approx(math.ceil(20 / 4) * 100 / 3600)
    # render: 2 cores per task → 2 tasks at once, each 10 / 2 = 5 s
    assert rows["render"].wall_hours == pytest.approx(math.ceil(10 / 2) * 5 / 3600)
    assert rows["render"].cpu_hours == pytest.approx(10 * 10 / 3600)
    assert rows["annotate"].wall_hours == pytest.approx(math.ceil(10 / 4) * 1 / 3600)
    assert rows["drape"].disk_gb == pytest.approx(8 * 2 / 1000)
    assert rows["render"].disk_gb == pytest.approx(8 * 1 / 1000)
    tot = rows["total"]
    assert tot.cpu_hours == pytest.approx(sum(rows[s].cpu_hours for s in STAGES))
    assert tot.wall_hours == pytest.approx(sum(rows[s].wall_hours for s in STAGES))
    assert tot.disk_gb == pytest.approx(8 * 3.5 / 1000)
    # one core: a 2-core task runs on it at the CPU rate
    one = {r.stage: r for r in plan(8, 1, rates=rates)}
    assert one["render"].wall_hours == pytest.approx(10 * 10 / 3600)
    # GPUs: the stage with a GPU rate moves to them and uses no CPU-hours
    g = {r.stage: r for r in plan(8, 4, gpus=3, rates=rates)}
    assert g["render"].on_gpu and g["render"].cpu_hours == 0
    assert g["render"].wall_hours == pytest.approx(math.ceil(10 / 3) * 3.0 / 3600)
    assert not g["drape"].on_gpu and g["drape"].wall_hours == rows["drape"].wall_hours
    # garments that come draped: no drape stage, pass rates of the others only
    nd = {r.stage: r for r in plan(8, 4, rates=rates, stages=["render", "annotate", "qa"])}
    assert "drape" not in nd and nd["render"].attempts == 10


def test_cli_prints_every_stage(tmp_path):
    p = _write(tmp_path, SMALL)
    res = CliRunner().invoke(main, ["plan", "--samples", "100000", "--cluster-cores", "512",
                                    "--rates", str(p)])
    assert res.exit_code == 0, res.output
    for stage in (*STAGES, "total"):
        assert f"| {stage} |" in res.output
    assert "| drape | 250,000 | 6,944.4 |" in res.output     # 1e5 / (0.5 × 0.8) × 100 s / 3600
    res = CliRunner().invoke(main, ["plan", "--samples", "10", "--cluster-cores", "4",
                                    "--rates", str(p), "--json"])
    doc = json.loads(res.output)
    assert [s["stage"] for s in doc["stages"]] == [*STAGES, "total"]


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d["stages"].pop("render"), "no rates for stage 'render'"),
    (lambda d: d["stages"]["qa"].pop("cpu_seconds_per_sample"), "stages.qa: missing cpu_seconds_per_sample"),
    (lambda d: d["stages"]["drape"].update(cpu_seconds_per_sample=-1), "stages.drape.cpu_seconds_per_sample must be > 0"),
    (lambda d: d["stages"]["drape"].update(pass_rate=1.5), "stages.drape.pass_rate must be > 0 and <= 1"),
    (lambda d: d["stages"]["render"].update(cores_per_task=0), "stages.render.cores_per_task must be an integer >= 1"),
    (lambda d: d["stages"]["annotate"].update(disk_mb_per_sample="big"), "stages.annotate.disk_mb_per_sample must be a number"),
    (lambda d: d["stages"]["annotate"].update(cpu_s=1), "stages.annotate: unknown key 'cpu_s'"),
])
def test_invalid_tables_are_refused_naming_file_and_key(tmp_path, mutate, message):
    doc = json.loads(json.dumps(SMALL))
    mutate(doc)
    p = _write(tmp_path, doc)
    with pytest.raises(RatesError) as exc:
        load_rates(p)
    assert message in str(exc.value) and str(p) in str(exc.value)
    res = CliRunner().invoke(main, ["plan", "--samples", "5", "--cluster-cores", "2", "--rates", str(p)])
    assert res.exit_code == 2 and message in res.output


def test_missing_and_unreadable_tables(tmp_path):
    res = CliRunner().invoke(main, ["plan", "--samples", "5", "--cluster-cores", "2",
                                    "--rates", str(tmp_path / "none.json")])
    assert res.exit_code == 2 and "rates table not found" in res.output and "none.json" in res.output
    (tmp_path / "bad.json").write_text('{"stages": {')
    with pytest.raises(RatesError, match="invalid JSON"):
        load_rates(tmp_path / "bad.json")
    with pytest.raises(RatesError, match="--cluster-cores >= 1"):
        plan(5, 0, rates=load_rates(_write(tmp_path, SMALL)))


def test_committed_table_is_valid_and_cites_its_sources():
    rates = load_rates(DEFAULT_RATES)
    doc = json.loads(DEFAULT_RATES.read_text())
    bench = (REPO / "docs" / "benchmarks.md").read_text()
    for stage in STAGES:
        rec = doc["stages"][stage]
        assert rec["measured"] and rec["command"]
        assert rec["source"].startswith("docs/benchmarks.md § ")
        section = rec["source"].split("§ ")[1].split(",")[0].split(":")[0].strip()
        assert f"## {section}" in bench, section
        assert rates[stage]["cpu_seconds_per_sample"] > 0
    assert "## Rates for `gcdts plan`" in bench


def test_record_rate_updates_one_stage_and_refuses_a_bad_value(tmp_path, monkeypatch):
    sys.path.insert(0, str(REPO / "tools"))
    try:
        import _rates
    finally:
        sys.path.remove(str(REPO / "tools"))
    p = _write(tmp_path, {**SMALL, "stages": {k: {**v, "notes": "old"} for k, v in SMALL["stages"].items()}})
    monkeypatch.setattr(sys, "argv", ["tools/bench_annotate.py", "--record-rates", str(p)])
    _rates.record_rate("annotate", p, cpu_seconds_per_sample=0.25, disk_mb_per_sample=0.3,
                       source="tools/bench_annotate.py: test")
    doc = json.loads(p.read_text())
    a = doc["stages"]["annotate"]
    assert a["cpu_seconds_per_sample"] == 0.25 and a["pass_rate"] == 0.8          # kept
    assert a["command"].endswith("tools/bench_annotate.py --record-rates " + str(p))
    # the recorded source cites the docs/benchmarks.md section, as the committed table must
    assert a["source"] == "docs/benchmarks.md § Annotation: tools/bench_annotate.py: test"
    assert "notes" not in a and doc["stages"]["drape"]["notes"] == "old"
    assert load_rates(p)["annotate"]["cpu_seconds_per_sample"] == 0.25
    before = p.read_text()
    with pytest.raises(RatesError, match="must be > 0"):
        _rates.record_rate("qa", p, cpu_seconds_per_sample=0.0, source="x")
    assert p.read_text() == before                                  # the table is untouched


def test_cluster_docs_show_the_plan_of_the_current_rates():
    """docs/cluster.md quotes `gcdts plan --samples 100000 --cluster-cores 512` on
    docs/rates.json: a benchmark that records new rates makes this fail until the page shows
    them."""
    res = CliRunner().invoke(main, ["plan", "--samples", "100000", "--cluster-cores", "512"])
    assert res.exit_code == 0
    doc = (REPO / "docs" / "cluster.md").read_text()
    assert res.output.strip() in doc
