"""bus.keys: validated names, the key layout, wildcard helpers."""

from __future__ import annotations

import pytest

from bus.errors import BusKeyError
from bus.keys import ALL_CELLS_ALIVE, CellKeys, cell_of, parse_alive_key, validate_name


def test_keys_live_under_the_versioned_prefix() -> None:
    k = CellKeys("cell1")
    assert k.arm_cmd("left") == "petricell/v1/cell1/hw/arm/left/cmd"
    assert k.arm_state("left") == "petricell/v1/cell1/hw/arm/left/state"
    assert k.ft("fixture") == "petricell/v1/cell1/hw/ft/fixture/wrench"
    assert k.ft_cmd("fixture") == "petricell/v1/cell1/hw/ft/fixture/cmd"
    assert k.camera("top") == "petricell/v1/cell1/hw/camera/top/snapshot"
    assert k.hw_info("sim") == "petricell/v1/cell1/hw/info/sim"
    assert k.sim_clock == "petricell/v1/cell1/sim/clock"
    assert k.ctl_cmd == "petricell/v1/cell1/ctl/cmd"
    assert k.alive_controller == "petricell/v1/cell1/alive/controller"
    assert k.alive_driver("sim") == "petricell/v1/cell1/alive/driver/sim"


@pytest.mark.parametrize(
    "bad", ["", "a*", "a/b", "$x", "a?b", "a#", "two words", "-x", ".x", "x" * 65]
)
def test_invalid_names_are_refused(bad: str) -> None:
    with pytest.raises(BusKeyError, match="cell_id"):
        CellKeys(bad)
    with pytest.raises(BusKeyError, match="arm"):
        CellKeys("c").arm_cmd(bad)


def test_forbidden_characters_are_named() -> None:
    with pytest.raises(BusKeyError, match=r"'a\*b' contains forbidden character\(s\) '\*'"):
        validate_name("a*b", "arm")
    with pytest.raises(BusKeyError, match="must be a string"):
        validate_name(3, "arm")


def test_alive_keys_parse_and_wildcards_match_every_cell() -> None:
    import zenoh

    for cell in ("c1", "line-2.b"):
        k = CellKeys(cell)
        assert zenoh.KeyExpr(ALL_CELLS_ALIVE).intersects(zenoh.KeyExpr(k.alive_controller))
        assert zenoh.KeyExpr(k.alive_drivers).intersects(zenoh.KeyExpr(k.alive_driver("sim")))
        assert zenoh.KeyExpr(k.all_ft).intersects(zenoh.KeyExpr(k.ft("left_wrist")))
        assert parse_alive_key(k.alive_controller).role == "controller"
        a = parse_alive_key(k.alive_driver("sim"))
        assert (a.cell_id, a.role, a.name) == (cell, "driver", "sim")
        assert cell_of(k.arm_state("left")) == cell
    with pytest.raises(BusKeyError, match="not a petricell liveliness key"):
        parse_alive_key("petricell/v1/c1/hw/arm/left/state")
    with pytest.raises(BusKeyError, match="not under petricell/v1/"):
        cell_of("other/v1/c1")
