"""Body–cloth and cloth–cloth crossings (GCD's intersection counts, gcdts.drape.intersect) of
every draped garment folder under ROOT, one CSV row each, with the family the garment's
manifest line (ROOT/../manifest.jsonl, as `gcdts synth` writes it) records.

    .venv/bin/python tools/measure_crossings.py /work/study/garments/samples --out crossings.csv

Prints a table per family: p50 / p90 / max of both counts, how many exceed GCD's limits
(35 body, 300 self) and how many have no self crossing.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np

from gcdts.drape.intersect import body_crossings, self_crossings, weld
from gcdts.gcd import read_sample
from gcdts.gcd.body import read_sample_body

REPO = Path(__file__).resolve().parents[1]
BODIES = REPO.parent / "shared" / "data" / "garmentcode" / "bodies"


def families(root: Path) -> dict[str, str]:
    out = {}
    m = root.parent / "manifest.jsonl"
    if m.is_file():
        for line in m.read_text().splitlines():
            d = json.loads(line)
            if d.get("status") == "done" and d.get("family"):
                out[d["id"]] = d["family"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path, help="a folder of GCD-format garment folders")
    ap.add_argument("--out", type=Path, required=True, help="CSV to write")
    ap.add_argument("--limit", type=int, default=0, help="only the first N folders (sorted)")
    a = ap.parse_args()
    fam = families(a.root)
    dirs = sorted(p for p in a.root.iterdir() if p.is_dir())
    if a.limit:
        dirs = dirs[:a.limit]
    rows = []
    for d in dirs:
        s = read_sample(d)
        body, _ = read_sample_body(d, s.measurements, [BODIES])
        t = time.perf_counter()
        v, f = weld(s.sim_vertices, s.faces, s.orig_id)
        rows.append({"id": d.name, "family": fam.get(d.name, ""), "vertices": len(v),
                     "body_crossings": body_crossings(v, f, body.vertices, body.faces),
                     "self_crossings": self_crossings(v, f),
                     "seconds": round(time.perf_counter() - t, 2)})
    a.out.parent.mkdir(parents=True, exist_ok=True)
    with open(a.out, "w", newline="") as fh:
        w = csv.DictWriter(fh, list(rows[0]) if rows else ["id"])
        w.writeheader()
        w.writerows(rows)
    print("| family | garments | body p50 / p90 / max | > 35 | self p50 / p90 / max | > 300 | 0 self |")
    print("|---|---|---|---|---|---|---|")
    groups: dict[str, list] = {}
    for r in rows:
        groups.setdefault(r["family"] or "?", []).append(r)
    for name, rs in sorted(groups.items()) + [("all", rows)]:
        b = np.array([r["body_crossings"] for r in rs])
        sc = np.array([r["self_crossings"] for r in rs])
        print(f"| {name} | {len(rs)} | {int(np.median(b))} / {int(np.percentile(b, 90))} / {b.max()} | "
              f"{int((b > 35).sum())} | {int(np.median(sc))} / {int(np.percentile(sc, 90))} / {sc.max()} | "
              f"{int((sc > 300).sum())} | {int((sc == 0).sum())} |")


if __name__ == "__main__":
    main()
