"""GarmentCodeData's static-equilibrium rule: the default settle test (--solver-set
settle_rule=p95 gives the earlier speed test)."""

from __future__ import annotations

import click
import numpy as np
import pytest

from gcdts.cli.drape import parse_solver_set
from gcdts.drape.newton_solver import non_static_share


def test_non_static_share_is_gcd_l1_test_in_cm():
    d = np.zeros((200, 3))
    assert non_static_share(d) == 0.0
    # 0.011 cm along each axis: L1 0.033 cm > 0.03 although the Euclidean step is 0.019 cm
    d[:3] = 0.011e-2
    assert non_static_share(d) == pytest.approx(3 / 200)
    # exactly GCD's threshold is still static; negative moves count by magnitude
    d[:3] = [-0.03e-2, 0.0, 0.0]
    assert non_static_share(d) == 0.0
    d[:3] = [-0.0301e-2, 0.0, 0.0]
    assert non_static_share(d) == pytest.approx(0.015)
    # GCD's static test: fewer than 1.5% non-static → 3 of 200 (1.5%) is not static, 2 is
    assert not non_static_share(d) < 0.015
    d[2] = 0.0
    assert non_static_share(d) < 0.015


def test_settle_rule_is_checked_on_the_command_line():
    assert parse_solver_set(["settle_rule=gcd", "static_threshold_cm=0.05"]) == \
        {"settle_rule": "gcd", "static_threshold_cm": 0.05}
    with pytest.raises(click.BadParameter, match="settle_rule is one of p95, gcd"):
        parse_solver_set(["settle_rule=fast"])


def test_gcd_rule_is_the_default_and_the_coarse_stage_keeps_its_schedule(monkeypatch):
    """A drape is accepted as settled by GCD's static rule; the coarse VBD stage (a schedule, not
    the acceptance) still stops by the speed test and never runs VBD self-contact."""
    from gcdts.drape import newton_solver, pipeline
    from gcdts.drape.newton_solver import NewtonConfig
    assert NewtonConfig().settle_rule == "gcd"
    assert NewtonConfig().static_threshold_cm == 0.03 and NewtonConfig().static_percent == 1.5
    seen = []

    def fake_simulate(positions, faces, uv, pfaces, bv, bf, attach, cfg, waist_height=None, resume=None):
        seen.append(cfg)
        return newton_solver.SimResult(np.asarray(positions, float), 3, 0.0, True, 0.0)

    monkeypatch.setattr(newton_solver, "simulate", fake_simulate)
    from gcdts.drape.boxmesh import build_box_mesh
    from gcdts.pattern import load_pattern
    from pathlib import Path
    spec = Path(__file__).resolve().parents[1] / "gcdts" / "data" / "examples"
    box = build_box_mesh(load_pattern(spec / "skirt_2panel_specification.json"), 2.0)
    cfg = NewtonConfig(**pipeline.CONTACT_VBD)
    pipeline._coarse_then_fine(box, pipeline.rest_coordinates(box) / 100, np.zeros(0, int),
                               np.zeros((3, 3)), np.zeros((1, 3), int), cfg, None)
    coarse, settle = seen
    assert coarse.solver == "vbd" and coarse.settle_rule == "p95" and not coarse.self_contact
    assert settle.solver == "style3d" and settle.settle_rule == "gcd" and settle.self_contact
    assert settle.self_contact_last == 200 and coarse.self_contact_last == 0
    # contact-vbd differs from coarse-vbd only in its settle: one coarse drape serves both
    seen.clear()
    cache: dict = {}
    for recipe in (pipeline.COARSE_VBD, pipeline.CONTACT_VBD):
        pipeline._coarse_then_fine(box, pipeline.rest_coordinates(box) / 100, np.zeros(0, int),
                                   np.zeros((3, 3)), np.zeros((1, 3), int),
                                   NewtonConfig(**recipe), None, cache)
    # one coarse drape (and one record of the crossings it carries into the settle)
    assert sorted(k[0] == "start" for k in cache) == [False, True]
    assert [c.solver for c in seen] == ["vbd", "style3d", "style3d"]
