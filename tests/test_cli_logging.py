"""``gcdts -v / -vv / -q``: the level of the ``gcdts`` loggers (module loggers of the executor,
the drape recipes, the batches), written on stderr through tqdm so bars stay whole."""

from __future__ import annotations

import logging

import pytest
from click.testing import CliRunner

from gcdts.cli import log_level, main
from test_annotate_synthetic import EXAMPLES, make_gcd_sample


@pytest.mark.parametrize("args,level", [((), logging.WARNING), (("-v",), logging.INFO),
                                        (("-vv",), logging.DEBUG), (("-q",), logging.ERROR)])
def test_flags_set_the_level(args, level):
    res = CliRunner().invoke(main, [*args, "annotate", "--help"])
    assert res.exit_code == 0
    assert logging.getLogger("gcdts").level == level
    assert log_level(args.count("-v") + 2 * args.count("-vv"), "-q" in args) == level


def test_v_and_q_exclude_each_other():
    res = CliRunner().invoke(main, ["-v", "-q", "annotate", "--help"])
    assert res.exit_code == 2 and "exclude each other" in res.output


def test_worker_events_are_logged_with_vv_only(tmp_path):
    make_gcd_sample(EXAMPLES / "skirt_2panel_specification.json", tmp_path / "g", "skirt")
    runner = CliRunner()
    quiet = runner.invoke(main, ["annotate", "--garments", str(tmp_path / "g"), "--out",
                                 str(tmp_path / "a")])
    assert quiet.exit_code == 0 and "worker 0 started" not in quiet.output
    loud = runner.invoke(main, ["-vv", "annotate", "--garments", str(tmp_path / "g"), "--out",
                                str(tmp_path / "b")])
    assert loud.exit_code == 0
    assert "DEBUG gcdts.dataset.executor: worker 0 started" in loud.output
    # one handler, however often the group runs
    handlers = [h for h in logging.getLogger("gcdts").handlers if type(h).__name__ == "_TqdmHandler"]
    assert len(handlers) == 1
    runner.invoke(main, ["annotate", "--help"])      # back to the default for other tests
    assert logging.getLogger("gcdts").level == logging.WARNING
