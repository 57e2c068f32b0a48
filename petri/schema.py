"""The YAML net format's keys, and its JSON Schema (``docs/schema/net.json``).

The key tables here are the single source of truth: the YAML loader accepts exactly these
keys (and suggests the nearest one for a typo), and :func:`net_schema` publishes them as JSON
Schema so that editors can autocomplete and check net files. Regenerate the shipped file
with ``python -c "import petri.schema as s; s.main()" > docs/schema/net.json``
(a test checks that it is current).
"""

from __future__ import annotations

import json
import sys
from typing import Any

from petri.model import KINDS

SCHEMA_ID = "https://petricell.dev/schema/net.json"

NET_KEYS: dict[str, str] = {
    "net": "Id of the net.",
    "uses": "Names of host things the net relies on, by kind; validation accepts them.",
    "places": "The places, by id, in declaration order.",
    "transitions": "The transitions, by id; declaration order breaks priority ties.",
    "subnets": "Nets that places may run (`subnet:`), inline or `{file: path}` relative to this file.",
}
PLACE_KEYS: dict[str, str] = {
    "name": "Human-readable label.",
    "tokens": "Initial tokens: a count of black tokens, or a list of token-data mappings.",
    "capacity": "Most tokens the place may hold; a firing that would exceed it is not enabled.",
    "action": "Activity started when a token arrives and cancelled when it leaves: a name, or {name, params}.",
    "subnet": "Id of a net run while a token is here; its outcome is posted as an event to this place.",
    "final": "Outcome name: a token arriving here ends the net with this outcome.",
}
TRANSITION_KEYS: dict[str, str] = {
    "name": "Human-readable label.",
    "in": "Input places (tokens consumed): a list of ids, or a mapping id -> weight.",
    "out": "Output places (tokens produced): a list of ids, or a mapping id -> weight.",
    "inhibit": "Inhibitor arcs: enabled only while the place holds fewer than weight tokens.",
    "read": "Read (test) arcs: the place must hold at least weight tokens, which stay.",
    "on": "Event type that triggers the transition (e.g. skill.done); absent: fires when enabled.",
    "guard": "Expression that must be true for the transition to fire.",
    "after": "Timeout in seconds: fires once continuously enabled this long.",
    "priority": "Higher fires first among transitions enabled at once (default 0).",
    "set": "Output bindings: token field -> expression, applied to the produced tokens.",
}
ACTION_KEYS: dict[str, str] = {
    "name": "Action name, resolved by the host.",
    "params": "Parameters passed to it; strings starting with '=' are expressions over the token.",
}
SUBNET_FILE_KEYS: dict[str, str] = {"file": "Path of a YAML net file, relative to this file."}
USES_KEYS: dict[str, str] = {kind: f"Host {kind} the net relies on." for kind in KINDS}


def _props(keys: dict[str, str], types: dict[str, dict[str, Any]]) -> dict[str, Any]:
    return {key: {"description": doc, **types[key]} for key, doc in keys.items()}


def net_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a YAML net file."""
    arcs = {
        "oneOf": [
            {"type": "array", "items": {"type": "string"}},
            {
                "type": "object",
                "additionalProperties": {"type": "integer", "minimum": 1},
            },
        ]
    }
    expr_value = {"type": ["string", "number", "boolean", "null"]}
    place_types = {
        "name": {"type": "string"},
        "tokens": {
            "oneOf": [
                {"type": "integer", "minimum": 0},
                {"type": "array", "items": {"type": "object"}},
            ]
        },
        "capacity": {"type": "integer", "minimum": 1},
        "action": {"oneOf": [{"type": "string"}, {"$ref": "#/$defs/action"}]},
        "subnet": {"type": "string"},
        "final": {"type": "string"},
    }
    transition_types = {
        "name": {"type": "string"},
        "in": arcs,
        "out": arcs,
        "inhibit": arcs,
        "read": arcs,
        "on": {"type": "string"},
        "guard": {"type": "string"},
        "after": {"type": "number", "minimum": 0},
        "priority": {"type": "integer"},
        "set": {"type": "object", "additionalProperties": expr_value},
    }
    net_types = {
        "net": {"type": "string"},
        "uses": {"$ref": "#/$defs/uses"},
        "places": {"type": "object", "additionalProperties": {"$ref": "#/$defs/place"}},
        "transitions": {
            "type": "object",
            "additionalProperties": {"$ref": "#/$defs/transition"},
        },
        "subnets": {
            "type": "object",
            "additionalProperties": {
                "oneOf": [{"$ref": "#/$defs/subnetFile"}, {"$ref": "#/$defs/inlineNet"}]
            },
        },
    }
    inline = {
        "type": "object",
        "properties": _props(NET_KEYS, net_types),
        "required": ["places"],
        "additionalProperties": False,
    }
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": SCHEMA_ID,
        "title": "petricell net",
        "description": "A Petri net in petricell's YAML format (see docs/petri.md).",
        "type": "object",
        "properties": _props(NET_KEYS, net_types),
        "required": ["net", "places"],
        "additionalProperties": False,
        "$defs": {
            "place": {
                "type": ["object", "null"],
                "properties": _props(PLACE_KEYS, place_types),
                "additionalProperties": False,
            },
            "transition": {
                "type": "object",
                "properties": _props(TRANSITION_KEYS, transition_types),
                "additionalProperties": False,
            },
            "action": {
                "type": "object",
                "properties": _props(
                    ACTION_KEYS, {"name": {"type": "string"}, "params": {"type": "object"}}
                ),
                "required": ["name"],
                "additionalProperties": False,
            },
            "uses": {
                "type": "object",
                "properties": _props(
                    USES_KEYS,
                    {k: {"type": "array", "items": {"type": "string"}} for k in KINDS},
                ),
                "additionalProperties": False,
            },
            "subnetFile": {
                "type": "object",
                "properties": _props(SUBNET_FILE_KEYS, {"file": {"type": "string"}}),
                "required": ["file"],
                "additionalProperties": False,
            },
            "inlineNet": inline,
        },
    }


def schema_text() -> str:
    """The schema as the shipped file holds it (2-space JSON, trailing newline)."""
    return json.dumps(net_schema(), indent=2) + "\n"


def main() -> None:
    """Write the schema to standard output."""
    sys.stdout.write(schema_text())


if __name__ == "__main__":
    main()
