"""Compiled nets: index arrays in firing preference order."""

from __future__ import annotations

import pytest

from petri import NetError, compile_net, loads_yaml


def test_ranks_by_priority_then_declaration() -> None:
    cnet = compile_net(
        loads_yaml(
            """
net: n
places: {a: {tokens: 1, capacity: 3}, b: {capacity: 1}}
transitions:
  low: {in: [a], out: [b], priority: -1}
  first: {in: [a], out: [b]}
  high: {in: [b], out: [a], priority: 5}
  second: {in: [b], out: {a: 2}}
"""
        )
    )
    assert [t.id for t in cnet.transitions] == ["high", "first", "second", "low"]
    assert cnet.transition_index["low"] == 3
    first = cnet.transitions[1]
    assert first.pre == ((0, 1),) and first.post == ((1, 1),)
    assert first.caps == ((1, 1, 1),)
    # place a feeds first/low and bounds high/second (its capacity limits what they add)
    assert set(cnet.affected[0]) == {0, 1, 2, 3}


def test_compile_refuses_invalid_nets() -> None:
    with pytest.raises(NetError, match="unknown place 'x'"):
        compile_net(loads_yaml("net: n\nplaces: {a: {}}\ntransitions: {t: {in: [a], out: [x]}}"))
