"""Issue 16's experiments, small and real: seed 001 section VI, seed 000 section 4.3 and the
autonomy curve against the simulator, their results.json keys and their markdown."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from experiments import learning
from fastcell import fast_cell

pytestmark = pytest.mark.slow


def test_seed001_generalises_from_demonstrated_grasps(tmp_path: Path) -> None:
    cell, _ = fast_cell(tmp_path)
    f = learning.seed001(cell, tmp_path / "work", demo_offsets_m=(-0.0045, 0.0045), trials=2, seed=3)
    assert f["trials"] == 2 and f["demonstrations"] == 2, f  # both grasps fail straight: both taught
    assert 0.0 <= f["success_rate"] <= 1.0 and f["paper"] == {"success_rate": 0.82, "trials": 50}
    for e in f["episodes"]:  # no operator in the trials: a failure is solved from the store or not at all
        assert e["demonstrated"] == 0 and abs(e["grasp_offset_mm"][1]) <= 4.5
    pub = learning.public_results({"seed001": f})
    assert set(pub["seed001"]) >= {"success_rate", "trials"}
    assert "seed 001" in learning.section({"seed001": f}) and "82%" in learning.section({"seed001": f})


def test_seed000_steps_and_the_autonomy_curve(tmp_path: Path) -> None:
    """Section 4.3 with the shipped context forest naming each failure (its direction the
    lookup's label prefix, the demonstrations stored with their paths), then the curve."""
    cell, _ = fast_cell(tmp_path)
    model = Path(__file__).resolve().parents[1] / "models" / "pih_single_arm" / "pct_context"
    s = learning.seed000(cell, tmp_path / "s0", context_model=model)
    assert [x["step"] for x in s["steps"]] == [x[0] for x in learning.SEED000_STEPS]
    assert [x["context"] for x in s["steps"]] == [["x", "x-"], ["x", "x-"], ["x", "x+"], ["x", "x-"]], s
    assert s["steps"][3]["from_store"] and s["solved"][3], s  # 5 mm: from the x- strategies
    from skills.learning.store import SqliteStore

    with SqliteStore(tmp_path / "s0" / "strategies.sqlite") as store:
        paths = sorted(tuple(x.labels) for x in store.find("pih_single_arm", "insert"))
    assert paths == [("x", "x+", "4"), ("x", "x-", "6")]
    assert s["steps"][0]["demonstrated"] and s["steps"][0]["solved"], s
    assert s["steps"][1]["from_store"] and not s["steps"][1]["demonstrated"], s  # the same failure again
    assert not s["steps"][3]["demonstrated"]  # no operator for 5 mm: the store or nothing
    a = learning.autonomy(cell, tmp_path / "a", episodes=3, after=1)
    assert [c["episode"] for c in a["curve"]] == [0, 1, 2]
    assert a["curve"][0]["demonstrations"] == 1 and a["demonstrations"] == a["curve"][-1]["demonstrations"]
    pub = learning.public_results({"seed000": s, "autonomy": a})
    assert pub["seed000_sec43"]["solved"] == s["solved"] and len(pub["autonomy"]["curve"]) == 3
    assert "after_20_demonstrations" in pub["autonomy"]
    text = learning.section({"seed000": s, "autonomy": a})
    assert "x/-/5 by LWR" in text and "Autonomy over 3 episodes" in text
    assert "x/x-" in text and "named by the `pct` forest" in text


def test_bad_arguments_are_one_line(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "experiments.learning", "seed001", "--trials", "0"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    missing = tmp_path / "nope.yaml"
    proc = subprocess.run([sys.executable, "-m", "experiments.learning", "seed000", "--cell", str(missing),
                           "--work", str(tmp_path / "w")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and re.search(r"nope\.yaml", proc.stderr) and "Traceback" not in proc.stderr, proc.stderr

