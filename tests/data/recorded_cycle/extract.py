"""Make this folder's data from a run directory of ``cell run`` (see README.md).

``python tests/data/recorded_cycle/extract.py RUN_DIR`` writes ``ft.npz`` (every F/T sample of
the run's first cycle, per sensor), ``arm.json`` (every arm state of it) and ``run.json`` (the
cycle's start, seed, injection, the controller's command ids per arm in order, its firings,
decisions and outcome), read from the run's ``run.mcap`` and ``events.jsonl``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from controller.observe.recording.reader import ft_streams, read_messages
from controller.runlog import read_events

HERE = Path(__file__).parent
MARGIN_S = 0.05  # samples kept before the cycle's start and after its end


def main(run_dir: Path) -> None:
    events = list(read_events(run_dir))
    cycle = next(e for e in events if e["type"] == "cycle" and e["cycle"] == 0)
    end = next(e for e in events if e["type"] == "cycle.end" and e["cycle"] == 0)
    t0, t1 = float(cycle["t"]) - MARGIN_S, float(end["t"]) + MARGIN_S
    # the sim streamed before its reset, on the same clock range: keep what came after it began
    begun_ns = int(next(e for e in events if e["type"] == "lifecycle" and e["new"] == "starting")["wall"] * 1e9)
    in_cycle = [e for e in events if e["wall"] * 1e9 >= begun_ns and t0 <= float(e.get("t") or 0) <= t1]
    commands: dict[str, list[int]] = {}
    for e in in_cycle:
        if e["type"] == "command":
            arm = e["name"].split("/hw/arm/", 1)[1].split("/", 1)[0]
            commands.setdefault(arm, []).append(int(e["id"]))
    arrays: dict[str, np.ndarray] = {}
    for sensor, stream in ft_streams(run_dir / "run.mcap").items():
        keep = (stream.t >= t0) & (stream.t <= t1) & (stream.log_ns >= begun_ns)
        arrays[f"{sensor}_t"] = stream.t[keep]
        arrays[f"{sensor}_w"] = stream.wrench[keep]
        arrays[f"{sensor}_batch"] = stream.seq[keep]
    np.savez_compressed(HERE / "ft.npz", **arrays)
    arm: dict[str, list[dict]] = {}
    for rec in read_messages(run_dir / "run.mcap"):
        if rec.topic.startswith("/arm/") and rec.log_ns >= begun_ns and t0 <= float(rec.data["t"]) <= t1:
            arm.setdefault(rec.topic.split("/")[2], []).append(rec.data)
    (HERE / "arm.json").write_text(json.dumps(arm, separators=(",", ":")))
    run = {
        "source": "cell run cells/pih_single_arm.yaml --cycles 1 --seed 5",
        "cycle_t": float(cycle["t"]), "seed": cycle["seed"], "injection": cycle["injection"],
        "end_t": float(end["t"]), "outcome": end["outcome"], "steps": end["steps"],
        "commands": commands,
        "firings": [e["name"] for e in in_cycle if e["type"] == "firing"],
        "decisions": [[e["name"], e["classifier"], e["label"]] for e in in_cycle if e["type"] == "decision"],
    }
    (HERE / "run.json").write_text(json.dumps(run, indent=1))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
