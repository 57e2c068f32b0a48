"""The shipped cells do their job: ``cell run`` of the single-arm cell, as a user runs it (a real
process, the real simulator, the shipped models), inserts the peg."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bus.testing import free_port

ROOT = Path(__file__).resolve().parent.parent
SEED = 1
"""The injected errors' seed: fixed, so a failure here is reproducible with the same command."""


@pytest.mark.slow
def test_the_single_arm_cell_inserts_the_peg(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "controller.cli.main", "run", str(ROOT / "cells" / "pih_single_arm.yaml"),
           "--cycles", "5", "--seed", str(SEED), "--no-record", "--no-progress",
           "--endpoint", f"tcp/127.0.0.1:{free_port()}", "--runs", str(tmp_path / "runs")]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    summary = json.loads(p.stdout)
    assert summary["cycles"] == 5, summary
    # the cell recovers from 4 mm errors in any of seed 002's directions: at least 4 of 5 (this
    # seed measured 5 of 5, twice, on a loaded 2-core machine; see the commit)
    assert summary["outcomes"].get("success", 0) >= 4, (summary, p.stderr[-3000:])
