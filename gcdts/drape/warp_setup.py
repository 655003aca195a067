"""Warp started quietly, once, for the drape's kernels (newton_solver, intersect, strain)."""

from __future__ import annotations


def quiet_warp(with_newton: bool = False):
    """``warp``, initialised with its start-up, kernel-load and timer messages off (they print
    to stdout on every drape and into the benchmarks' tables); ``with_newton`` also imports
    Newton (a few seconds) before silencing again, as its import may log."""
    import warp as wp
    wp.config.quiet = True
    wp.init()
    if with_newton:
        import newton  # noqa: F401
    wp.config.quiet = True
    wp.ScopedTimer.enabled = False
    return wp
