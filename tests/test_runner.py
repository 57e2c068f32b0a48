"""controller.runner: running a cell from Python, against the real simulator over real Zenoh,
with classifier models bound in memory (no YAML written)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bus.testing import free_port
from controller import runner
from controller.runlog import read_events

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "cells" / "pih_single_arm.yaml"
MODELS = ROOT / "models" / "pih_single_arm"


def _yaml_files(*roots: Path) -> dict[Path, bytes]:
    return {p: p.read_bytes() for r in roots for p in sorted(r.rglob("*.y*ml"))}


@pytest.mark.slow  # one simulated cycle: about 10 s with the simulator's start
def test_run_cell_binds_a_model_in_memory_and_returns_the_summary(tmp_path: Path) -> None:
    before = _yaml_files(ROOT / "cells")
    cell = runner.load(CELL)
    seen: list[tuple[int, int]] = []
    summary = runner.run_cell(
        cell, cycles=1, seed=3, endpoint=f"tcp/127.0.0.1:{free_port()}", runs_root=tmp_path / "runs",
        record=False, progress=lambda r, rs: seen.append((r.cycle, len(rs))),
        models={"other_orientation": MODELS / "threshold_orientation"},  # a name the cell does not have
        bindings={"t1_classified": "other_orientation"},
    )
    assert seen == [(0, 1)]
    assert summary.cycles == 1 and len(summary.results) == 1
    assert sum(summary.outcomes.values()) == 1
    assert summary.success_ratio == float(summary.results[0].success)
    assert summary.mean_steps == summary.results[0].steps > 0
    run_dir = summary.run_dir
    assert run_dir.parent == tmp_path / "runs"
    assert json.loads((run_dir / "summary.json").read_text()) == summary.to_dict()
    # the run decided with the override, and says so
    models = json.loads((run_dir / "models.json").read_text())
    assert models["other_orientation"]["type"] == "threshold"
    assert models["other_orientation"]["model"] == str(MODELS / "threshold_orientation")
    assert models["other_orientation"]["sha256"]
    overrides = json.loads((run_dir / "overrides.json").read_text())
    assert overrides["bindings"] == {"t1_classified": "other_orientation"}
    t1 = [e for e in read_events(run_dir) if e.get("type") == "decision" and e.get("name") == "t1_classified"]
    assert t1 and {e["classifier"] for e in t1} == {"other_orientation"}
    # no YAML written: the cell files are as they were, the only YAML of the run is the
    # cell file it kept, byte for byte, and the loaded cell was not changed
    assert _yaml_files(ROOT / "cells") == before
    assert _yaml_files(tmp_path) == {run_dir / "cell.yaml": CELL.read_bytes()}
    assert "other_orientation" not in cell.spec.classifiers
    assert cell.spec.bindings == runner.load(CELL).spec.bindings
    assert not (run_dir / "run.mcap").exists()  # record=False


def test_with_overrides_copies_the_spec() -> None:
    cell = runner.load(CELL)
    out = runner.with_overrides(cell, models={"orientation_dnn": MODELS / "dnn_orientation",
                                              "new_one": MODELS / "threshold_centering"},
                                bindings={"r_classified": "new_one"})
    assert out is not cell and out.path == cell.path
    assert out.spec.classifiers["new_one"].type == "threshold"
    assert out.spec.classifiers["new_one"].model == str(MODELS / "threshold_centering")
    same = out.spec.classifiers["orientation_dnn"]
    assert same.type == cell.spec.classifiers["orientation_dnn"].type
    assert same.window_s == cell.spec.classifiers["orientation_dnn"].window_s
    assert out.spec.bindings == {**cell.spec.bindings, "r_classified": "new_one"}
    assert "new_one" not in cell.spec.classifiers and cell.spec.bindings["r_classified"] == "centering_dnn"
    assert runner.with_overrides(cell) is cell


def test_with_overrides_takes_a_sequence_model_as_a_new_stream(tmp_path: Path) -> None:
    import numpy as np

    import classifiers
    from controller.validate import check_loaded

    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 6))
    y = np.where(np.arange(400) < 200, "free", "contact")
    model = classifiers.SEQUENCES.create("window_rf", sample_rate_hz=1000.0, n_estimators=5).fit([x], [y])
    saved = classifiers.save_sequence(model, tmp_path / "contact")
    out = runner.with_overrides(runner.load(CELL), models={"contact": saved})
    assert out.spec.classifiers["contact"].type == "window_rf"
    models, problems = check_loaded(out)
    assert problems == [] and isinstance(models["contact"], classifiers.SequenceModel)
    # a directory that is not a model of either kind: one line naming its model.json
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "model.json").write_text('{"format": "other", "type": "x"}')
    with pytest.raises(runner.RunError, match=r"models\.junk: .*model\.json: not a petricell model"):
        runner.with_overrides(runner.load(CELL), models={"junk": tmp_path / "junk"})


def test_bad_overrides_are_one_line_run_errors(tmp_path: Path) -> None:
    with pytest.raises(runner.RunError, match=r"models\.x: .*nothing: not a model directory") as exc:
        runner.with_overrides(runner.load(CELL), models={"x": tmp_path / "nothing"})
    assert "\n" not in str(exc.value)
    # a binding to a classifier the cell has not: the checks of cell validate, before any run
    with pytest.raises(runner.RunError, match=r"bindings\.t1_classified: no classifier 'ghost'"):
        runner.CellRun(CELL, bindings={"t1_classified": "ghost"}, runs_root=tmp_path)
    assert not (tmp_path / "runs").exists() and list(tmp_path.iterdir()) == []
    bad = tmp_path / "bad.yaml"
    bad.write_text("cell: x\n")
    with pytest.raises(runner.RunError, match=r"bad\.yaml:1:1: hardware: required key is missing"):
        runner.run_cell(bad)


def test_summary_labels_failures_by_injected_error() -> None:
    from controller.controller import CycleResult

    results = [
        CycleResult(0, "success", True, 6, 2.0, 1.0),
        CycleResult(1, "failed", False, 9, 4.0, 1.0, injection={"hole_offset_m": [0.004, 0.0]}),
        CycleResult(2, "timeout", False, 3, 6.0, 1.0, injection={"error_class": 3}),
    ]
    s = runner.summarise(results, 12.345, Path("/r"))
    assert s.to_dict() == {"ended": "completed", "reason": None, "cycles": 3, "success_ratio": 0.3333,
                           "mean_steps": 6.0, "mean_cycle_s": 4.0, "wall_s": 12.35,
                           "failures": {"class 3": 1, "offset +4.0,+0.0 mm": 1}, "stopped": 0,
                           "outcomes": {"success": 1, "failed": 1, "timeout": 1}, "run_dir": "/r"}


def test_experiments_use_the_public_run_api_only() -> None:
    """experiments/ reaches the controller through controller.runner alone: no CLI, no cell
    subprocess, no YAML editing."""
    import ast

    for path in sorted((ROOT / "experiments").glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            for name in names:
                assert not name.startswith("controller") or name == "controller.runner", (path.name, name)
                assert name != "yaml", path.name
        assert "controller.cli" not in path.read_text(), path.name


def test_cli_collect_into_another_dataset_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from controller.cli.main import main
    from experiments.campaign import Campaign

    Campaign.open(CELL, task="centering", samples=2, seed=0, out=tmp_path / "ds")  # creates it
    code = main(["collect", str(CELL), "--campaign", "seed002", "--task", "orientation", "--samples", "2",
                 "--out", str(tmp_path / "ds")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "not a orientation dataset" in err
    assert not (tmp_path / "runs").exists()  # refused before any run began


@pytest.mark.slow
def test_a_second_run_of_a_cell_on_its_endpoint_is_refused(tmp_path: Path) -> None:
    """A driver of the same cell already on the endpoint (another run's simulator): the run
    refuses before it starts a simulator of its own, instead of driving the other one."""
    import subprocess
    import sys

    from fastcell import fast_cell
    from waiting import wait_until

    cell, endpoint = fast_cell(tmp_path)
    other = subprocess.Popen([sys.executable, "-m", "controller.cli.main", "sim", str(cell), "--listen", endpoint],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        from bus.session import open_session

        probe = open_session({"endpoint": endpoint})
        try:
            wait_until(lambda: bool(list(probe.liveliness().get("petricell/v1/pih_single_arm/alive/driver/*",
                                                                  timeout=0.5))),
                       timeout=60.0, what="the other simulator on the bus")
        finally:
            probe.close()
        with pytest.raises(runner.RunError, match="a driver 'sim' of cell 'pih_single_arm' is already on"):
            runner.run_cell(cell, cycles=1, endpoint=endpoint, runs_root=tmp_path / "runs", record=False)
    finally:
        other.terminate()
        other.wait(timeout=30)
