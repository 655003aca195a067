"""``gcdts qa``: stream every sample through the checks, aggregate, write qa.json + report.html."""

from __future__ import annotations

import json
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcdts import __version__
from gcdts.dataset import open_dataset
from gcdts.dataset.executor import FAILURE_CLASSES, WorkItem
from gcdts.dataset.pools import make_pool
from gcdts.dataset.store import DatasetError, sample_garment_texture, select_shard
from gcdts.qa import pictures
from gcdts.qa.aggregate import WORST, Aggregator, ManifestSummary
from gcdts.qa.checks import check_sample, seam_cue_views
from gcdts.qa.drape import drape_values
from gcdts.qa.report import STAT_HEADER, Raw, esc, fmt, img, render_html, stat_rows, table
from gcdts.qa.thresholds import Thresholds

QA_TARGET = "gcdts.qa.run:check_task"
QA_TIMEOUT_S = 600.0

# Coverage settings drawn as charts (all of them are in the tables and in qa.json).
CHART_CATEGORICAL = ("lighting.template", "fabric.set.id", "fabric.set.kind", "fabric.kind", "body.source",
                     "body.meta.source", "skin.sex", "garment.family")
CHART_NUMERIC = ("phenotype", "tile_cm", "rotation_deg", "tone_index", "lighting.world.strength",
                 "lighting.exposure", "height", "measurements")


ERROR_LINES = 20      # error flags the command line prints (every one is in qa.json)


@dataclass
class QAResult:
    summary: dict
    out_dir: Path
    n_errors: int         # samples with an error flag + failed samples
    n_warnings: int       # samples with a warning flag
    # "<id>: <check>: <message>" of the first ERROR_LINES error flags (the CLI prints them)
    error_lines: list[str] = field(default_factory=list)

    def exit_code(self, fail_on: str) -> int:
        if fail_on == "warning":
            return 1 if (self.n_errors or self.n_warnings) else 0
        return 1 if self.n_errors else 0


def _unreadable(sid: str, why: str) -> dict:
    """The result of a sample the checker could not check: itself a finding."""
    return {"id": sid, "flags": [{"check": "qa", "severity": "error",
            "message": f"QA could not read this sample: {why}"}],
            "metrics": {}, "topology": {}, "coverage": {}, "views": {}, "values": {},
            "disk_bytes": 0, "has_views": False}


def _check_one(args):
    folder, th, nominal, pfolder = args
    try:
        r = check_sample(folder, th, nominal)
        r["values"].update(drape_values(folder))
        if pfolder is not None:
            # the same sample in the paired dataset: only its seam-cue figure
            r["paired"] = {"garment_texture": sample_garment_texture(pfolder),
                           "seam_leak_views": seam_cue_views(pfolder)}
        return r
    except Exception as exc:           # a sample that crashes the checker is itself a finding
        return _unreadable(Path(folder).name, f"{type(exc).__name__}: {exc}")


def check_task(payload: dict) -> dict:
    """WorkerPool target: one sample's checks (``folder``, ``thresholds``, ``nominal``,
    ``paired``) → its result."""
    return _check_one((payload["folder"], Thresholds(**payload["thresholds"]),
                       payload["nominal"], payload["paired"]))


def _check_in_workers(jobs, th: Thresholds, workers: int, log_dir: Path, executor: str = "local",
                      ray_address: str | None = None):
    """The results of ``jobs`` checked in ``workers`` WorkerPool subprocesses, in the order of
    ``jobs`` (the aggregation's reservoirs and "first seen" duplicates depend on the order): a
    sample whose worker crashes, hangs or runs out of memory is an unreadable sample, the run
    goes on."""
    jobs = list(jobs)
    items = [WorkItem(str(i), {"folder": f, "thresholds": th.to_dict(), "nominal": nominal,
                               "paired": pf}) for i, (f, _, nominal, pf) in enumerate(jobs)]
    pool = make_pool(executor, QA_TARGET, workers=workers, items_per_worker=200,
                     timeout_s=QA_TIMEOUT_S, max_rss_mb=4000, log_dir=log_dir,
                     ray_address=ray_address)
    pending, nxt = {}, 0
    for res in pool.run(items):
        i = int(res.id)
        pending[i] = res.value if res.ok else _unreadable(
            Path(jobs[i][0]).name, f"{res.error.get('type')} ({res.failure_class}): "
                                   f"{res.error.get('message')}")
        while nxt in pending:
            yield pending.pop(nxt)
            nxt += 1


def run_qa(dataset: str | Path, out_dir: str | Path | None = None, thresholds: Thresholds | None = None,
           sample: int | None = None, workers: int = 2, seed: int = 0, progress: bool = False,
           paired: str | Path | None = None, shard: tuple[int, int] | None = None,
           executor: str = "local", ray_address: str | None = None) -> QAResult:
    """``shard`` (i, N): check and count only the samples (and manifest lines) of that shard
    (``gcdts.dataset.select_shard``); the report goes to ``DATASET/qa-shard-i-of-N`` by default.
``paired``: a dataset of the same garments rendered in the other garment texture mode;
    the report then gives the seam-cue figure of both modes on the same samples and views, and
    one sample's two renders side by side."""
    th = thresholds or Thresholds()
    ds = open_dataset(dataset)
    pds = open_dataset(paired) if paired is not None else None
    if pds is not None and pds.root.resolve() == ds.root.resolve():
        raise DatasetError("--paired names the dataset itself", file=pds.root)
    pids = set(pds.sample_ids()) if pds is not None else set()
    info = ds.info
    out_dir = Path(out_dir) if out_dir else ds.root / (
        "qa" if shard is None else f"qa-shard-{shard[0]}-of-{shard[1]}")
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    man = ManifestSummary(select_shard(ds.manifest.records(), shard, key=lambda r: str(r["id"])))
    complete = select_shard(ds.sample_ids(), shard)
    ids = complete
    n_total = len(ids)
    if sample is not None and sample < len(ids):
        rng = np.random.default_rng(seed)
        ids = sorted(rng.choice(ids, size=sample, replace=False).tolist())
    agg = Aggregator(seed)
    tmp = tempfile.NamedTemporaryFile("w", delete=False, dir=out_dir, suffix=".jsonl.tmp")
    n_err = n_warn = 0
    error_lines: list[str] = []
    ranges, nominal = camera_rig_ranges(info)
    jobs = ((str(ds.sample_dir(i)), th, nominal,
             str(pds.sample_dir(i)) if i in pids else None) for i in ids)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(ids), unit="sample", desc="qa")
    # More than one worker: subprocesses (WorkerPool), a crash there is one unreadable sample.
    results = (_check_in_workers(jobs, th, workers, out_dir / "logs", executor, ray_address)
               if workers > 1 or executor != "local"
               else map(_check_one, jobs))
    try:
        for r in results:
            for stage, reason in man.failed.get(r["id"], ()):
                r["flags"].append({"check": "failed", "severity": "error", "message":
                                   f"the last {stage} attempt failed, the files are an older "
                                   f"result's: {reason[:300]}"})
            agg.add(r)
            sev = {f["severity"] for f in r["flags"]}
            n_err += "error" in sev
            n_warn += "warning" in sev and "error" not in sev
            for f in r["flags"]:
                if f["severity"] == "error" and len(error_lines) < ERROR_LINES:
                    error_lines.append(f"{r['id']}: {f['check']}: {f['message']}")
            if r["flags"]:
                tmp.write(json.dumps({"id": r["id"], "flags": r["flags"], "metrics": r["metrics"]}) + "\n")
            if bar:
                bar.update()
    finally:
        if bar:
            bar.close()
        tmp.close()
    failed_total = sum(c.get("failed", 0) for c in man.stages.values())
    failed_ids = sorted(set(man.failed) - set(complete))
    n_err += len(failed_ids)
    summary = _summary(ds, info, man, agg, th, n_total, len(ids), n_err, n_warn, failed_total,
                       time.time() - t0)
    summary["seam_cue"] = seam_cue_summary(agg, pds)
    parts = _sections(ds, summary, man, agg, th, info)
    parts["leakage"] += seam_cue_section(ds, pds, summary["seam_cue"], agg)
    failed_stage = [(sid, man.failed[sid][0][0]) for sid in failed_ids]
    parts["flagged"] = flagged_table(tmp.name, failed_stage)
    # qa.json: summary, then the per-sample flags streamed from the temporary file.
    qa_tmp = out_dir / ".qa.json.tmp"
    with open(qa_tmp, "w") as fh:
        head = json.dumps(summary, indent=1)
        fh.write(head[:-1].rstrip() + ',\n "samples": [\n')
        first = True
        for sid, stage in failed_stage:
            rec = {"id": sid, "flags": [{"check": "failed", "severity": "error",
                                         "message": f"sample failed at stage {stage}"}], "metrics": {}}
            fh.write(("" if first else ",\n") + json.dumps(rec))
            first = False
        with open(tmp.name) as src:
            for line in src:
                fh.write(("" if first else ",\n") + line.rstrip("\n"))
                first = False
        fh.write("\n]}\n")
    os.replace(qa_tmp, out_dir / "qa.json")
    os.unlink(tmp.name)
    html_tmp = out_dir / ".report.html.tmp"
    html_tmp.write_text(render_html(summary, parts))
    os.replace(html_tmp, out_dir / "report.html")
    failed_lines = [f"{sid}: failed: the last {stage} attempt failed (manifest.jsonl)"
                    for sid, stage in failed_stage]
    return QAResult(summary, out_dir, n_err, n_warn, (failed_lines + error_lines)[:ERROR_LINES])


# --------------------------------------------------------------------------------- summary

def _summary(ds, info, man, agg, th, n_total, n_checked, n_err, n_warn, failed_total, seconds):
    worst = {check: [{"id": i, "value": s * WORST[check][1]} for s, i in agg.worst[check].items()]
             for check in WORST if agg.worst[check].heap}
    return {
        "dataset": str(ds.root), "format_version": info.get("format_version"),
        "generator": info.get("generator"), "qa": f"gcdts {__version__}",
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "qa_seconds": round(seconds, 2),
        "thresholds": th.to_dict(),
        "counts": {"samples_complete": n_total, "samples_checked": n_checked,
                   "with_views": agg.with_views, "failed_in_manifest": failed_total,
                   "samples_with_errors": n_err, "samples_with_warnings_only": n_warn,
                   "stages": {s: dict(c) for s, c in man.stages.items()}},
        "flags": {f"{c}/{s}": n for (c, s), n in sorted(agg.flag_counts.items())},
        "failure_classes": man.class_counts(),
        "failures": [{"stage": st, "type": ty, "reason": r, "count": v[0], "examples": v[1]}
                     for (st, ty, r), v in sorted(man.reasons.items(), key=lambda kv: -kv[1][0])],
        "timing": {s: {**man.seconds[s].summary(), **man.throughput(s)} for s in man.stages},
        "disk_bytes_checked": agg.disk,
        "topology": {k: {str(a): b for a, b in sorted(c.items(), key=lambda kv: str(kv[0]))}
                     for k, c in agg.topology.items()},
        "max_patches": {"count": agg.max_patches[0], "sample": agg.max_patches[1], "budget": th.max_patches},
        "max_curves": {"count": agg.max_curves[0], "sample": agg.max_curves[1], "budget": th.max_curves},
        "over_budget": {"count": agg.over_budget_n,
                        "samples": [{"id": i, "patches": p, "curves": c} for i, p, c in agg.over_budget]},
        "metrics": {k: s.summary() for k, s in sorted(agg.metrics.items())},
        "distributions": {k: s.summary() for k, s in sorted(agg.values.items())},
        "views": {v: {k: s.summary() for k, s in d.items()} for v, d in agg.view_stats.items()},
        "coverage": {"categorical": {k: dict(c.most_common(50)) for k, c in sorted(agg.scene_cat.items())},
                     "numeric": {k: s.summary() for k, s in sorted(agg.scene_num.items())},
                     "jitter": {v: {k: s.summary() for k, s in d.items()} for v, d in agg.jitter.items()}},
        "duplicates": {"count": agg.n_duplicates,
                       "pairs": [{"sample": a, "view": b, "same_as_sample": c, "same_as_view": d}
                                 for a, b, c, d in agg.duplicates]},
        "worst": worst, "random_samples": sorted(agg.random_ids),
    }


def seam_cue_summary(agg: Aggregator, pds) -> dict:
    """The seam-cue figure per garment texture mode (per view and per sample) and, with a
    paired dataset, on the same samples and views: each mode's median and the median of the
    per-view quotient gcd / tileable (views where both datasets show seams)."""
    out = {"by_mode": {m: {"per_view": agg.seam_view[m].summary(),
                           "per_sample": agg.seam_sample[m].summary()}
                       for m in sorted(agg.seam_view)},
           "samples_by_mode": dict(sorted(agg.modes.items()))}
    if pds is not None:
        pairs = [p for p in agg.seam_pairs if {p[4], p[5]} == {"gcd", "tileable"}]
        # views_in_both_modes counts the (reservoir of) pairs the medians are taken over
        out["paired"] = {"dataset": str(pds.root.resolve()), "views_compared": agg.n_seam_pairs,
                         "views_in_both_modes": len(pairs), "side_by_side": agg.side_by_side}
        if pairs:
            g = np.asarray([p[2] if p[4] == "gcd" else p[3] for p in pairs])
            t = np.asarray([p[3] if p[4] == "gcd" else p[2] for p in pairs])
            out["paired"].update({"median_gcd": float(np.median(g)),
                                  "median_tileable": float(np.median(t)),
                                  "median_quotient_gcd_over_tileable": float(np.median(g / t)),
                                  "views_gcd_higher": float(np.mean(g > t))})
    return out


def seam_cue_section(ds, pds, sc: dict, agg: Aggregator) -> str:
    """Report HTML: the seam-cue figure per texture mode, the paired comparison and one
    sample's two renders side by side."""
    rows = []
    for m, d in sc["by_mode"].items():
        for what in ("per_view", "per_sample"):
            st = d[what]
            if st.get("n"):
                rows.append([m, what.replace("_", " "), st["n"], fmt(st["median"]), fmt(st["p05"]),
                             fmt(st["p95"]), fmt(st["mean"])])
    html = "<h4>seam-cue ratio per garment texture mode</h4>" + (
        table(rows, ["garment texture", "over", "n", "median", "p05", "p95", "mean"]) if rows
        else "<p class=muted>no rendered views</p>")
    p = sc.get("paired")
    if p is None:
        return html + ("<p class=muted>Pass <code>--paired DATASET</code> (the same garments "
                       "rendered with the other <code>--garment-texture</code>) to compare the "
                       "two modes on the same samples and cameras.</p>")
    html += f"<p>paired dataset: {esc(p['dataset'])}; views compared: {p['views_compared']}"
    if p.get("views_in_both_modes"):
        html += (f"; gcd / tileable on the same view: median quotient "
                 f"{fmt(p['median_quotient_gcd_over_tileable'])}, gcd higher on "
                 f"{p['views_gcd_higher'] * 100:.0f}% of views (medians {fmt(p['median_gcd'])} "
                 f"vs {fmt(p['median_tileable'])})")
    html += "</p>"
    sid = p.get("side_by_side")
    if sid:
        pic = pictures.side_by_side([(ds.sample_dir(sid), sample_garment_texture(ds.sample_dir(sid))),
                                     (pds.sample_dir(sid), sample_garment_texture(pds.sample_dir(sid)))],
                                    sid)
        if pic:
            html += f"<div class=sheet>{img(pic, 'image/jpeg', sid)}</div>"
    return html


# --------------------------------------------------------------------------------- sections

def camera_rig_ranges(info: dict) -> tuple[dict[str, tuple[float, float]], dict[str, float]]:
    """From the config recorded in dataset.json: the camera rig's jitter ranges by the names the
    renderer writes in cameras.json (``azimuth_offset_deg`` for the azimuth jitter around each
    view's nominal azimuth, ``look_at_offset_x/y/z`` for the look-at offsets), and the nominal
    azimuth of every view."""
    rig = None

    def walk(node):
        nonlocal rig
        if isinstance(node, dict):
            if rig is None and isinstance(node.get("jitter"), dict) and isinstance(node.get("views"), dict):
                rig = node
            for v in node.values():
                walk(v)
    walk(info.get("config", {}))
    if rig is None:
        return {}, {}
    ranges = {}
    for k, v in rig["jitter"].items():
        if isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v):
            ranges["azimuth_offset_deg" if k == "azimuth_deg" else k] = (float(v[0]), float(v[1]))
        elif isinstance(v, list) and len(v) == 3 and k == "look_at_m":
            for axis, m in zip("xyz", v):
                ranges[f"look_at_offset_{axis}"] = (-float(m), float(m))
    nominal = {k: float(v) for k, v in rig["views"].items() if isinstance(v, (int, float))}
    return ranges, nominal


def _sections(ds, s, man, agg, th, info) -> dict[str, str]:
    P = {}
    c = s["counts"]
    err_cls = "err" if s["counts"]["samples_with_errors"] else "ok"
    P["summary"] = table([
        ["dataset", s["dataset"]], ["format / generator", f"{s['format_version']} / {s['generator']}"],
        ["complete samples", c["samples_complete"]], ["checked", c["samples_checked"]],
        ["with rendered views", c["with_views"]], ["failed (manifest)", c["failed_in_manifest"]],
        ["samples with errors", Raw(f"<span class={err_cls}>{c['samples_with_errors']}</span>")],
        ["samples with warnings only", c["samples_with_warnings_only"]],
        ["QA time", f"{s['qa_seconds']:.1f} s"]]) + table(
        [[k.split("/")[0], Raw(f"<span class={'err' if k.endswith('error') else 'warn'}>{k.split('/')[1]}</span>"), n]
         for k, n in s["flags"].items()], ["check", "severity", "samples"])
    fc = s["failure_classes"]
    P["failures"] = (table(
        [[st] + [c[k] for k in FAILURE_CLASSES] for st, c in fc["by_stage"].items()]
        + [["all stages"] + [fc["total"][k] for k in FAILURE_CLASSES]],
        ["stage"] + [f"{k}" for k in FAILURE_CLASSES]) + table(
        [[f["stage"], f["type"], f["reason"], f["count"], ", ".join(f["examples"])] for f in s["failures"]],
        ["stage", "error", "reason (paths and numbers folded)", "samples", "examples"])) \
        if s["failures"] else "<p class=ok>no failed samples in the manifest</p>"
    rows = []
    for stage, t in s["timing"].items():
        st = c["stages"].get(stage, {})
        rows.append([stage, st.get("done", 0), st.get("failed", 0), fmt(t.get("mean", float("nan"))),
                     fmt(t.get("median", float("nan"))), fmt(t.get("max", float("nan"))),
                     fmt(t.get("per_core_samples_per_hour", float("nan"))),
                     fmt(t.get("wall_samples_per_hour", float("nan")))])
    P["timing"] = table(rows, ["stage", "done", "failed", "mean s", "median s", "max s",
                               "samples/h per worker", "samples/h wall clock"]) + \
        f"<p>disk use of the checked samples: {s['disk_bytes_checked'] / 1e6:.1f} MB " \
        f"({s['disk_bytes_checked'] / max(c['samples_checked'], 1) / 1e6:.2f} MB per sample)</p>"
    topo = agg.topology
    figs = [pictures.bars(topo["panels"], "panels per garment"), pictures.bars(topo["curves"], "curves per garment"),
            pictures.bars(topo["edges_per_panel"], "edges per panel"),
            pictures.bars(topo["curvature"], "edge curvature types", sort_keys=False),
            pictures.bars(topo["family"], "garment families", sort_keys=False)] if topo else []
    pairs = np.asarray(agg.pairs, float).reshape(-1, 4)
    if len(pairs):
        figs.append(pictures.scatter(pairs[:, 0], pairs[:, 1], "curves vs panels per garment", "panels", "curves"))
    budget = table([["patches", s["max_patches"]["count"], s["max_patches"]["budget"], s["max_patches"]["sample"]],
                    ["curves", s["max_curves"]["count"], s["max_curves"]["budget"], s["max_curves"]["sample"]]],
                   ["query", "max in dataset", "model budget", "sample"])
    over = table([[o["id"], o["patches"], o["curves"]] for o in s["over_budget"]["samples"]],
                 ["over budget", "patches", "curves"]) if s["over_budget"]["count"] else \
        "<p class=ok>no sample exceeds the query budget</p>"
    P["topology"] = ("<div class=figs>" + "".join(img(f) for f in figs) + "</div>" + budget + over
                     + drape_section(s, agg))
    cat = s["coverage"]["categorical"]
    cat_rows = [[k, len(cnt), ", ".join(f"{v} ({n})" for v, n in list(cnt.items())[:6])]
                for k, cnt in cat.items()]
    chart_keys = [k for k in cat if any(w in k for w in CHART_CATEGORICAL)]
    cov = ["<div class=figs>" + "".join(img(pictures.bars(cat[k], k, sort_keys=False)) for k in chart_keys)
           + "</div>", table(cat_rows, ["setting", "distinct", "most used (samples)"]) if cat_rows else ""]
    numeric = s["coverage"]["numeric"]
    num_rows = stat_rows(numeric, {k: k for k in numeric})
    num_figs = [pictures.histogram(agg.scene_num[k].res, k, k) for k in numeric
                if any(w in k for w in CHART_NUMERIC) and agg.scene_num[k].n]
    cov.append("<div class=figs>" + "".join(img(f) for f in num_figs) + "</div>")
    ranges, _ = camera_rig_ranges(info)
    jit_rows, jit_figs = [], []
    for view, d in agg.jitter.items():
        for k, st in d.items():
            r = ranges.get(k)
            sm = st.summary()
            inside = "" if r is None else ("yes" if r[0] - 1e-9 <= sm["min"] and sm["max"] <= r[1] + 1e-9 else "NO")
            jit_rows.append([view, k, sm["n"], fmt(sm["min"]), fmt(sm["max"]),
                             "" if r is None else f"[{fmt(r[0])}, {fmt(r[1])}]", inside])
            if view == next(iter(agg.jitter)):
                lines = {"range": r[0], "": r[1]} if r else None
                jit_figs.append(pictures.histogram(st.res, f"{k} ({view})", k, lines))
    P["coverage"] = ("".join(cov) + (table(num_rows, STAT_HEADER) if num_rows else "")
                     + "<h4>camera jitter sampled vs the template's ranges</h4>"
                     + (table(jit_rows, ["view", "jitter", "samples", "min", "max", "template range", "inside"])
                        if jit_rows else "<p class=muted>no cameras.json in the checked samples</p>")
                     + "<div class=figs>" + "".join(img(f) for f in jit_figs) + "</div>")
    vrows = []
    for view, d in s["views"].items():
        g = lambda k: d.get(k, {})
        vrows.append([view, fmt(g("coverage").get("mean", float("nan"))), fmt(g("coverage").get("min", float("nan"))),
                      fmt(g("clipped").get("max", float("nan"))), fmt(g("dark").get("max", float("nan")))])
    img_figs = [pictures.histogram(agg.view_stats[v]["coverage"].res, f"garment coverage ({v})", "share of pixels")
                for v in agg.view_stats]
    dup = s["duplicates"]
    P["images"] = (table(vrows, ["view", "garment coverage mean", "min", "clipped max", "dark max"])
                   + "<div class=figs>" + "".join(img(f) for f in img_figs) + "</div>"
                   + (f"<p class=err>{dup['count']} exact duplicate images</p>" + table(
                       [[p["sample"], p["view"], p["same_as_sample"], p["same_as_view"]] for p in dup["pairs"]],
                       ["sample", "view", "identical to sample", "view"]) if dup["count"]
                      else "<p class=ok>no exact duplicate images</p>"))
    names = {"loop_closure_rel": "2D loop closure gap / panel size", "corner_gap_m": "3D corner gap (m)",
             "edge_length_rel": "2D edge points' length vs the spec's exact length (relative)",
             "edge_end_rel": "2D edge ends vs the spec's vertices (/ edge length)",
             "edge_length_field_rel": "edge_length field vs the spec's exact length (relative)",
             "seam_ratio_rel": "stitched edges vs spec length ratio (relative)",
             "stretch_min": "min curve stretch (3D / 2D)", "stretch_max": "max curve stretch (3D / 2D)",
             "gathered_seams": "gathered seams per garment"}
    dist = s["distributions"]
    srows = stat_rows(dist, {"stretch": "3D curve / 2D edge length: plain seams and free edges",
                             "stretch_gathered": "3D curve / shorter 2D edge: gathered seams (intended)"})
    figs = [pictures.histogram(agg.metrics[k].res, v, k, log=True) for k, v in names.items()
            if k in agg.metrics and k not in ("gathered_seams",) and agg.metrics[k].n]
    figs.append(pictures.two_histograms(agg.values["stretch"].res, agg.values["stretch_gathered"].res,
                                        ("plain", "gathered"), "2D ↔ 3D stretch per curve", "3D length / 2D length",
                                        {"low": th.stretch_low, "high": th.stretch_high}))
    P["annotations"] = (table(stat_rows(s["metrics"], names), STAT_HEADER) + "<h4>stretch distribution</h4>"
                        + table(srows, STAT_HEADER) + "<div class=figs>" + "".join(img(f) for f in figs) + "</div>")
    ag = stat_rows(s["metrics"], {"curve_boundary_px": "mean px from visible curve points to index-map boundaries",
                                  "curve_boundary_px_p95": "p95 px of the same",
                                  "patch_agreement": "visible patch points on their panel's pixels"})
    afigs = [pictures.histogram(agg.metrics[k].res, k, k, {"threshold": t})
             for k, t in (("curve_boundary_px", th.curve_boundary_px), ("patch_agreement", th.patch_agreement))
             if agg.metrics[k].n]
    if len(pairs) and np.isfinite(pairs[:, 3]).any():
        afigs.append(pictures.scatter(pairs[:, 2], pairs[:, 3], "curve agreement vs garment size",
                                      "garment coverage (smallest view)", "mean px to own boundary"))
    P["agreement"] = (table(ag, STAT_HEADER) + "<div class=figs>" + "".join(img(f) for f in afigs) + "</div>"
                      if ag else "<p class=muted>no rendered samples with projected annotations</p>")
    lk = agg.values.get("seam_leak")
    P["leakage"] = ("<p>Ratio of the mean colour jump between neighbouring pixels on different panels (across a "
                    "seam) to the jump between neighbouring pixels inside one panel, per view. Near 1: seams are "
                    "not visible from the texture; GCD's original textures painted seams in.</p>"
                    + table(stat_rows(dist, {"seam_leak": "per view"}) + stat_rows(s["metrics"], {"seam_leak": "per sample (median of views)"}), STAT_HEADER)
                    + img(pictures.histogram(lk.res, "seam-cue leakage ratio", "across / inside",
                                             {"warning": th.seam_leak_ratio})) if lk and lk.n else
                    "<p class=muted>no rendered samples</p>")
    sheets = []
    for check, items in s["worst"].items():
        shown = []
        for it in items[:3]:
            data = pictures.contact_sheet(ds.sample_dir(it["id"]), f"{it['id']}  {check}: {fmt(it['value'])}")
            shown.append(f"<div class=sheet>{img(data, 'image/jpeg', it['id'])}</div>" if data else
                         f"<p>{esc(it['id'])}: {esc(check)} = {fmt(it['value'])} (no views)</p>")
        sheets.append(f"<h4>{esc(check)}</h4>" + "".join(shown))
    P["worst"] = "".join(sheets)
    rs = []
    for sid in s["random_samples"]:
        data = pictures.contact_sheet(ds.sample_dir(sid), sid)
        rs.append(f"<div class=sheet>{img(data, 'image/jpeg', sid)}</div>" if data else f"<p>{esc(sid)} (no views)</p>")
    P["random"] = "".join(rs)
    return P


def flagged_table(jsonl: str | Path, failed: list[tuple[str, str]], limit: int = 500) -> str:
    """The flagged-samples table: failed samples first, then the first ``limit`` flagged ones
    streamed from the per-sample file (the full list is in qa.json)."""
    rows = [[sid, "failed", Raw("<span class=err>error</span>"), f"sample failed at stage {stage}"]
            for sid, stage in failed[:limit]]
    n = 0
    with open(jsonl) as fh:
        for line in fh:
            if n >= limit:
                rows.append(["…", "", "", "more in qa.json"])
                break
            rec = json.loads(line)
            n += 1
            for f in rec["flags"]:
                cls = "err" if f["severity"] == "error" else "warn"
                rows.append([rec["id"], f["check"], Raw(f"<span class={cls}>{f['severity']}</span>"),
                             f["message"]])
    return table(rows, ["sample", "check", "severity", "message"]) if rows else \
        "<p class=ok>no sample is flagged</p>"


def drape_section(s: dict, agg: Aggregator) -> str:
    """The drape record's figures (median distance to the body: recorded, not a gate; GCD's
    intersection counts; stretch) over the samples whose garment a drape run made."""
    names = {"drape.median_body_cm": "median distance to the body, cm (recorded, not a gate)",
             "drape.body_crossings": "cloth edges crossing the body (gate: GCD's filter)",
             "drape.self_crossings": "cloth self-intersections (gate: GCD's filter)",
             "drape.stretch_ok_fraction": "edges within ±10% of rest length"}
    rows = stat_rows(s["distributions"], {k: v for k, v in names.items() if k in s["distributions"]})
    n = agg.values["drape.median_body_cm"].n if "drape.median_body_cm" in agg.values else 0
    head = (f"<h4>drape quality ({n} of {agg.n_checked} samples have a drape run's record; the "
            f"others are GCD's own sims)</h4>")
    if not rows:
        return head + "<p class=muted>no drape records</p>"
    lk = agg.values["drape.median_body_cm"]
    fig = img(pictures.histogram(lk.res, "median distance to the body", "cm", {})) if lk.n else ""
    return head + table(rows, STAT_HEADER) + "<div class=figs>" + fig + "</div>"
