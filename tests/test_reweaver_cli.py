"""The reweaver commands end to end on real GCD samples: info, train → eval (with the paper's
rows, ablation, baseline, pictures), the export oracle, predict, and the waist-label rule."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from reweaver.data.reader import index_dataset, load_npz, targets_from_arrays
from reweaver.predict import waist_labels
from reweaver.structures import garment_from_targets

REPO = Path(__file__).resolve().parents[1]


def rw(*args, check=True):
    p = subprocess.run([sys.executable, "-m", "reweaver", *map(str, args)], cwd=REPO,
                       capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"reweaver {' '.join(map(str, args))} → {p.returncode}\n{p.stderr[-3000:]}")
    return p


def test_info_reports_the_paper_split():
    p = rw("info", "--preset", "paper", "--json")
    n = json.loads(p.stdout)["parameters"]
    assert abs(n["encoder"] / 65e6 - 1) < 0.05 and abs(n["3d"] / 263e6 - 1) < 0.05
    assert abs(n["2d"] / 120e6 - 1) < 0.05 and abs(n["total"] / 447e6 - 1) < 0.05
    assert "paper 65M" in rw("info", "--preset", "paper").stdout
    bad = rw("info", "--preset", "tiny", "--set", "model.decoder.nope=3", check=False)
    assert bad.returncode != 0 and "no such setting" in bad.stderr


@pytest.fixture(scope="module")
def tiny_run(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "r"
    rw("-q", "train", "--data", tiny_dataset, "--preset", "tiny", "--set", "optim.batch_size=2",
       "--out", out, "--steps", "4", "--no-progress", "--threads", "1")
    return out


def test_eval_writes_the_table_csv_and_pictures(tiny_run, tiny_dataset, tmp_path):
    out = tmp_path / "eval"
    rw("-q", "eval", "--checkpoint", tiny_run / "model.pt", "--data", tiny_dataset, "--split",
       "all", "--out", out, "--ablation", "--baseline", "--pictures", "2", "--no-progress")
    md = (out / "metrics.md").read_text()
    for row in ("ours", "ReWeaver (paper)", "AIpparel (paper)", "threshold only",
                "+ duplicate merge", "baseline: most common training garment"):
        assert row in md
    assert "| 0.9210 | 0.7175 | 0.6608 |" in md            # the paper's row beside ours
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["ours"]["n_garments"] == 5
    b = metrics["baseline: most common training garment"]
    assert b["n_garments"] == 5 and 0.0 <= b["acc_p"] <= 1.0 and b["cd_c"] > 0
    lines = (out / "per_garment.csv").read_text().splitlines()
    assert lines[0].startswith("row,id,n_panels_gt,n_panels_pred,acc_p")
    assert len(lines) == 1 + 5 * 6                      # ours + 4 ablation rows + baseline
    assert len(list((out / "pictures").glob("*.png"))) == 2


def test_oracle_round_trip_keeps_counts_and_edges(tiny_dataset, tmp_path):
    out = tmp_path / "oracle"
    rw("-q", "eval", "--oracle", tiny_dataset, "--out", out, "--no-progress")
    r = json.loads((out / "metrics.json").read_text())["oracle: export round trip"]
    assert r["n_garments"] == 5 and r["failed"] == 0
    assert r["acc_p"] == 1.0 and r["acc_e"] == 1.0 and r["acc_o"] == 1.0
    assert r["cd_e"] < 0.005 and r["iou"] > 0.99
    assert r["cd_p"] == 0.0 and r["cd_c"] == 0.0          # the 3D points pass through unchanged
    # --split picks the garments scored (all by default with --oracle)
    splits = json.loads((Path(tiny_dataset) / "splits.json").read_text())
    name, ids = min(((k, v) for k, v in splits.items() if isinstance(v, list) and v),
                    key=lambda kv: len(kv[1]))
    rw("-q", "eval", "--oracle", tiny_dataset, "--split", name, "--out", tmp_path / "o2",
       "--no-progress")
    r2 = json.loads((tmp_path / "o2" / "metrics.json").read_text())["oracle: export round trip"]
    assert r2["n_garments"] + r2["failed"] == len(ids) < 5


def test_predict_writes_its_outputs_and_reports_an_empty_prediction(tiny_run, tiny_dataset, tmp_path):
    views = [tiny_dataset / "samples" / "rand_2CU0AIB2VI" / "views" / f"{v}.png"
             for v in ("front", "back", "left", "right")]
    out = tmp_path / "pred"
    p = rw("-q", "predict", "--checkpoint", tiny_run / "model.pt", *views, "--out", out, check=False)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frame"]["from"] == "frame head" and summary["frame"]["scale_m"] > 0
    for f in ("prediction.npz", "prediction.usda", "prediction.png"):
        assert (out / f).is_file(), f
    with np.load(out / "prediction.npz", allow_pickle=False) as z:
        assert z["curve_points"].shape[0] == summary["curves"]
    # a 4-step model predicts nothing exportable: said so, exit status 1
    if summary["panels"] == 0:
        assert p.returncode == 1 and "no panel can be exported" in summary["specification_error"]
    bad = rw("predict", "--checkpoint", tiny_run / "model.pt", *views[:3], "--out", out, check=False)
    assert bad.returncode != 0


def test_waist_labels_find_the_waist_ring_of_bottoms(tiny_dataset):
    """The predict-time rule, on ground truth: the labelled edges are exactly GCD's own
    ``lower_interface`` edges of the pants and the waistbanded bottoms."""
    idx = index_dataset(tiny_dataset, "all")
    checked = 0
    for e in idx.entries:
        a = load_npz(e)
        g = garment_from_targets(targets_from_arrays(a))
        labels = waist_labels(g, a["norm_center"], float(a["norm_scale"][0]))
        spec = json.loads((e.folder / "specification.json").read_text())["pattern"]
        meta = json.loads((e.folder / "annotation.json").read_text())
        names = [p["name"] for p in meta["panels"]]
        truth = set()
        for k, name in enumerate(names):
            for i, edge in enumerate(spec["panels"][name]["edges"]):
                if edge.get("label") == "lower_interface":
                    truth.add((k, i))
        # GCD's labels also mark stitched waist seams (a skirt under a bodice); the rule labels
        # only free rings, so compare on the free edges
        free = {(k, i) for k, p in enumerate(g.panels) for i, c in enumerate(p.curves)
                if g.adjacency[:, c].sum() == 1}
        top = float((g.patch_points[..., 1] * a["norm_scale"][0] + a["norm_center"][1]).max())
        if top < 1.25:
            assert set(labels) == truth & free, e.id
            checked += bool(labels)
        else:
            assert labels == {}, e.id
    assert checked >= 2


def test_export_of_a_prediction_drops_only_the_panels_a_pattern_cannot_hold(tiny_dataset):
    from reweaver.predict import export_dropping_bad_panels
    from reweaver.structures import Panel
    e = next(x for x in index_dataset(tiny_dataset, "all").entries if x.id == "rand_3MX8P0MTR6")
    a = load_npz(e)
    g = garment_from_targets(targets_from_arrays(a))
    broken = g.panels[1].edges.copy()
    broken[0] += 0.5                                    # its loop no longer closes
    g.panels[1] = Panel(broken, g.panels[1].curves, g.panels[1].scale)
    g.panels[2] = Panel(g.panels[2].edges[:1], g.panels[2].curves[:1], g.panels[2].scale)
    # panel 3: its first edge bulges inwards right across the panel (ends kept: the loop closes)
    crossed = g.panels[3].edges.copy()
    e0 = crossed[0]
    chord = e0[-1] - e0[0]
    normal = np.array([-chord[1], chord[0]]) / np.linalg.norm(chord)
    if normal @ (-(e0[0] + e0[-1]) / 2) < 0:               # towards the panel's centre (origin)
        normal = -normal
    tt = np.linspace(0.0, 1.0, len(e0))[:, None]
    crossed[0] = e0[0] + tt * chord + 3.0 * np.sin(np.pi * tt) * normal
    g.panels[3] = Panel(crossed, g.panels[3].curves, g.panels[3].scale)
    spec, dropped = export_dropping_bad_panels(g, a["norm_center"], float(a["norm_scale"][0]),
                                               "x", {})
    assert sorted(d["panel"] for d in dropped) == [1, 2, 3]
    assert "does not close" in next(d for d in dropped if d["panel"] == 1)["reason"]
    assert "crosses itself" in next(d for d in dropped if d["panel"] == 3)["reason"]
    assert sorted(spec["pattern"]["panels"]) == sorted(f"panel_{k}" for k in (0, 4, 5))
    # every panel refused: the error names each one's reason, not only the last one's
    from reweaver.errors import ReweaverError
    g.panels = [g.panels[1], g.panels[3]]
    g.patch_points, g.adjacency = g.patch_points[[1, 3]], g.adjacency[[1, 3]]
    with pytest.raises(ReweaverError) as err:
        export_dropping_bad_panels(g, a["norm_center"], float(a["norm_scale"][0]), "x", {})
    msg = str(err.value)
    assert "no panel can be exported" in msg and "panel 0:" in msg and "panel 1:" in msg
    assert "does not close" in msg and "crosses itself" in msg
