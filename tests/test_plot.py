"""``cell plot``: force norms from a run log's skill results, firings and cycles laid out."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from controller.observe.plot import collect, sensor_order

ROOT = Path(__file__).resolve().parents[1]


def _log() -> list[dict]:
    ft = [3.0, 4.0, 0.0, 0, 0, 0, 0.0, 0.0, -10.0, 0, 0, 0]
    return [
        {"seq": 0, "wall": 0, "t": 1.0, "type": "cycle", "cycle": 0},
        {"seq": 1, "wall": 0, "t": 3.0, "type": "skill", "name": "approach", "what": "done", "ft": ft},
        {"seq": 2, "wall": 0, "t": 3.0, "type": "firing", "name": "t1_contact"},
        {"seq": 3, "wall": 0, "t": 5.0, "type": "cycle.end", "cycle": 0, "outcome": "success"},
        {"seq": 4, "wall": 0, "t": 0.5, "type": "cycle", "cycle": 1},  # the driver clock restarted
        {"seq": 5, "wall": 0, "t": 1.5, "type": "firing", "name": "t1_no_contact"},
        {"seq": 6, "wall": 0, "t": 2.5, "type": "cycle.end", "cycle": 1, "outcome": "failed"},
    ]


def _run_dir(tmp_path: Path) -> Path:
    run = tmp_path / "run"
    run.mkdir()
    (run / "events.jsonl").write_text("".join(json.dumps(r) + "\n" for r in _log()))
    shutil.copy(ROOT / "cells" / "pih_single_arm.yaml", run / "cell.yaml")
    return run


def test_collect_lays_cycles_end_to_end(tmp_path: Path) -> None:
    run = _run_dir(tmp_path)
    sensors = sensor_order(run)
    assert sensors == ["wrist", "fixture"]
    s = collect(_log(), sensors)
    assert s.points == {"wrist": [(2.0, 5.0)], "fixture": [(2.0, 10.0)]}
    assert s.firings == [(2.0, "t1_contact"), (5.0, "t1_no_contact")]
    assert s.cycles == [(0.0, 4.0, 0, "success"), (4.0, 6.0, 1, "failed")]


def cell(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "controller.cli.main", *args], capture_output=True, text=True, timeout=60)


def test_cli_writes_a_png(tmp_path: Path) -> None:
    out = tmp_path / "p.png"
    p = cell("plot", str(_run_dir(tmp_path)), "-o", str(out))
    assert p.returncode == 0, p.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("bad, part", [("nodir", "no events.jsonl"), ("x.gif", "must end in")])
def test_cli_errors_are_one_line(tmp_path: Path, bad: str, part: str) -> None:
    run = _run_dir(tmp_path)
    args = [str(tmp_path / "nodir"), "-o", str(tmp_path / "p.png")] if bad == "nodir" else [str(run), "-o", str(tmp_path / bad)]
    p = cell("plot", *args)
    assert p.returncode == 2 and part in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_damaged_log_is_one_line_naming_the_line(tmp_path: Path) -> None:
    run = _run_dir(tmp_path)
    with (run / "events.jsonl").open("a") as fh:
        fh.write("{not json\n{}\n")
    p = cell("plot", str(run), "-o", str(tmp_path / "p.png"))
    assert p.returncode == 2 and "events.jsonl:8" in p.stderr, p.stderr
