"""MCC conformance: every row of ``tests/data/mcc/expected.tsv`` reproduced exactly.

The figures are the Model Checking Contest's reference state-space results (states, edges,
largest count in a place and in a marking); ``tests/data/mcc/README.md`` says where they
come from. Rows above 100,000 states are marked slow.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from petri.analysis import reachability
from petri.pnml import load_pnml

MCC = Path(__file__).resolve().parent / "data" / "mcc"  # see its README.md
BIG = 100_000


def _rows() -> list[dict[str, str]]:
    with (MCC / "expected.tsv").open(newline="") as f:
        return list(csv.DictReader(f, delimiter="\t"))


ROWS = _rows()


def _param(row: dict[str, str]) -> object:
    marks = [pytest.mark.slow] if int(row["states"]) >= BIG else []
    return pytest.param(row, id=row["model"], marks=marks)


def test_the_expected_set_is_there() -> None:
    assert len(ROWS) == 40
    for row in ROWS:
        assert (MCC / "models" / f"{row['model']}.pnml.gz").is_file(), row["model"]


@pytest.mark.parametrize("row", [_param(r) for r in ROWS])
def test_reachability_matches_mcc_reference(row: dict[str, str]) -> None:
    net = load_pnml(MCC / "models" / f"{row['model']}.pnml.gz")
    r = reachability(net)
    got = (r.num_states, r.num_edges, r.max_tokens_in_place, r.max_tokens_per_marking)
    want = (int(row["states"]), int(row["edges"]), int(row["max_tokens_in_place"]), int(row["max_tokens_per_marking"]))
    assert got == want
    assert r.bounded is True and r.sound is None  # MCC nets: bounded, no final places
