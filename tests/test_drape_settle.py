"""GarmentCodeData's static-equilibrium rule (opt-in: --solver-set settle_rule=gcd)."""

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
