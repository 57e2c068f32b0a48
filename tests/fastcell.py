"""A copy of the shipped single-arm cell for run-ending tests: the same nets, sim and skills, but
only its threshold classifiers (no torch to import: ``cell run`` starts seconds sooner), on a
free port, in a directory of the test's own (nets and models copied beside it)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from bus.testing import free_port

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "cells" / "pih_single_arm.yaml"


def fast_cell(where: Path, *, cycle_timeout_s: float | None = None, cycles: int = 1,
              stale_sensor_s: float | None = None) -> tuple[Path, str]:
    """Write the cell (``where/cells/pih_fast.yaml``, its nets in ``cells/nets``, its models in
    ``models/pih_single_arm``, as in the repository); its path and endpoint."""
    cells = where / "cells"
    shutil.copytree(ROOT / "cells" / "nets", cells / "nets")
    for name in ("threshold_orientation", "threshold_centering"):  # as in the repository: ../models
        shutil.copytree(ROOT / "models" / "pih_single_arm" / name, where / "models" / "pih_single_arm" / name)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    text = CELL.read_text()
    text = "\n".join(ln for ln in text.splitlines() if "_dnn:" not in ln)
    text = text.replace("bindings: {t1_classified: orientation_dnn, r_classified: centering_dnn}",
                        "bindings: {t1_classified: orientation, r_classified: centering}")
    text = text.replace("endpoint: tcp/127.0.0.1:7447", f"endpoint: {endpoint}")
    text = re.sub(r"(?m)^  cycles: \d+", f"  cycles: {cycles}", text)
    if cycle_timeout_s is not None:
        text = re.sub(r"(?m)^  cycle_timeout_s: [0-9.]+", f"  cycle_timeout_s: {cycle_timeout_s}", text)
    if stale_sensor_s is not None:
        text = re.sub(r"(?m)^  stale_sensor_s: [0-9.]+", f"  stale_sensor_s: {stale_sensor_s}", text)
    assert "_dnn" not in text and endpoint in text
    path = cells / "pih_fast.yaml"
    path.write_text(text + "\n")
    return path, endpoint


def children(pid: int) -> list[int]:
    """The live processes whose parent is ``pid`` (from /proc: no psutil in the project)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def cmdline(pid: int) -> str:
    """Process ``pid``'s command line, space-separated ('' once it is gone)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def shipped_cell_text(cell: Path = CELL) -> str:
    """The shipped cell's text without its ``nets.learning`` line: a copy that makes only
    ``nets.main`` reachable from elsewhere (as most tests' copies do) cannot reach that net."""
    return "".join(ln for ln in cell.read_text().splitlines(keepends=True) if not ln.startswith("  learning: nets/"))
