"""Executing a learned exception strategy: the sim demonstrator's motions and ``dmp_strategy``.

The demonstrator is pure numpy and is tested as such; the skill runs against the real pybullet
simulator (the conftest's ``python -m sim`` process) over real Zenoh, started by the real
controller through a one-place net, while this test records the arm states it publishes.
"""

from __future__ import annotations

import copy
import math
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml

import skills
from bus.keys import CellKeys
from bus.messages import ArmState, ControllerCommand
from bus.pubsub import subscribe
from bus.rpc import CommandClient
from chains import run_chain
from fastcell import shipped_cell_text
from skills.learning import quaternion as quat
from skills.learning.demonstrator import DemonstratorError, DemoStyle, demonstrate
from skills.learning.dmp import CartesianDemo, CartesianDmp
from skills.learning.execute import strategy_params
from waiting import eventually

ROOT = Path(__file__).resolve().parents[1]
TOOL_DOWN = (0.0, 1.0, 0.0, 0.0)  # w-first: the cell's tool points down
HOME = (0.0, 0.0, 0.085)  # the cell's home TCP position: the peg tip 40 mm above the plate


# -- the demonstrator -----------------------------------------------------------------------------


def test_demonstrations_fit_a_dmp_differ_by_seed_and_end_at_the_correction() -> None:
    correction = np.array([0.012, -0.007, 0.0])
    demos = [demonstrate(correction[:2], seed, start_position=HOME, start_orientation=TOOL_DOWN)
             for seed in range(5)]
    for d in demos:
        assert isinstance(d, CartesianDemo) and d.rate_hz >= 100.0 * 0.99
        # where the hand stops: the correction, within 3 * end_std_m (0.6 mm)
        assert np.linalg.norm(d.positions[-1] - (np.array(HOME) + correction)) <= 6e-4 + 1e-12
        assert np.allclose(d.positions[0], HOME, atol=1e-12)
        speed = np.linalg.norm(np.diff(d.positions, axis=0), axis=1) * d.rate_hz
        assert speed[0] < 1e-4 and speed[-1] < 1e-4  # from rest to rest
        assert d.positions[:, 2].max() - HOME[2] >= 0.008 - 1e-9  # it lifts first
        dmp = CartesianDmp.fit(d)  # valid input for the DMP: rate, shapes, unit quaternions
        again = dmp.reproduce(dt=1.0 / 100.0)
        assert np.abs(again.positions - d.positions[: len(again.positions)]).max() < 2.5e-4
    durations = {round(d.duration, 3) for d in demos}
    assert len(durations) == 5  # speeds and pauses vary
    a, b = demos[0], demos[1]
    n = min(len(a.times), len(b.times))
    assert np.abs(a.positions[:n] - b.positions[:n]).max() > 1e-3  # different paths, not a shift
    # the same seed: the same demonstration, bit for bit
    again = demonstrate(correction[:2], 0, start_position=HOME, start_orientation=TOOL_DOWN)
    assert np.array_equal(again.positions, demos[0].positions) and np.array_equal(again.times, demos[0].times)


def test_a_rotation_correction_turns_the_tool_and_a_faster_rate_samples_more() -> None:
    rot = np.radians([0.0, 0.0, 6.0])  # a grasp-angle correction about world z
    d = demonstrate((0.0, 0.004, -0.002), 3, start_orientation=TOOL_DOWN, rotation=rot, rate_hz=250.0)
    assert d.rate_hz == pytest.approx(250.0)
    turned = quat.rotvec(quat.mul(d.quaternions[-1], quat.conj(np.array(TOOL_DOWN))))
    assert np.allclose(turned, rot, atol=1e-9)
    assert d.positions[-1][2] == pytest.approx(-0.002, abs=6e-4)
    CartesianDmp.fit(d)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"correction": (0.01,)}, "correction: expected 3 finite numbers"),
    ({"correction": (0.01, math.nan)}, "correction: expected 3 finite numbers"),
    ({"rate_hz": 50.0}, "rate_hz: 50.0, at least 100 Hz"),
    ({"start_orientation": (1.0, 1.0, 0.0, 0.0)}, "start_orientation: norm 1.41421 is not a unit quaternion"),
    ({"up": (0.0, 0.0, 0.0)}, "up: must not be zero"),
    ({"seed": 1.5}, "seed: an integer, not float"),
    ({"style": "fast"}, "style: a DemoStyle"),
])
def test_bad_demonstrator_arguments_are_one_line_errors(kwargs: dict, match: str) -> None:
    args = {"correction": (0.01, 0.0), "seed": 0, **kwargs}
    with pytest.raises(DemonstratorError, match=match) as info:
        demonstrate(**args)
    assert "\n" not in str(info.value)


def test_a_bad_style_is_refused() -> None:
    with pytest.raises(DemonstratorError, match=r"style.pause_s: \(0.5, 0.1\) must be finite with 0 <= low <= high"):
        DemoStyle(pause_s=(0.5, 0.1))
    with pytest.raises(DemonstratorError, match=r"style\.move_speed_mps: speeds must be positive"):
        DemoStyle(move_speed_mps=(0.0, 0.01))


# -- parameters -----------------------------------------------------------------------------------


def _strategy(correction=(0.02, -0.01), seed: int = 1) -> tuple[CartesianDmp, dict]:
    dmp = CartesianDmp.fit(demonstrate(correction, seed, start_position=HOME, start_orientation=TOOL_DOWN))
    return dmp, strategy_params(dmp)


def test_dmp_strategy_is_registered_and_takes_a_dmps_arrays() -> None:
    assert "dmp_strategy" in skills.names()
    assert "strategy" in skills.schema()["dmp_strategy"]["required"]
    dmp, plain = _strategy()
    p = skills.check_params("dmp_strategy", {"strategy": plain})
    assert p.frame == "relative" and p.strategy.tau0 == dmp.tau0
    # to_arrays' numpy output (with the demo) is accepted as well; the demo is dropped
    q = skills.check_params("dmp_strategy", {"strategy": dmp.to_arrays()})
    assert q.strategy == p.strategy
    assert np.array_equal(q.strategy.dmp().weights_position, dmp.weights_position)
    # a strategy left out is incomplete (a place may supply it), not wrong
    with pytest.raises(skills.SkillError, match="dmp_strategy: strategy: Field required") as info:
        skills.check_params("dmp_strategy", {})
    assert info.value.incomplete


def _set(path: tuple, value):
    def edit(s: dict) -> None:
        node = s
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return edit


BAD = [
    ("nan weight", _set(("weights_position", 0, 3), math.nan), "strategy.weights_position.0.3: Input should be a finite number"),
    ("inf tau0", _set(("tau0",), math.inf), "strategy.tau0: Input should be a finite number"),
    ("nan goal", _set(("goal_position", 1), math.nan), "strategy.goal_position.1: Input should be a finite number"),
    ("two weight rows", lambda s: s["weights_position"].pop(), "strategy: Value error, weights_position: shape \\(2, 30\\), expected 3xN"),
    ("ragged weights", lambda s: s["weights_orientation"][1].pop(), "strategy: Value error, weights_orientation: not an array of numbers"),
    ("short start", _set(("start_position",), [0.0, 0.0]), "strategy: Value error, start_position: shape \\(2,\\), expected 3"),
    ("not unit", _set(("goal_orientation",), [1.0, 1.0, 0.0, 0.0]), "strategy: Value error, goal_orientation: norm 1.41421 is not a unit quaternion"),
    ("negative tau0", _set(("tau0",), -1.0), "strategy: Value error, tau0: -1.0 must be positive"),
    ("no goal", lambda s: s.pop("goal_position"), "strategy: Value error, goal_position: missing"),
    ("no weights", lambda s: s.pop("weights_orientation"), "strategy: Value error, weights_orientation: missing"),
    ("other version", _set(("format_version",), 2), "strategy: Value error, format_version: 2, this version reads 1"),
    ("a typo", _set(("goal_postion",), [0.0, 0.0, 0.0]), "strategy.goal_postion: Extra inputs are not permitted"),
    ("text", _set(("tau0",), "long"), "strategy.tau0: Input should be a valid number"),
]


@pytest.mark.parametrize(("what", "edit", "match"), BAD, ids=[b[0] for b in BAD])
def test_bad_strategies_are_refused_at_check_params_in_one_line(what: str, edit, match: str) -> None:
    _dmp, plain = _strategy()
    s = copy.deepcopy(plain)
    edit(s)
    with pytest.raises(skills.SkillError, match=f"^dmp_strategy: {match}") as info:
        skills.check_params("dmp_strategy", {"strategy": s})
    assert "\n" not in str(info.value) and info.value.key[0] == "strategy" and not info.value.incomplete


@pytest.mark.parametrize(("params", "match"), [
    ({"strategy": [1.0, 2.0]}, "strategy: Input should be a valid dictionary"),
    ({"dt": 0.05, "speed_scale": 4.0}, "dt: Value error, 0.05 s gives fewer than 20 samples over tau"),
    ({"speed_scale": 0.0}, "speed_scale: Input should be greater than 0"),
    ({"frame": "tool"}, "frame: Input should be 'relative' or 'world'"),
    ({"f_max": math.nan}, "f_max: Input should be greater than 0"),
])
def test_bad_skill_parameters_name_the_key(params: dict, match: str) -> None:
    _dmp, plain = _strategy()
    with pytest.raises(skills.SkillError, match=f"^dmp_strategy: {match}") as info:
        skills.check_params("dmp_strategy", {"strategy": plain, **params})
    assert "\n" not in str(info.value)


def _cell_with(tmp_path: Path, instance: str) -> Path:
    """The single-arm cell, with one more skill instance (YAML text), written to ``tmp_path``."""
    text = shipped_cell_text()
    head = "skills:                           # named skill instances the nets' places run\n"
    assert head in text
    text = text.replace(head, head + f"  fix: {instance}\n")
    text = text.replace("nets/pih_insert.yaml", str(ROOT / "cells/nets/pih_insert.yaml"))
    text = text.replace("../models/", str(ROOT / "models") + "/").replace("roots: [../models]", f"roots: [{ROOT}]")
    path = tmp_path / "cell.yaml"
    path.write_text(text)
    return path


def test_cell_validate_locates_a_bad_strategy_in_the_cell_file(tmp_path: Path) -> None:
    from controller.validate import check_cell

    _dmp, plain = _strategy()
    good = yaml.safe_dump({"type": "dmp_strategy", "params": {"strategy": plain}}, default_flow_style=True, width=10**6).strip()
    assert check_cell(_cell_with(tmp_path, good)) == []
    plain["weights_position"][2][1] = math.nan
    bad = yaml.safe_dump({"type": "dmp_strategy", "params": {"strategy": plain}}, default_flow_style=True, width=10**6).strip()
    path = _cell_with(tmp_path, bad)
    problems = check_cell(path)
    assert len(problems) == 1, problems
    where, rest = problems[0].split(": ", 1)
    assert rest == "skills.fix: dmp_strategy: strategy.weights_position.2.1: Input should be a finite number"
    file, line, col = where.rsplit(":", 2)
    text = path.read_text().splitlines()[int(line) - 1]
    assert file == str(path) and text.startswith("  fix: ") and text[int(col) - 1:].startswith(".nan")  # at the NaN
    # a force guard above the cell's safety limit (120 N) is refused as every f_* parameter is
    plain["weights_position"][2][1] = 0.0
    over = yaml.safe_dump({"type": "dmp_strategy", "params": {"strategy": plain, "f_max": 200.0}},
                          default_flow_style=True, width=10**6).strip()
    problems = check_cell(_cell_with(tmp_path, over))
    assert len(problems) == 1 and "f_max = 200 N is above the cell's force limit 120 N" in problems[0], problems


# -- against the simulator ------------------------------------------------------------------------


class ArmRecorder:
    """Every ``arm.state`` the sim publishes, from this test's own subscription."""

    def __init__(self, session, cell_id: str = "pih_single_arm") -> None:
        self.lock = threading.Lock()
        self.states: list[ArmState] = []
        self.sub = subscribe(session, CellKeys(cell_id).all_arm_states, ArmState, self._keep)

    def _keep(self, _key: str, msg: ArmState) -> None:
        with self.lock:
            self.states.append(msg)

    def clear(self) -> None:
        with self.lock:
            self.states.clear()

    def since_reset(self) -> tuple[np.ndarray, np.ndarray]:
        """Times and poses (xyzw) of the states after the sim's last reset (its clock restarts)."""
        with self.lock:
            st = list(self.states)
        t = np.array([s.t for s in st])
        back = np.flatnonzero(np.diff(t) < 0)
        first = int(back[-1]) + 1 if len(back) else 0
        order = np.argsort(t[first:], kind="stable")
        return t[first:][order], np.array([s.pose for s in st[first:]])[order]


@pytest.fixture(scope="module")
def session(module_session: object) -> object:
    """One session for the module (conftest's ``module_session``): the tests reuse it."""
    return module_session


@pytest.fixture(scope="module")
def recorder(session) -> Iterator[ArmRecorder]:
    r = ArmRecorder(session)
    try:
        yield r
    finally:
        r.sub.close()


def run_strategy(tmp_path: Path, session, params: dict, offset=(0.0, 0.0), during=None):
    """Run one ``dmp_strategy`` (see :func:`run_chain`); returns the cycle and the skill's result."""
    result = run_chain(tmp_path, session, [("strategy", "dmp_strategy", params)], offset, during)
    assert len(result.skills) == 1, result
    return result, result.skills[0]


def _xyzw_to_wfirst(q: np.ndarray) -> np.ndarray:
    return q[..., [3, 0, 1, 2]]


#: what the skill achieves on the sim's Panda with the default gains (2000 N/m, 120 N s/m), a
#: 2 x 1 cm strategy with a 1 cm lift at the demonstrator's ~4 cm/s peak: the TCP follows the
#: streamed set-points with the impedance's delay (measured 100-110 ms: 4.5-4.8 mm behind the
#: reference at the same time), and delayed by that much it is on the reference within 0.75 mm.
#: Once in ten runs on a loaded machine the delay grew during the run (best fit 150 ms, 2.0 mm
#: off, 5.3 mm at the same time), so the timed bounds leave room; the path does not depend on
#: timing and stayed within 0.75 mm in every run.
LAG_S = 0.2  # the best-fitting delay of the TCP behind the reference, at most
DELAYED_M = 0.003  # the TCP against the reference delayed by that much
SAME_TIME_M = 0.008  # the TCP against the reference at the same time
PATH_M = 0.001  # every TCP position to the nearest point of the reference path
END_M = 0.001


@pytest.mark.slow
def test_the_arm_follows_the_reproduced_strategy_and_ends_at_its_goal(tmp_path: Path, session, recorder) -> None:
    dmp, plain = _strategy((0.02, -0.01), seed=1)
    recorder.clear()
    result, skill = run_strategy(tmp_path, session, {"strategy": plain, "tolerance_m": END_M})
    assert skill["event"] == "done", skill
    data = skill["data"]
    assert result.outcome == "success"
    t, poses = recorder.since_reset()
    t0, tau = data["started_t"], data["tau_s"]
    assert tau == pytest.approx(dmp.tau0) and not data["slowed"]  # 4 cm/s peak, under 5 cm/s
    # the start the skill took is the arm's pose as this test saw it
    i0 = int(np.searchsorted(t, t0))
    assert np.linalg.norm(poses[max(i0 - 1, 0), :3] - np.array(data["start"][:3])) < 5e-4
    # the reference, reproduced here independently: the strategy moved to the arm's start
    start_p, start_q = np.array(data["start"][:3]), _xyzw_to_wfirst(np.array(data["start"][3:]))
    ref = dmp.reproduce(dt=0.01, start_position=start_p, start_orientation=start_q,
                        goal_position=start_p + dmp.goal_position - dmp.start_position,
                        goal_orientation=quat.mul(quat.mul(dmp.goal_orientation, quat.conj(dmp.start_orientation)), start_q))
    during = (t >= t0) & (t <= t0 + tau)
    assert during.sum() > 0.8 * tau * 100  # the sim publishes arm states at 100 Hz
    measured = poses[during, :3]
    at = np.stack([np.interp(t[during] - t0, ref.times, ref.positions[:, k]) for k in range(3)], axis=1)
    same_time = np.linalg.norm(measured - at, axis=1)

    def delayed(delay: float) -> float:
        then = np.stack([np.interp(t[during] - t0 - delay, ref.times, ref.positions[:, k]) for k in range(3)], axis=1)
        return float(np.linalg.norm(measured - then, axis=1).max())

    delay = min(np.arange(0.0, LAG_S + 0.0001, 0.01), key=delayed)
    # distance of every measured point to the reference path (densely sampled polyline)
    dense = np.stack([np.interp(np.linspace(0, tau, 5000), ref.times, ref.positions[:, k]) for k in range(3)], axis=1)
    off_path = np.min(np.linalg.norm(measured[:, None, :] - dense[None, :, :], axis=2), axis=1)
    print(f"same time {same_time.max() * 1e3:.2f} mm, delayed {delay * 1e3:.0f} ms {delayed(delay) * 1e3:.2f} mm, "
          f"off path {off_path.max() * 1e3:.2f} mm, end {data['error_m'] * 1e3:.3f} mm {data['error_deg']:.2f} deg")
    assert delay <= LAG_S and delayed(delay) < DELAYED_M
    assert same_time.max() < SAME_TIME_M
    assert data["max_lag_m"] == pytest.approx(same_time.max(), abs=1e-3)  # the skill measures the same
    assert off_path.max() < PATH_M
    # it went where the strategy goes: up about 1 cm, across 2 x -1 cm
    assert measured[:, 2].max() - start_p[2] > 0.007
    goal = start_p + dmp.goal_position - dmp.start_position
    assert np.allclose(data["goal"][:3], goal, atol=1e-4)  # the path's end: the DMP at tau, 0.01 mm short
    assert np.linalg.norm(poses[-1, :3] - goal) < END_M
    assert data["error_m"] < END_M and data["error_deg"] < 2.0
    angles = np.linalg.norm(quat.rotvec(quat.mul(_xyzw_to_wfirst(poses[during, 3:]), quat.conj(start_q))), axis=1)
    assert angles.max() < math.radians(2.0)  # the tool stayed pointing down


@pytest.mark.slow
def test_a_force_above_f_max_stops_the_arm_and_fails_the_skill(tmp_path: Path, session, recorder) -> None:
    # across 2 cm, then 5 cm down: the peg lands on the plate beside the hole 4 cm down
    _dmp, plain = _strategy((0.02, 0.0, -0.05), seed=2)
    recorder.clear()
    result, skill = run_strategy(tmp_path, session, {"strategy": plain, "f_max": 10.0})
    assert skill["event"] == "failed", skill
    data = skill["data"]
    print(f"force guard: {data['reason']}")
    assert "reached f_max 10 N" in data["reason"] and "of the strategy" in data["reason"], data["reason"]
    assert data["force"] >= 10.0
    assert result.outcome == "failed"
    _t, poses = recorder.since_reset()
    # stopped on the plate (peg tip at z = 0, TCP 45 mm above it), not at the goal 1 cm below
    assert poses[-1, 2] == pytest.approx(0.045, abs=0.003)
    assert data["error_m"] > 0.005


def _wait_for(pred, timeout: float = 60.0) -> bool:
    return eventually(pred, timeout, every=0.005)


@pytest.mark.slow
def test_a_paused_strategy_resumes_where_it_stopped(tmp_path: Path, session, recorder) -> None:
    dmp, plain = _strategy((0.02, -0.01), seed=1)
    client = CommandClient(session, CellKeys("pih_single_arm").ctl_cmd, timeout=5)
    marks: dict[str, float] = {}

    def pause_half_way(ctl) -> None:
        def started() -> float | None:
            with ctl.runtime.lock:
                return ctl.host.active[0].skill.started_at if ctl.host.active else None
        assert _wait_for(lambda: started() is not None)
        t0 = started()
        assert _wait_for(lambda: ctl.t > t0 + 0.5 * dmp.tau0)  # in the move across
        client.call(ControllerCommand(id=0, command="pause"))
        marks["paused"] = ctl.t
        assert _wait_for(lambda: ctl.t > marks["paused"] + 0.6)  # the sim goes on, the arm holds
        client.call(ControllerCommand(id=0, command="resume"))
        marks["resumed"] = ctl.t

    recorder.clear()
    try:
        result, skill = run_strategy(tmp_path, session, {"strategy": plain, "tolerance_m": END_M},
                                     during=pause_half_way)
    finally:
        client.close()
    assert skill["event"] == "done" and result.outcome == "success", skill
    data = skill["data"]
    t, poses = recorder.since_reset()
    start_p = np.array(data["start"][:3])
    ref = dmp.reproduce(dt=0.01, start_position=start_p, goal_position=start_p + dmp.goal_position - dmp.start_position)
    held = (t > marks["paused"] + 0.3) & (t < marks["resumed"])
    assert np.ptp(poses[held, :3], axis=0).max() < 3e-4  # stopped while paused
    after = t >= marks["resumed"]
    dense = np.stack([np.interp(np.linspace(0, dmp.tau0, 5000), ref.times, ref.positions[:, k]) for k in range(3)], axis=1)
    off_path = np.min(np.linalg.norm(poses[after, None, :3] - dense[None, :, :], axis=2), axis=1)
    print(f"after resume: off path {off_path.max() * 1e3:.2f} mm, end {data['error_m'] * 1e3:.3f} mm")
    assert off_path.max() < PATH_M  # on the same path after the resume, not back to its start
    lifted_again = poses[after, 2].max() - poses[after, 2][0]
    assert lifted_again < 1e-3  # the lift was before the pause: it is not done twice
    assert data["error_m"] < END_M


@pytest.mark.slow
def test_a_world_frame_strategy_goes_to_its_own_goal_no_faster_than_allowed(tmp_path: Path, session, recorder) -> None:
    # demonstrated from 1 cm beside home: in the world frame the goal is the demonstration's
    demo = demonstrate((0.01, 0.01), 4, start_position=(0.01, 0.0, 0.085), start_orientation=TOOL_DOWN)
    dmp = CartesianDmp.fit(demo)
    recorder.clear()
    result, skill = run_strategy(tmp_path, session, {
        "strategy": strategy_params(dmp), "frame": "world", "speed_scale": 3.0, "max_speed_mps": 0.04,
        "tolerance_m": END_M})
    assert skill["event"] == "done" and result.outcome == "success", skill
    data = skill["data"]
    t, poses = recorder.since_reset()
    assert np.linalg.norm(poses[-1, :3] - dmp.goal_position) < END_M
    # three times the demonstration's speed would be above 4 cm/s: slowed to fit
    ref = dmp.reproduce(dt=0.01, tau=data["tau_s"], start_position=data["start"][:3])
    peak = float(np.max(np.linalg.norm(np.diff(ref.positions, axis=0), axis=1) / 0.01))
    assert data["slowed"] and data["tau_s"] > dmp.tau0 / 3.0
    assert peak == pytest.approx(0.04, rel=0.01)
    during = (t >= data["started_t"]) & (t <= data["started_t"] + data["tau_s"] + 0.5)
    speed = np.linalg.norm(np.diff(poses[during, :3], axis=0), axis=1) / np.diff(t[during])
    print(f"world frame: tau {data['tau_s']:.2f} s (tau0 {dmp.tau0:.2f}), reference peak {peak:.4f} m/s, "
          f"TCP peak {speed.max():.4f} m/s")
    assert speed.max() < 0.04 * 1.15  # the TCP smooths the set-points' 100 Hz steps, it does not exceed them much


@pytest.mark.slow
def test_a_guard_on_a_sensor_the_cell_lacks_fails_before_the_arm_moves(tmp_path: Path, session, recorder) -> None:
    _dmp, plain = _strategy()
    recorder.clear()
    _result, skill = run_strategy(tmp_path, session, {"strategy": plain, "sensor": "elbow"})
    assert skill["event"] == "failed"
    assert skill["data"]["reason"] == "no F/T sensor 'elbow' to guard the strategy (sensors: wrist, fixture)"
    _t, poses = recorder.since_reset()
    assert np.linalg.norm(poses[-1, :3] - np.array(HOME)) < 1e-3  # never commanded


@pytest.mark.slow
def test_a_demonstrated_correction_executed_after_a_failed_approach_gets_the_peg_in(tmp_path: Path, session) -> None:
    # seed 001's loop in one cycle: the approach lands the peg on the plate 4 mm beside the hole
    # (the error), the operator's correction for that error (here the demonstrator's, from the
    # ground truth) is executed as a DMP strategy, 3 mm deeper than it started, and the insertion
    # goes in: the sim's ground truth judges it
    hole = (0.004, -0.002)
    dmp = CartesianDmp.fit(demonstrate((*hole, -0.003), 7, start_position=(0.0, 0.0, 0.04),
                                       start_orientation=TOOL_DOWN))
    result = run_chain(tmp_path, session, [
        ("approach", "move_max", {"speed_mps": 0.02, "f_max": 8.0, "hold_n": 10.0}),
        ("strategy", "dmp_strategy", {"strategy": strategy_params(dmp), "f_max": 20.0, "tolerance_m": 0.001}),
        ("insert", "insert", {"depth_m": 0.0165}),  # from 3 mm in: 19.5 of the 20 mm
    ], offset=hole)
    assert len(result.skills) == 3, (result.outcome, result.reason, result.skills)
    approach, strategy, insert = result.skills
    print(f"strategy ended {strategy['data']['error_m'] * 1e3:.2f} mm from its goal, inserted {insert['data']['depth_m'] * 1e3:.1f} mm")
    assert approach["data"]["contact"]  # on the plate: the error
    assert strategy["event"] == "done", strategy
    moved = np.array(strategy["data"]["pose"][:3]) - np.array(approach["data"]["pose"][:3])
    assert np.allclose(moved[:2], hole, atol=1e-3)
    assert insert["data"]["inserted"] and result.truth["inserted"] and result.success, result.truth
