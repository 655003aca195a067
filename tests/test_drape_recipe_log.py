"""drape_with_recipes logs each recipe attempt (gcdts.drape.pipeline's module logger, INFO):
which recipe, whether it passed every gate or which gates it missed; skipped recipes at DEBUG.
The solver is stood in for (the recipe order and the logging are what is tested)."""

from __future__ import annotations

import logging
from types import SimpleNamespace

from gcdts.drape import pipeline


def test_recipe_attempts_are_logged(monkeypatch, caplog):
    outcomes = iter([(["seam gap 2.1 cm > 1.0 cm"], ["seam"]), ([], [])])

    def fake_drape(box, bv, bf, config, sdf, waist_level_cm, coarse_cache):
        failures, kinds = next(outcomes)
        return SimpleNamespace(ok=not failures, failures=failures,
                               quality=SimpleNamespace(failure_kinds=kinds, body_crossings=0,
                                                       self_crossings=0, median_body_cm=0.5,
                                                       stretch_ok_fraction=1.0),
                               solver={"frames": 42}, seconds={"simulate": 1.0, "measure": 0.1})

    monkeypatch.setattr(pipeline, "drape_box_mesh", fake_drape)
    with caplog.at_level(logging.DEBUG, logger="gcdts.drape.pipeline"):
        r = pipeline.drape_with_recipes(None, None, None, sdf=object(),
                                        recipes=["coarse-vbd", "soft-vbd", "limited-vbd"])
    assert r.solver["recipe"] == "limited-vbd"
    msgs = [(rec.levelno, rec.getMessage()) for rec in caplog.records
            if rec.name == "gcdts.drape.pipeline"]
    assert msgs == [
        (logging.INFO, "drape attempt 1: recipe coarse-vbd"),
        (logging.INFO, "recipe coarse-vbd: missed seam gap 2.1 cm > 1.0 cm (42 frames, 1.0 s)"),
        (logging.DEBUG, "recipe soft-vbd skipped: it targets none of the gates missed (seam)"),
        (logging.INFO, "drape attempt 2: recipe limited-vbd"),
        (logging.INFO, "recipe limited-vbd: every gate passed (42 frames, 1.0 s)")]


def test_a_failed_garments_error_names_what_every_attempt_missed(monkeypatch):
    """Every recipe missed: the error quotes the kept (first) drape's misses and then what each
    attempt missed, so fallbacks that got past the first miss do not read as if they had not."""
    outcomes = iter([(["7228 cloth self-intersections"], ["self"]),
                     (["did not settle in 270 frames"], ["settle"]),
                     (["did not settle in 270 frames"], ["settle"])])

    def fake_drape(box, bv, bf, config, sdf, waist_level_cm, coarse_cache):
        failures, kinds = next(outcomes)
        return SimpleNamespace(ok=False, failures=failures,
                               quality=SimpleNamespace(failure_kinds=kinds, body_crossings=0,
                                                       self_crossings=7228, median_body_cm=0.5,
                                                       stretch_ok_fraction=1.0),
                               solver={"frames": 42}, seconds={"simulate": 1.0, "measure": 0.1})

    monkeypatch.setattr(pipeline, "drape_box_mesh", fake_drape)
    r = pipeline.drape_with_recipes(None, None, None, sdf=object(),
                                    recipes=["coarse-vbd", "contact-vbd", "contact-plain-vbd"])
    assert pipeline.failure_message(r) == (
        "quality gates missed: 7228 cloth self-intersections (attempts: coarse-vbd missed self, "
        "contact-vbd missed settle, contact-plain-vbd missed settle)")
    # one attempt: its misses only
    r.solver["attempts"] = r.solver["attempts"][:1]
    assert pipeline.failure_message(r) == "quality gates missed: 7228 cloth self-intersections"
