"""The published JSON Schema: generated from the loader's key tables, shipped up to date."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from petri.schema import NET_KEYS, PLACE_KEYS, TRANSITION_KEYS, net_schema, schema_text

ROOT = Path(__file__).resolve().parent.parent


def test_shipped_schema_is_what_the_code_generates() -> None:
    shipped = ROOT / "docs" / "schema" / "net.json"
    assert shipped.read_text(encoding="utf-8") == schema_text(), (
        "docs/schema/net.json is stale: regenerate it with\n"
        """python -c "import petri.schema as s; s.main()" > docs/schema/net.json"""
    )


def test_schema_lists_exactly_the_keys_the_loader_accepts() -> None:
    schema = net_schema()
    assert set(schema["properties"]) == set(NET_KEYS)
    assert set(schema["$defs"]["place"]["properties"]) == set(PLACE_KEYS)
    assert set(schema["$defs"]["transition"]["properties"]) == set(TRANSITION_KEYS)
    assert all(p["description"] for p in schema["$defs"]["transition"]["properties"].values())
    json.dumps(schema)  # plain JSON


def test_example_net_uses_only_schema_keys() -> None:
    data = yaml.safe_load((ROOT / "tests" / "data" / "petri_seed002.yaml").read_text())
    schema = net_schema()
    assert set(data) <= set(schema["properties"])
    for place in data["places"].values():
        assert set(place) <= set(schema["$defs"]["place"]["properties"])
    for t in data["transitions"].values():
        # safe_load turns the key `on` into True: the reason the loader walks nodes itself
        assert {("on" if k is True else k) for k in t} <= set(schema["$defs"]["transition"]["properties"])
