"""The cell file's shape checks: every problem located as FILE:LINE:COL."""

from __future__ import annotations

from pathlib import Path

import pytest

from controller.cellfile import CellError, is_cell_file, load_cell
from controller.cellschema.bus import parse_endpoint
from fastcell import shipped_cell_text

ROOT = Path(__file__).resolve().parents[1]

GOOD = """\
cell: c1
hardware:
  arms:
    - name: arm
  ft_sensors:
    - {name: wrist, mount: arm}
skills:
  approach: {type: move_max, params: {f_max: 10}}
nets:
  main: net.yaml
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "cell.yaml"
    path.write_text(text)
    return path


def test_good_cell_loads(tmp_path: Path) -> None:
    cell = load_cell(write(tmp_path, GOOD))
    assert cell.spec.cell == "c1"
    assert cell.spec.wrist_sensor("arm") == "wrist"
    assert cell.spec.run.cycles == 1
    assert cell.where("skills", "approach", "params", "f_max").endswith(":8:46")
    assert is_cell_file(cell.path)


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        (GOOD.replace("main: net.yaml", "main: net.yaml\n  extra: 1"), 11, "nets.extra: unknown key"),
        (GOOD.replace("cell: c1", "cell: c1\nrun: {cycles: zero}"), 2, "run.cycles"),
        (GOOD.replace("nets:\n  main: net.yaml\n", ""), 1, "nets: required key is missing"),
        (GOOD.replace("cell: c1", "cell: 'bad name'"), 1, "cell:"),
        (GOOD.replace("  arms:\n    - name: arm\n", "  arms: []\n"), 3, "hardware.arms"),
        (GOOD.replace("cell: c1", "cell: c1\nbus: {mode: mesh}"), 2, "bus.mode: Input should be 'peer', 'client' or 'router'"),
        (GOOD.replace("cell: c1", "cell: c1\nbus: {endpoint: tcp/127.0.0.1}"), 2, "bus.endpoint: Value error, 'tcp/127.0.0.1': tcp needs HOST:PORT"),
        (GOOD.replace("cell: c1", "cell: c1\nbus:\n  listen: [tcp/127.0.0.1:1, 'tcp/h:70000']"), 3, "bus.listen[1]: Value error"),
        (GOOD.replace("cell: c1", "cell: c1\nbus:\n  connect: smtp/x:25"), 3, "unknown protocol 'smtp'"),
        (GOOD.replace("cell: c1", "cell: c1\nbus:\n  zenoh: {mode: client}"), 3, "bus.zenoh: Value error, mode: set it with the bus option"),
        (GOOD.replace("cell: c1", "cell: c1\nbus:\n  multicast_scouting: 'yes'"), 3, "bus.multicast_scouting"),
        (GOOD.replace("cell: c1", "cell: c1\nbus:\n  port: 7447"), 3, "bus.port: unknown key"),
    ],
)
def test_shape_problems_are_located(tmp_path: Path, text: str, line: int, words: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(CellError) as err:
        load_cell(path)
    first = err.value.problems[0]
    assert first.startswith(f"{path}:{line}:"), first
    assert words in first


def test_duplicate_keys_and_bad_yaml(tmp_path: Path) -> None:
    with pytest.raises(CellError, match=r":2:1: duplicate key 'cell'"):
        load_cell(write(tmp_path, "cell: a\ncell: b\n"))
    with pytest.raises(CellError, match=r"cell.yaml:\d+:\d+:"):
        load_cell(write(tmp_path, "cell: [unclosed\n"))
    with pytest.raises(CellError, match="cannot read"):
        load_cell(tmp_path / "missing.yaml")

# the loader's own tests (keys stay strings, unsafe tags, merges...): tests/test_petri_yamlpos.py


def test_bus_block_is_typed(tmp_path: Path) -> None:
    text = GOOD.replace("cell: c1", "cell: c1\nbus:\n  mode: client\n  connect: tcp/[::1]:7447\n"
                        "  zenoh: {transport: {link: {tx: {lease: 5000}}}}")
    bus = load_cell(write(tmp_path, text)).spec.bus
    assert bus.mode == "client" and bus.connect == ["tcp/[::1]:7447"]
    # what bus.session.open_session takes: the keys written, nothing filled in
    assert dict(bus) == bus.settings() == {"mode": "client", "connect": ["tcp/[::1]:7447"],
                                           "zenoh": {"transport": {"link": {"tx": {"lease": 5000}}}}}
    assert dict(load_cell(write(tmp_path, GOOD)).spec.bus) == {}


@pytest.mark.parametrize(
    ("endpoint", "parsed"),
    [
        ("tcp/127.0.0.1:7447", ("tcp", "127.0.0.1", 7447)),
        ("udp/localhost:0", ("udp", "localhost", 0)),
        ("tls/[fe80::1]:443?iface=eth0", ("tls", "fe80::1", 443)),
        ("unixsock-stream//tmp/zenoh.sock", ("unixsock-stream", "/tmp/zenoh.sock", None)),
    ],
)
def test_endpoints_are_parsed(endpoint: str, parsed: tuple) -> None:
    assert parse_endpoint(endpoint) == parsed


@pytest.mark.parametrize("endpoint", ["127.0.0.1:7447", "tcp/127.0.0.1", "tcp/:7447", "tcp/h:port", "tcp/a b:1", "xyz/a:1"])
def test_bad_endpoints_are_refused(endpoint: str) -> None:
    with pytest.raises(ValueError, match=r"endpoint|needs|port|host|protocol"):
        parse_endpoint(endpoint)


CLASSIFIER = GOOD + "classifiers:\n  orientation: {type: threshold, model: m}\n"


def test_classifier_instances_use_type(tmp_path: Path) -> None:
    assert load_cell(write(tmp_path, CLASSIFIER)).spec.classifiers["orientation"].type == "threshold"


def test_the_old_plugin_key_points_at_type(tmp_path: Path) -> None:
    path = write(tmp_path, CLASSIFIER.replace("{type: threshold", "{plugin: threshold"))
    with pytest.raises(CellError) as err:
        load_cell(path)
    # one problem, at the old key, saying what to write instead (not also "type is missing")
    assert err.value.problems == [f"{path}:12:17: classifiers.orientation.plugin: was renamed type:"]


def test_classifier_params_are_refused_with_the_reason(tmp_path: Path) -> None:
    path = write(tmp_path, CLASSIFIER.replace("model: m}", "model: m, params: {k: 2}}"))
    with pytest.raises(CellError) as err:
        load_cell(path)
    assert len(err.value.problems) == 1
    assert err.value.problems[0].startswith(f"{path}:12:44: classifiers.orientation.params: ")
    assert "fixed when its model is trained" in err.value.problems[0]


def test_a_real_arm_may_carry_driver_keys_a_simulated_one_may_not(tmp_path: Path) -> None:
    real = GOOD.replace("    - name: arm\n", "    - name: arm\n      robot_ip: 10.0.0.2\n")
    assert load_cell(write(tmp_path, real)).spec.hardware.arms[0].model_extra == {"robot_ip": "10.0.0.2"}
    sim = shipped_cell_text().replace("holds: peg", "holds: peg\n      robot_ip: x")
    path = write(tmp_path, sim.replace("nets/pih_insert.yaml", "n.yaml"))
    with pytest.raises(CellError) as err:
        load_cell(path)
    line = next(i for i, ln in enumerate(path.read_text().splitlines(), 1) if "robot_ip" in ln)
    assert err.value.problems == [f"{path}:{line}:7: hardware.arms[0].robot_ip: unknown key"]
