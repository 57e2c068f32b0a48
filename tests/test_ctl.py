"""``cell ctl``: operator commands to a real controller over real Zenoh on loopback.

The controller here is idle (no simulator is needed for its command queryable): commands that
need a running cycle are refused, which is what these tests check; accepted pause/resume on a
running cycle are in tests/test_monitor.py.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from bus.testing import open_listener
from controller.cellfile import load_cell
from controller.controller import Controller
from controller.validate import check_loaded

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "cells" / "pih_single_arm.yaml"


@pytest.fixture(scope="module")
def endpoint(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A rendezvous session and an idle controller of pih_single_arm connected to it."""
    hub, port = open_listener()
    ep = f"tcp/127.0.0.1:{port}"
    from bus.session import open_session

    session = open_session({"endpoint": ep})
    cell = load_cell(CELL)
    models, problems = check_loaded(cell)
    assert problems == []
    ctl = Controller(cell, session, models, runs_root=tmp_path_factory.mktemp("runs"))
    try:
        yield ep
    finally:
        ctl.close()
        session.close()
        hub.close()


def cell_ctl(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "controller.cli.main", "ctl", *args],
                          capture_output=True, text=True, timeout=60)


def one_line_error(proc: subprocess.CompletedProcess[str], *parts: str) -> None:
    assert proc.returncode == 2, proc
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cell: error: ctl "), proc.stderr
    assert "Traceback" not in proc.stderr
    for part in parts:
        assert part in lines[0], lines[0]
    assert proc.stdout == ""


@pytest.mark.parametrize("command, reason", [
    ("resume", "not paused"), ("step", "step needs a paused cell"), ("abort", "no cycle is running"),
    ("pause", "not running"),
])
def test_refusals_exit_2_with_the_controllers_reason(endpoint: str, command: str, reason: str) -> None:
    one_line_error(cell_ctl("pih_single_arm", command, "--connect", endpoint), "rejected", reason)


def test_swap_of_an_unknown_transition_is_refused(endpoint: str) -> None:
    one_line_error(cell_ctl("pih_single_arm", "swap", "no_such_t", "orientation", "--connect", endpoint),
                   "rejected", "no_such_t")


def test_swap_accepted_prints_the_reply_detail(endpoint: str) -> None:
    proc = cell_ctl("pih_single_arm", "swap", "t1_classified", "orientation_dnn", "--connect", endpoint)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == {"transition": "t1_classified", "classifier": "orientation_dnn"}


def test_no_controller_is_a_one_line_error_within_the_timeout(endpoint: str) -> None:
    t0 = time.monotonic()
    one_line_error(cell_ctl("nobody_here", "pause", "--connect", endpoint, "--timeout", "1"),
                   "no controller of cell 'nobody_here'")
    assert time.monotonic() - t0 < 15


@pytest.mark.parametrize("args, part", [
    (["pih_single_arm", "swap", "t1"], "needs TRANSITION CLASSIFIER"),
    (["pih_single_arm", "pause", "extra"], "takes no argument"),
    (["bad/cell", "pause"], "cell_id"),
    (["pih_single_arm", "pause", "--connect", "nonsense"], "endpoint"),
])
def test_bad_arguments_are_one_line_errors(args: list[str], part: str) -> None:
    one_line_error(cell_ctl(*args), part)


def test_unknown_command_is_refused_by_the_parser() -> None:
    proc = cell_ctl("pih_single_arm", "explode")
    assert proc.returncode == 2 and "invalid choice" in proc.stderr
