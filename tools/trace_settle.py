"""Trace the full-mesh settle of one GCD design: per frame, the share of vertices moving more than
GCD's static threshold (0.03 cm, L1) and the panels they are on (docs/draping.md "Coming to rest").

    python tools/trace_settle.py SPEC_DIR [--recipe coarse-vbd] [--frames 200]
        [--body-dir ../shared/data/garmentcode/bodies] [--settle-set NAME=VALUE ...] [--out T.json]

The settle runs ``--frames`` frames without stopping when static (its recipe's other settings
unchanged; ``--settle-set`` overrides NewtonConfig fields of the settle only) so the whole curve
is seen. Prints the share every 10 frames and the first frame >= 20 under GCD's 1.5%; ``--out``
writes every frame (share, median move cm, top panels, mean move of the moving vertices).
"""

from __future__ import annotations

import argparse
import inspect
import json
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("spec_dir", type=Path)
    ap.add_argument("--recipe", default="coarse-vbd")
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--body-dir", default="../shared/data/garmentcode/bodies")
    ap.add_argument("--settle-set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--out", type=Path)
    a = ap.parse_args(argv)

    import gcdts.drape.newton_solver as ns
    from gcdts.drape.job import _job_for_spec, body_and_waist, box_mesh_for
    from gcdts.drape.metrics import BodySDF
    from gcdts.drape.pipeline import RECIPES, drape_box_mesh

    spec = next(a.spec_dir.glob("*_specification.json"))
    job = _job_for_spec(spec)
    # the inputs `gcdts drape` would use (spacing 1 cm, the spec's own body)
    payload = {"body": "auto", "body_dirs": [a.body_dir], "use_sample_boxmesh": False}
    pattern, box, _ = box_mesh_for(job, payload)
    body, _, _, _, waist = body_and_waist(job, pattern, payload)
    over = {}
    for item in a.settle_set:
        k, v = item.split("=", 1)
        over[k] = json.loads(v)

    panel = np.full(len(box.welded_vertices), -1)
    panel[box.orig_id] = box.vertex_panel
    names = np.array(list(box.panel_names) + ["?"])
    n_full = len(panel)
    log: list[dict] = []
    share_of, simulate = ns.non_static_share, ns.simulate

    def traced_share(disp, threshold_cm=0.03):
        s = share_of(disp, threshold_cm)
        if len(disp) == n_full:                       # the full mesh, not the coarse stage
            d = np.abs(disp).sum(axis=1) * 100.0
            mov = d > threshold_cm
            log.append({"share": round(s, 5), "median_cm": round(float(np.median(d)), 5),
                        "panels": Counter(names[panel[mov]]).most_common(4),
                        "mean_move_cm": (disp[mov].mean(0) * 100).round(4).tolist()
                        if mov.any() else None})
        return s

    def long_settle(*args, **kw):
        call = inspect.signature(simulate).bind(*args, **kw)
        if len(call.arguments["positions"]) == n_full:
            call.arguments["config"] = replace(call.arguments["config"], max_frames=a.frames,
                                               min_frames=a.frames, **over)
        return simulate(*call.args, **call.kwargs)

    ns.non_static_share, ns.simulate = traced_share, long_settle
    try:
        cfg = ns.NewtonConfig(**RECIPES[a.recipe])
        r = drape_box_mesh(box, body.vertices, body.faces, config=cfg,
                           sdf=BodySDF(body.vertices, body.faces), waist_level_cm=waist)
    finally:
        ns.non_static_share, ns.simulate = share_of, simulate
    limit = cfg.static_percent / 100.0
    first = next((i + 1 for i in range(19, len(log)) if log[i]["share"] < limit), None)
    print(f"{spec.parent.name} {a.recipe} {over or ''}: {len(log)} settle frames, first static "
          f"frame >= 20: {first}; at the end {100 * log[-1]['share']:.2f}% moving; "
          f"self {r.quality.self_crossings}, body {r.quality.body_crossings}")
    for i in range(9, len(log), 10):
        print(f"  frame {i + 1:4d}: {100 * log[i]['share']:6.2f}% moving  {log[i]['panels'][:3]}")
    if a.out:
        a.out.write_text(json.dumps({"spec": str(spec), "recipe": a.recipe, "settle_set": over,
                                     "first_static": first, "frames": log}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
