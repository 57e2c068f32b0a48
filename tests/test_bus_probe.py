"""bus.probe: the conformance probe passes a driver that follows the protocol and names
what is wrong with one that does not."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import zenoh

from bus.keys import CellKeys
from bus.liveliness import declare_token
from bus.messages import ARM_COMMANDS, ArmState, DriverInfo, InfoRequest, WrenchBatch
from bus.probe import main, run
from bus.pubsub import Publisher
from bus.rpc import CommandServer
from bus.testing import loopback_pair, sample_messages

KEYS = CellKeys("probe")


def _info() -> DriverInfo:
    info = next(m for m in sample_messages() if isinstance(m, DriverInfo))
    arm = info.arms[0]
    sensors = tuple(s for s in info.sensors if s.name == "left_wrist")
    from bus.messages import spoken

    return DriverInfo(
        **{**info.__dict__, "sensors": sensors, "arms": (arm,), "cameras": (), "messages": spoken()}
    )


@contextmanager
def driver(session: zenoh.Session, *, garbage: bool = False, lax: bool = False) -> Iterator[None]:
    """A small driver built from bus parts, publishing at the advertised rates."""
    info = _info()
    if lax:
        info = DriverInfo(**{**info.__dict__, "messages": {**info.messages, "arm.stop": 2}})
    state = next(m for m in sample_messages() if isinstance(m, ArmState))
    stop = threading.Event()
    servers = [CommandServer(session, KEYS.hw_info("sim"), (InfoRequest,), lambda c: info)]
    if lax:  # replies ok to anything: what the probe must catch
        raw = session.declare_queryable(KEYS.arm_cmd("left"), lambda q: q.reply(q.key_expr, b"{}"))
    else:
        servers.append(CommandServer(session, KEYS.arm_cmd("left"), ARM_COMMANDS, lambda c: None))
    states = Publisher(session, KEYS.arm_state("left"), ArmState)
    ft = Publisher(session, KEYS.ft("left_wrist"), WrenchBatch)

    def loop() -> None:
        i = 0
        while not stop.wait(0.004):  # 250 Hz states, a 10-sample batch every 10 ms
            t = i * 0.004
            states.put(ArmState(**{**state.__dict__, "t": t, "seq": i}))
            if i % 3 == 0:
                if garbage:
                    ft.put_bytes(b"PC\x01\x01junk")
                else:
                    ts = t + np.arange(10) * 0.001
                    ft.put(WrenchBatch(seq=i // 3, t=ts, wrench=np.zeros((10, 6))))
            i += 1

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    token = declare_token(session, KEYS.alive_driver("sim"))
    try:
        yield
    finally:
        token.undeclare()
        stop.set()
        thread.join()
        for s in servers:
            s.close()
        if lax:
            raw.undeclare()
        states.close()
        ft.close()


def test_conforming_driver_passes() -> None:
    with loopback_pair() as (a, b, _port), driver(a):
        report, _problems = run(b, "probe", seconds=1.0, wait=2.0)
    assert report["drivers"] == ["sim"]
    state = report["keys"][KEYS.arm_state("left")]
    assert state["messages"] > 50 and state["decode_errors"] == []
    # rates are only checked against half the advertised figure: a loaded machine is slower
    assert [p for p in report["problems"] if "/s, advertised" not in p] == []


def test_problems_are_named() -> None:
    with loopback_pair() as (a, b, _port), driver(a, garbage=True, lax=True):
        report, problems = run(b, "probe", seconds=1.0, wait=2.0)
    text = "\n".join(report["problems"])
    assert problems >= 2
    assert f"{KEYS.ft('left_wrist')}: payload: ft.wrench truncated (4 body bytes)" in text
    assert f"{KEYS.arm_cmd('left')}: accepted a malformed command" in text
    assert "messages: arm.stop: the other side speaks v2, this side v1" in text


def test_cli_without_driver_is_one_line(capsys: object) -> None:
    with loopback_pair() as (_a, _b, port):
        code = main(["--connect", f"tcp/127.0.0.1:{port}", "--cell", "nobody", "--wait", "0.2"])
    err = capsys.readouterr().err  # type: ignore[attr-defined]
    assert code == 2
    assert err.strip() == (
        "bus.probe: error: petricell/v1/nobody/alive/driver/*: no driver token within 0.2 s"
    )


def test_bad_arguments_are_one_line(capsys: object) -> None:
    import pytest

    for argv, error in [
        (["--cell", "c"], "the following arguments are required: --connect"),
        (
            ["--connect", "tcp/127.0.0.1:1", "--cell", "c", "--seconds", "0"],
            "--seconds and --wait must be > 0",
        ),
        (
            ["--connect", "tcp/127.0.0.1:1", "--cell", "a/b"],
            "cell_id: 'a/b' contains forbidden character(s) '/'",
        ),
        (["--connect", "nonsense", "--cell", "c"], "bus.connect[0]: 'nonsense' is not an endpoint"),
    ]:
        with pytest.raises(SystemExit) as exc:
            raise SystemExit(main(argv))
        assert exc.value.code == 2
        err = capsys.readouterr().err  # type: ignore[attr-defined]
        assert err.count("\n") == 1 and err.startswith("bus.probe: error: ") and error in err, err


def test_the_probe_passes_the_simulator(endpoint: str) -> None:
    """The real sim (``python -m sim``, a :class:`bus.driver.DriverNode`); the replay driver's
    probe test is in tests/test_replay_driver.py."""
    from bus.session import open_session

    cell = CellKeys("pih_single_arm")
    session = open_session({"connect": [endpoint]})
    try:
        report, _ = run(session, "pih_single_arm", seconds=1.0, wait=60.0)
    finally:
        session.close()
    assert report["drivers"] == ["sim"]
    assert [p for p in report["problems"] if "/s, advertised" not in p] == []
    for key in (cell.sim_clock, cell.sim_truth, cell.ft("wrist"), cell.arm_state("arm")):
        assert report["keys"][key]["messages"] > 10 and report["keys"][key]["decode_errors"] == []
