"""docs/protocol.md is the contract: every message type, field, key and code is documented."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from bus.codec import BINARY_TYPES, JSON_TYPES
from bus.keys import CellKeys
from bus.messages import (
    CONTACT_STATES,
    CONTROLLER_COMMANDS,
    ERROR_CODES,
    EVENT_KINDS,
    GRIPPER_STATUS,
    LIFECYCLE,
    MOTION_STATUS,
    PRIMITIVES,
    ArmInfo,
    Intrinsics,
    Part,
    SensorInfo,
    SkillInfo,
)

MESSAGES = sorted({*JSON_TYPES.values(), *BINARY_TYPES.values()}, key=lambda c: c.TYPE)


@pytest.fixture(scope="module")
def doc(repo_root: Path) -> str:
    return (repo_root / "docs" / "protocol.md").read_text(encoding="utf-8")


@pytest.mark.parametrize("cls", MESSAGES, ids=lambda c: c.TYPE)
def test_every_message_and_field_is_documented(doc: str, cls: type) -> None:
    assert f"`{cls.TYPE}`" in doc or f"**`{cls.TYPE}`**" in doc
    for f in dataclasses.fields(cls):
        assert f"`{f.name}`" in doc or re.search(rf"\b{f.name}\b", doc), f"{cls.TYPE}.{f.name}"


@pytest.mark.parametrize(
    "cls", [ArmInfo, SensorInfo, Intrinsics, Part, SkillInfo], ids=lambda c: c.__name__
)
def test_nested_records_are_documented(doc: str, cls: type) -> None:
    for f in dataclasses.fields(cls):
        assert re.search(rf"\b{f.name}\b", doc), f"{cls.__name__}.{f.name}"


def test_binary_type_ids_are_documented(doc: str) -> None:
    for type_id, cls in BINARY_TYPES.items():
        assert f"{type_id} `{cls.TYPE}`" in doc, cls.TYPE
        assert f"type id {type_id})" in doc, cls.TYPE


def test_enumerations_are_documented(doc: str) -> None:
    for values in (MOTION_STATUS, GRIPPER_STATUS):
        for code, name in enumerate(values):
            assert f"{code} `{name}`" in doc, name
    for values in (
        ERROR_CODES,
        LIFECYCLE,
        EVENT_KINDS,
        CONTROLLER_COMMANDS,
        CONTACT_STATES,
        PRIMITIVES,
    ):
        for name in values:
            assert f"`{name}`" in doc, name


def test_every_key_is_documented(doc: str) -> None:
    k = CellKeys("CELL")
    keys = [
        k.arm_cmd("A"),
        k.arm_state("A"),
        k.ft("S"),
        k.ft_cmd("S"),
        k.camera("C"),
        k.hw_info("D"),
        k.sim_clock,
        k.sim_truth,
        k.sim_inject,
        k.sim_reset,
        k.ctl_heartbeat,
        k.ctl_state,
        k.ctl_marking,
        k.ctl_skills,
        k.ctl_events,
        k.ctl_cmd,
        k.alive_driver("D"),
        k.alive_controller,
    ]
    names = {"A": "<arm>", "S": "<sensor>", "C": "<camera>", "D": "<driver>"}
    for key in keys:
        rel = key.removeprefix(k.prefix + "/")
        for short, long in names.items():
            rel = re.sub(rf"(?<=/){short}(?=/|$)", long, rel)
        assert f"`{rel}`" in doc, rel


def test_json_examples_decode(doc: str) -> None:
    from bus.codec import decode_any

    blocks = re.findall(r"```json\n(.*?)\n```", doc, flags=re.S)
    assert len(blocks) >= 10
    for block in blocks:
        msg = decode_any(block.encode())
        assert f"`{msg.TYPE}`" in doc


def test_heartbeat_hex_example(doc: str) -> None:
    from bus.messages import Heartbeat

    hexdump = re.search(r"```text\n([0-9a-f ]+)\n```", doc)
    assert hexdump is not None
    hb = Heartbeat.decode(bytes.fromhex(hexdump.group(1)))
    assert (hb.seq, hb.t_ack, hb.wall) == (3, 0.03, 1700000000.0)
