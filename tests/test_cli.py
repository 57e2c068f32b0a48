"""The ``cell`` entry point: version, help, one-line errors."""

from __future__ import annotations

import subprocess
import sys

from controller import __version__
from controller.cli.main import main


def run_cell(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "controller.cli.main", *args], capture_output=True, text=True, timeout=60
    )


def test_version_prints_package_version() -> None:
    proc = run_cell("--version")
    assert proc.returncode == 0
    assert __version__ in proc.stdout
    assert __version__ != "0.0.0+unknown"


def test_help_lists_global_options() -> None:
    proc = run_cell("--help")
    assert proc.returncode == 0
    assert "--log-level" in proc.stdout


def test_unknown_subcommand_is_one_line_exit_2() -> None:
    proc = run_cell("nonsense")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("cell: error: ")
    assert "Traceback" not in proc.stderr


def test_bad_log_level_is_one_line() -> None:
    proc = run_cell("--log-level", "loud")
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0


def test_main_returns_code_without_exiting(capsys) -> None:
    assert main(["nonsense"]) == 2
    assert capsys.readouterr().err.startswith("cell: error:")


def test_collect_lists_the_campaign_tasks() -> None:
    """``cell collect`` names the tasks without importing the campaign (fast --help)."""
    from controller.cli.commands import collect
    from experiments import campaign

    assert collect.TASKS == campaign.TASKS
