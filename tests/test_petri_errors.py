"""NetError: one located error type."""

from __future__ import annotations

from petri import NetError, SourcePos


def test_str_is_file_line_col_message() -> None:
    assert str(NetError("bad", SourcePos("a.yaml", 3, 7))) == "a.yaml:3:7: bad"
    assert str(NetError("bad", file="a.yaml")) == "a.yaml: bad"
    assert str(NetError("bad")) == "bad"


def test_collect_reads_as_the_first_and_keeps_all() -> None:
    a = NetError("late", SourcePos("f", 9, 1))
    b = NetError("early", SourcePos("f", 2, 5))
    err = NetError.collect([a, b])
    assert str(err) == "f:2:5: early (and 1 more problems)"
    assert err.problems == [b, a]
    assert err.pos == SourcePos("f", 2, 5)
