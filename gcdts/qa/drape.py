"""A rendered sample's drape record: the quality figures its drape (``gcdts drape`` / ``synth``)
recorded in that run's manifest, for ``gcdts qa``'s distributions.

The median distance to the body, the body and self intersection counts and the stretch share are
recorded for every drape (gcdts.drape.metrics); the distance is no longer a gate, so QA shows how
it is distributed over the dataset. Garments that are GCD's own sims (no drape run) have none.
"""

from __future__ import annotations

import json
from pathlib import Path

# figure in the manifest's quality record -> name in qa.json's distributions
DRAPE_FIGURES = {"median_body_cm": "drape.median_body_cm", "body_crossings": "drape.body_crossings",
                 "self_crossings": "drape.self_crossings",
                 "stretch_ok_fraction": "drape.stretch_ok_fraction"}
_RUNS: dict[Path, dict[str, dict]] = {}


def _run_records(manifest: Path) -> dict[str, dict]:
    """id -> quality of the last finished drape/synth record of one run's manifest (read once
    per process; unreadable lines are skipped: QA reports on the dataset, not the run)."""
    got = _RUNS.get(manifest)
    if got is None:
        got = {}
        with open(manifest) as fh:
            for line in fh:
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if (isinstance(rec, dict) and rec.get("status") == "done"
                        and rec.get("stage") in ("drape", "synth") and isinstance(rec.get("quality"), dict)):
                    got[str(rec.get("id"))] = rec["quality"]
        _RUNS[manifest] = got
    return got


def drape_quality(sample_dir: str | Path) -> dict | None:
    """The drape quality record of the garment a rendered sample shows (its ``scene.json``'s
    ``garment.source`` folder, in a run whose ``manifest.jsonl`` lies two levels up), or None."""
    try:
        scene = json.loads((Path(sample_dir) / "scene.json").read_text())
        src = scene.get("garment", {}).get("source")
    except (OSError, json.JSONDecodeError, AttributeError):
        return None
    if not isinstance(src, str) or not src:
        return None
    folder = Path(src)
    manifest = folder.parent.parent / "manifest.jsonl"
    if not manifest.is_file():
        return None
    return _run_records(manifest.resolve()).get(folder.name)


def drape_values(sample_dir: str | Path) -> dict[str, list[float]]:
    """``{distribution name: [value]}`` of the sample's drape record (empty without one)."""
    q = drape_quality(sample_dir)
    if not q:
        return {}
    out = {}
    for key, name in DRAPE_FIGURES.items():
        x = q.get(key)
        if isinstance(x, (int, float)) and not isinstance(x, bool) and x >= 0:
            out[name] = [float(x)]
    return out
