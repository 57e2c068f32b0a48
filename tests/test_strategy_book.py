"""The strategy book: contexts from wrenches, lookup within h (PCA and the residual rule),
learning a demonstration, counting outcomes, a store shared with another book."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skills.learning.book import BookError, StrategyBook
from skills.learning.demonstrator import demonstrate
from skills.learning.store import Demonstration

SENSORS = ("wrist", "fixture")


def _book(path: Path, **kw: object) -> StrategyBook:
    settings = {"cell": "cell", "task": "insert", "h": 1.0, "sensors": SENSORS, **kw}
    return StrategyBook.open(path / "store.sqlite", **settings)  # type: ignore[arg-type]


def _demo(dx: float, seed: int = 0) -> Demonstration:
    d = demonstrate((dx, 0.0), seed, start_position=(0.0, 0.0, 0.05), start_orientation=(0.0, 1.0, 0.0, 0.0))
    return Demonstration(times=d.times, positions=d.positions, quaternions=d.quaternions)


def _context(book: StrategyBook, ty: float, fz: float = -10.0) -> np.ndarray:
    # a press of fz with a torque about y that grows with the error along x (as the fixture's does)
    return book.context_of({"wrist": [0.0, 0.0, fz, 0.0, ty / 2, 0.0], "fixture": [0.0, 0.0, fz, 0.0, ty, 0.0]})


def test_context_is_the_sensors_in_order_with_torques_scaled(tmp_path: Path) -> None:
    book = _book(tmp_path, torque_scale=10.0)
    c = book.context_of({"fixture": [1, 2, 3, 0.1, 0.2, 0.3], "wrist": [4, 5, 6, 0.4, 0.5, 0.6], "other": [0] * 6})
    assert np.allclose(c, [4, 5, 6, 4, 5, 6, 1, 2, 3, 1, 2, 3])


@pytest.mark.parametrize(("wrenches", "match"), [
    ({"wrist": [0.0] * 6}, "no wrench of sensor 'fixture'"),
    ({"wrist": [0.0] * 5, "fixture": [0.0] * 6}, r"wrench.wrist: expected 6 finite numbers"),
    ({"wrist": [float("nan")] + [0.0] * 5, "fixture": [0.0] * 6}, r"wrench.wrist: expected 6 finite"),
    ({"wrist": "abcdef", "fixture": [0.0] * 6}, r"wrench.wrist: not numbers"),
    ([0.0] * 12, "a mapping of sensor to wrench"),
])
def test_bad_wrenches_are_refused_in_one_line(tmp_path: Path, wrenches: object, match: str) -> None:
    with pytest.raises(BookError, match=match) as info:
        _book(tmp_path).context_of(wrenches)  # type: ignore[arg-type]
    assert "\n" not in str(info.value)


def test_an_empty_book_has_nothing_close(tmp_path: Path) -> None:
    book = _book(tmp_path)
    assert book.lookup(_context(book, 1.0)) is None
    with pytest.raises(BookError, match="expected 12 finite numbers"):
        book.lookup([0.0] * 6)


def test_a_demonstration_is_reused_within_h_and_not_beyond(tmp_path: Path) -> None:
    book = _book(tmp_path, h=1.0)
    sid = book.add(_context(book, 0.1), _demo(0.004), labels=["x", "+"], meta={"source": "test"})
    near = book.lookup(_context(book, 0.105))
    assert near is not None and near.strategy_ids == (sid,)
    # one strategy: the generalised goal is its own (eq. 16 with one weight)
    assert np.allclose(near.dmp.goal_position - near.dmp.start_position,
                       _demo(0.004).positions[-1] - _demo(0.004).positions[0], atol=1e-9)
    assert book.lookup(_context(book, 0.12)) is not None  # |c - c_i| = 0.22
    assert book.lookup(_context(book, 0.25)) is None  # |c - c_i| = 1.68 (torques x10): beyond h
    assert book.lookup(_context(book, 0.1), labels=["y"]) is None  # another label path
    assert book.lookup(_context(book, 0.1), labels=["x"]) is not None


def test_lwr_interpolates_between_neighbours(tmp_path: Path) -> None:
    book = _book(tmp_path, h=20.0, pca_min=3)
    for ty, dx in ((0.0, 0.002), (1.0, 0.004), (2.0, 0.006)):
        book.add(_context(book, ty), _demo(dx))
    mid = book.lookup(_context(book, 0.5))
    assert mid is not None and len(mid.strategy_ids) == 3
    moved = (mid.dmp.goal_position - mid.dmp.start_position)[0]
    assert 0.0025 < moved < 0.0045  # between the two nearest corrections, nearer the closer ones


def test_a_context_off_the_learned_directions_is_not_close(tmp_path: Path) -> None:
    # the stored contexts vary only in the torque about y; a failure pressing with another force
    # projects among them, but lies far from their subspace: not a neighbour (the residual rule)
    book = _book(tmp_path, h=1.0, pca_min=3)
    for ty in (0.0, 0.05, 0.1):
        book.add(_context(book, ty), _demo(0.003 + ty / 50))
    assert book.lookup(_context(book, 0.05)) is not None
    assert book.lookup(_context(book, 0.05, fz=-11.0)) is None


def test_outcomes_are_counted_and_another_book_sees_new_strategies(tmp_path: Path) -> None:
    book, other = _book(tmp_path), _book(tmp_path)
    assert other.lookup(_context(other, 1.0)) is None
    sid = book.add(_context(book, 1.0), _demo(0.004))
    book.record([sid], True)
    book.record([sid], False)
    info = book.store.list("cell", "insert")[0]
    assert (info.successes, info.failures) == (1, 1)
    found = other.lookup(_context(other, 1.0))  # the table is rebuilt: the ids changed
    assert found is not None and found.strategy_ids == (sid,)
    assert len(other) == 1


def test_a_demonstration_too_short_to_fit_is_refused(tmp_path: Path) -> None:
    book = _book(tmp_path)
    short = Demonstration(times=np.arange(5) / 100, positions=np.zeros((5, 3)),
                          quaternions=np.tile([1.0, 0.0, 0.0, 0.0], (5, 1)))
    with pytest.raises(BookError, match=r"^demonstration: "):
        book.add(_context(book, 1.0), short)
    assert len(book) == 0


def test_a_deleted_strategy_is_no_longer_used_and_only_new_ones_are_read(tmp_path: Path) -> None:
    book, other = _book(tmp_path, h=1.0), _book(tmp_path, h=1.0)
    a = book.add(_context(book, 0.10), _demo(0.004))
    b = book.add(_context(book, 0.12), _demo(0.005))
    assert set(other.lookup(_context(other, 0.11)).strategy_ids) == {a, b}  # type: ignore[union-attr]
    kept = dict(other._parts)
    c = book.add(_context(book, 0.11), _demo(0.0045))
    assert set(other.lookup(_context(other, 0.11)).strategy_ids) == {a, b, c}  # type: ignore[union-attr]
    assert other._parts[a] is kept[a] and other._parts[b] is kept[b]  # not read again
    book.store.delete(a)
    assert set(other.lookup(_context(other, 0.11)).strategy_ids) == {b, c}  # type: ignore[union-attr]
    assert a not in other._parts
    rev = other.store.revision()
    other.lookup(_context(other, 0.11))
    assert other.store.revision() == rev  # a lookup writes nothing


def test_a_recall_the_book_cannot_answer_fails_the_skill_in_one_line(tmp_path: Path) -> None:
    """A wrench without the book's sensors (a net passing the wrong one) or a store gone bad:
    the skill fails with the reason, it never raises into the controller."""
    import skills
    from bus.messages import ArmState
    from bus.testing import sample_messages
    from controller.skillhost import Context
    from skills.arm import ArmLink

    book = _book(tmp_path)
    readings = skills.Readings(list(SENSORS))
    for s in SENSORS:
        readings.add(s, np.array([0.0]), np.zeros((1, 6)))
    link = ArmLink("arm", None, "wrist")  # type: ignore[arg-type]  # no command is sent: the skill fails first
    link.on_state(next(m for m in sample_messages() if isinstance(m, ArmState)))
    ctx = Context({"arm": link}, readings, strategies=book)
    skill = skills.create("recall_strategy", name="recall", arm="arm", params={"wrench": {"elbow": [0.0] * 6}})
    skill.start(ctx)
    out = skill.update(ctx)
    assert out is not None and out.event == skills.FAILED
    assert out.data["reason"] == "no lookup: wrench: no wrench of sensor 'wrist' (the context needs wrist, fixture)"
    assert out.data["strategies"] == []
    book.close()
    skill = skills.create("recall_strategy", name="recall", arm="arm", params={})
    skill.start(ctx)  # the store is closed: a StoreError inside, a failed skill outside
    out = skill.update(ctx)
    assert out is not None and out.event == skills.FAILED and out.data["reason"].startswith("no lookup: ")
