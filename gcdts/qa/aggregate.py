"""Streaming aggregation of per-sample QA results: memory stays bounded whatever the dataset size.

Scalars keep exact count/mean/min/max plus a fixed-size reservoir (uniform random subset) for
histograms and quantiles; "worst samples" are fixed-size heaps; categorical values are counters.
The only per-sample state is the set of image hashes for duplicate detection (20 bytes a view).
"""

from __future__ import annotations

import heapq
import math
import re
from collections import Counter, defaultdict

import numpy as np

from gcdts.dataset.executor import FAILURE_CLASSES, failure_class_of

RESERVOIR = 20000
WORST_K = 6

# check → (metric key, direction): the sample's figure for "worst samples" lists.
WORST = {
    "curve_agreement": ("curve_boundary_px", +1),
    "patch_agreement": ("patch_agreement", -1),
    "loop_closure": ("loop_closure_rel", +1),
    "corner_gap": ("corner_gap_m", +1),
    "edge_length": ("edge_length_rel", +1),
    "seam_ratio": ("seam_ratio_rel", +1),
    "seam_leak": ("seam_leak", +1),
    "layered_cloth": ("layered_patch_fraction", +1),
    "exposure": ("clipped_max", +1),
    "garment_visible": ("coverage_min", -1),
}


class Stat:
    def __init__(self, seed: int = 0, cap: int = RESERVOIR):
        self.n, self.sum, self.min, self.max = 0, 0.0, math.inf, -math.inf
        self.res: list[float] = []
        self.cap = cap
        self.rng = np.random.default_rng(seed)

    def add(self, x: float):
        if x is None or not math.isfinite(x):
            return
        self.n += 1
        self.sum += x
        self.min, self.max = min(self.min, x), max(self.max, x)
        if len(self.res) < self.cap:
            self.res.append(x)
        else:
            j = int(self.rng.integers(0, self.n))
            if j < self.cap:
                self.res[j] = x

    def extend(self, xs):
        for x in xs:
            self.add(float(x))

    def summary(self) -> dict:
        if not self.n:
            return {"n": 0}
        r = np.asarray(self.res)
        return {"n": self.n, "mean": self.sum / self.n, "min": self.min, "max": self.max,
                "p05": float(np.percentile(r, 5)), "median": float(np.median(r)),
                "p95": float(np.percentile(r, 95))}


class TopK:
    def __init__(self, k: int = WORST_K):
        self.k, self.heap = k, []

    def add(self, score: float, sample_id: str):
        if score is None or not math.isfinite(score):
            return
        item = (score, sample_id)
        if len(self.heap) < self.k:
            heapq.heappush(self.heap, item)
        elif item > self.heap[0]:
            heapq.heapreplace(self.heap, item)

    def items(self):
        return sorted(self.heap, reverse=True)


def _reason_key(message: str) -> str:
    """Group failure messages that differ only in paths and numbers."""
    s = re.sub(r"(/[^\s:'\"]+)+", "<path>", message)
    s = re.sub(r"\d+(\.\d+)?(e-?\d+)?", "N", s)
    return s[:160]


class Aggregator:
    def __init__(self, seed: int = 0):
        self.seed = seed
        self.n_checked = 0
        self.metrics: dict[str, Stat] = defaultdict(lambda: Stat(seed))
        self.values: dict[str, Stat] = defaultdict(lambda: Stat(seed))
        self.worst: dict[str, TopK] = defaultdict(TopK)
        self.flag_counts: Counter = Counter()             # (check, severity)
        self.flagged_samples = Counter()                  # severity → samples
        self.topology: dict[str, Counter] = defaultdict(Counter)
        self.over_budget: list[tuple[str, int, int]] = []
        self.over_budget_n = 0
        self.max_patches = (0, None)
        self.max_curves = (0, None)
        self.scene_num: dict[str, Stat] = defaultdict(lambda: Stat(seed))
        self.scene_cat: dict[str, Counter] = defaultdict(Counter)
        self.jitter: dict[str, dict[str, Stat]] = defaultdict(lambda: defaultdict(lambda: Stat(seed)))
        self.view_stats: dict[str, dict[str, Stat]] = defaultdict(lambda: defaultdict(lambda: Stat(seed)))
        self.hashes: dict[str, tuple[str, str]] = {}
        self.duplicates: list[tuple[str, str, str, str]] = []
        self.n_duplicates = 0
        self.disk = 0
        self.random_ids: list[str] = []
        self._rng = np.random.default_rng(seed + 1)
        self.with_views = 0
        # paired per-sample figures for scatter plots (bounded reservoir of tuples)
        self.pairs: list[tuple[float, float, float, float]] = []
        # seam-cue figure per garment texture mode: per sample (median of views) and per view;
        # with a paired dataset also (id, view, this dataset's ratio, the paired one's)
        self.seam_sample: dict[str, Stat] = defaultdict(lambda: Stat(seed))
        self.seam_view: dict[str, Stat] = defaultdict(lambda: Stat(seed))
        self.seam_pairs: list[tuple[str, str, float, float, str, str]] = []
        self.n_seam_pairs = 0
        self.modes: Counter = Counter()
        self.side_by_side: str | None = None          # first sample seen in both datasets

    def _keep_sample(self, items: list, cap: int, x, seen: int | None = None) -> None:
        """Reservoir sampling: ``items`` stays a uniform sample of at most ``cap`` of the
        ``seen`` (default ``n_checked``) values seen so far, ``x`` the last of them."""
        if len(items) < cap:
            items.append(x)
        else:
            j = int(self._rng.integers(0, self.n_checked if seen is None else seen))
            if j < cap:
                items[j] = x

    def add_seam_cue(self, sid: str, mode: str, views: dict[str, float],
                     paired: dict | None = None) -> None:
        """One sample's per-view seam-cue ratios in ``mode`` (and, with ``paired`` =
        ``{"garment_texture", "seam_leak_views"}``, the same sample's in the paired dataset)."""
        self.modes[mode] += 1
        if views:
            self.seam_view[mode].extend(views.values())
            self.seam_sample[mode].add(float(np.median(list(views.values()))))
        if not paired:
            return
        pmode, pviews = paired["garment_texture"], paired.get("seam_leak_views") or {}
        self.modes[f"{pmode} (paired)"] += 1
        if pviews:
            self.seam_view[pmode].extend(pviews.values())
            self.seam_sample[pmode].add(float(np.median(list(pviews.values()))))
        if self.side_by_side is None and views and pviews:
            self.side_by_side = sid
        for v in sorted(set(views) & set(pviews)):
            self.n_seam_pairs += 1            # a uniform reservoir of RESERVOIR view pairs
            self._keep_sample(self.seam_pairs, RESERVOIR,
                              (sid, v, float(views[v]), float(pviews[v]), mode, pmode),
                              self.n_seam_pairs)

    def add(self, r: dict):
        self.n_checked += 1
        sid = r["id"]
        self.disk += r.get("disk_bytes", 0)
        self._keep_sample(self.random_ids, 8, sid)
        m = dict(r["metrics"])
        views = r.get("views", {})
        if views:
            self.with_views += 1
            m["clipped_max"] = max(v.get("clipped", 0.0) for v in views.values())
            m["coverage_min"] = min(v.get("coverage", 1.0) for v in views.values())
        for k, x in m.items():
            self.metrics[k].add(x)
        t0 = r.get("topology") or {}
        pair = (float(t0.get("panels", math.nan)), float(t0.get("curves", math.nan)),
                float(m.get("coverage_min", math.nan)), float(m.get("curve_boundary_px", math.nan)))
        self._keep_sample(self.pairs, 5000, pair)
        for k, xs in r.get("values", {}).items():
            self.values[k].extend(xs)
        if views or r.get("paired"):
            self.add_seam_cue(sid, r.get("garment_texture", "tileable"),
                              {n: v["seam_leak"] for n, v in views.items() if "seam_leak" in v},
                              r.get("paired"))
        for check, (key, sign) in WORST.items():
            if key in m:
                self.worst[check].add(sign * m[key], sid)
        sev = {f["severity"] for f in r["flags"]}
        for f in r["flags"]:
            self.flag_counts[(f["check"], f["severity"])] += 1
        for s in sev:
            self.flagged_samples[s] += 1
        t = r.get("topology") or {}
        if t:
            self.topology["panels"][t["panels"]] += 1
            self.topology["curves"][t["curves"]] += 1
            self.topology["edges"][t["edges"]] += 1
            self.topology["family"][t["family"]] += 1
            for e in t["edges_per_panel"]:
                self.topology["edges_per_panel"][e] += 1
            for k, c in t["curvature"].items():
                self.topology["curvature"][k] += c
            if t["panels"] > self.max_patches[0]:
                self.max_patches = (t["panels"], sid)
            if t["curves"] > self.max_curves[0]:
                self.max_curves = (t["curves"], sid)
            if any(f["check"] == "budget" for f in r["flags"]):
                self.over_budget_n += 1
                if len(self.over_budget) < 100:
                    self.over_budget.append((sid, t["panels"], t["curves"]))
        for k, v in (r.get("coverage", {}).get("scene") or {}).items():
            if isinstance(v, bool) or isinstance(v, str):
                c = self.scene_cat[k]
                if len(c) < 200 or str(v) in c:
                    c[str(v)] += 1
            else:
                self.scene_num[k].add(float(v))
        for view, jit in (r.get("coverage", {}).get("jitter") or {}).items():
            for k, x in jit.items():
                self.jitter[view][k].add(float(x))
        for view, v in views.items():
            for k in ("coverage", "clipped", "dark", "curve_boundary_px", "patch_agreement", "seam_leak"):
                if k in v:
                    self.view_stats[view][k].add(v[k])
            h = v.get("hash")
            if h:
                if h in self.hashes:
                    self.n_duplicates += 1
                    if len(self.duplicates) < 200:
                        self.duplicates.append((sid, view, *self.hashes[h]))
                else:
                    self.hashes[h] = (sid, view)


class ManifestSummary:
    """Counts, failure reasons and per-stage timing from ``manifest.jsonl`` (streamed once)."""

    def __init__(self, records):
        latest: dict[tuple[str, str], tuple] = {}
        for rec in records:
            stage = rec.get("stage", "?")
            secs = rec.get("seconds")
            total = (sum(v for v in secs.values() if isinstance(v, (int, float)))
                     if isinstance(secs, dict) else secs if isinstance(secs, (int, float)) else None)
            err = rec.get("error") or {}
            latest[(rec["id"], stage)] = (rec.get("status"), total, rec.get("time"),
                                          (err.get("type"), err.get("message")) if err else None,
                                          failure_class_of(rec) if rec.get("status") == "failed"
                                          else None)
        self.stages: dict[str, Counter] = defaultdict(Counter)
        self.seconds: dict[str, Stat] = defaultdict(Stat)
        self.span: dict[str, list[float]] = {}
        self.reasons: dict[tuple[str, str, str], list] = {}
        # id → [(stage, "type: message")] of every stage whose last attempt failed (all of
        # them: a sample whose folder is still there from an earlier run is an error too)
        self.failed: dict[str, list[tuple[str, str]]] = defaultdict(list)
        # stage → failure class (timeout, oom, signal, exit, error) → samples whose last
        # attempt failed that way
        self.classes: dict[str, Counter] = defaultdict(Counter)
        for (sid, stage), (status, total, t, err, fclass) in latest.items():
            self.stages[stage][status] += 1
            if status == "done":
                if total is not None:
                    self.seconds[stage].add(float(total))
                if t is not None:
                    lo, hi = self.span.get(stage, [math.inf, -math.inf])
                    self.span[stage] = [min(lo, t), max(hi, t)]
            elif status == "failed":
                etype, msg = err or ("?", "?")
                self.classes[stage][fclass] += 1
                self.failed[sid].append((stage, f"{etype or '?'}: {msg or '?'}"))
                key = (stage, etype or "?", _reason_key(msg or ""))
                entry = self.reasons.setdefault(key, [0, []])
                entry[0] += 1
                if len(entry[1]) < 5:
                    entry[1].append(sid)

    def class_counts(self) -> dict:
        """``{"total": {class: n}, "by_stage": {stage: {class: n}}}`` over every class (zeros
        included, in :data:`FAILURE_CLASSES` order)."""
        total = Counter()
        for c in self.classes.values():
            total.update(c)
        return {"total": {k: total[k] for k in FAILURE_CLASSES},
                "by_stage": {st: {k: c[k] for k in FAILURE_CLASSES}
                             for st, c in sorted(self.classes.items())}}

    def throughput(self, stage: str) -> dict:
        s = self.seconds.get(stage)
        out = {}
        if s and s.n:
            out["per_core_samples_per_hour"] = 3600.0 / (s.sum / s.n)
        span = self.span.get(stage)
        n = self.stages[stage]["done"]
        if span and n > 1 and span[1] > span[0]:
            out["wall_samples_per_hour"] = 3600.0 * (n - 1) / (span[1] - span[0])
        return out
