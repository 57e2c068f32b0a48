"""Insecure by exception: ``cell run`` refuses to listen beyond loopback without keys."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from bus.testing import free_port
from controller.security.policy import insecure_listen, is_loopback
from fastcell import shipped_cell_text

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("endpoint, loop", [
    ("tcp/127.0.0.1:7447", True), ("tcp/127.0.0.2:7447", True), ("tcp/[::1]:7447", True),
    ("tcp/localhost:7447", True), ("unixsock-stream//tmp/cell.sock", True),
    ("tcp/0.0.0.0:7447", False), ("tcp/[::]:7447", False), ("tls/10.213.0.1:7447", False),
    ("tcp/cell-host:7447", False),
])
def test_loopback_endpoints(endpoint: str, loop: bool) -> None:
    assert is_loopback(endpoint) is loop


def test_only_a_wide_listen_without_security_is_insecure() -> None:
    assert insecure_listen({"endpoint": "tcp/127.0.0.1:7447"}) is None
    assert insecure_listen({"listen": ["tcp/127.0.0.1:1", "tcp/0.0.0.0:2"]}) is not None
    assert insecure_listen({"endpoint": "tcp/0.0.0.0:7447", "security": {"keys": "K"}}) is None
    why = insecure_listen({"endpoint": "tcp/127.0.0.1:7447"}, "tcp/0.0.0.0:7447")
    assert why is not None and "tcp/0.0.0.0:7447 without bus.security" in why


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "controller.cli.main", "run",
                           str(ROOT / "cells" / "pih_single_arm.yaml"), "--cycles", "1", "--no-progress",
                           "--no-record", *args], capture_output=True, text=True, timeout=120)


def test_cell_run_refuses_a_wide_listen_without_keys_and_says_why(tmp_path: Path) -> None:
    p = _run("--endpoint", f"tcp/0.0.0.0:{free_port()}", "--runs", str(tmp_path / "runs"))
    assert p.returncode == 2
    last = p.stderr.strip().splitlines()[-1]
    assert last.startswith("cell: error: ") and "pih_single_arm.yaml:" in last
    assert "without bus.security" in last and "--allow-insecure-listen" in last
    assert not (tmp_path / "runs").exists()  # nothing ran


def test_a_cell_files_key_directory_is_relative_to_the_cell_file(tmp_path: Path, monkeypatch) -> None:
    from controller.cellfile import load_cell
    from controller.security.keys import KeyDir
    from controller.validate import check_cell

    here = tmp_path / "cellhome"
    text = shipped_cell_text()
    text = text.replace("nets/pih_insert.yaml", str(ROOT / "cells" / "nets" / "pih_insert.yaml"))
    text = text.replace("../models/", f"{ROOT / 'models'}/").replace("roots: [../models]", f"roots: [{ROOT}]")
    text = text.replace("  endpoint: tcp/127.0.0.1:7447\n", "  endpoint: tcp/127.0.0.1:7447\n  security: {keys: keys}\n")
    here.mkdir()
    (here / "cell.yaml").write_text(text)
    KeyDir(here / "keys").init(cell="pih_single_arm")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # a command run from another directory finds the same keys
    cell = load_cell(here / "cell.yaml")
    assert Path(cell.spec.bus.security.keys) == here / "keys"
    assert cell.spec.bus.settings()["security"]["keys"] == str(here / "keys")
    assert not [p for p in check_cell(here / "cell.yaml") if "bus" in p], check_cell(here / "cell.yaml")
