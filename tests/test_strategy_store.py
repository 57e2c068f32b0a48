"""The strategy store (skills.learning.store): a real SQLite file, real processes, SIGKILL.

The API, what is refused on the way in, what a tampered row reads as (one StoreError naming
the database and the strategy), kill -9 at random moments of a writing process, two processes
writing at once, and a strategy added by one process found by another's ``near`` query.
"""

from __future__ import annotations

import os
import random
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from skills.learning import store as store_module
from skills.learning.store import (
    Demonstration,
    DuplicateStrategyError,
    SqliteStore,
    StoreError,
    Strategy,
    StrategyError,
    UnknownStrategyError,
)
from waiting import wait_until

ROOT = Path(__file__).resolve().parent.parent


def _demo(T: int = 50, seed: int = 0) -> Demonstration:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(T, 4))
    return Demonstration(np.linspace(0.0, 2.0, T), rng.normal(size=(T, 3)), q / np.linalg.norm(q, axis=1, keepdims=True))


def _strategy(context=(0.0, 0.0, 0.0), *, cell: str = "pih_single_arm", task: str = "insert",
              labels=("x", "-", "6"), seed: int = 0, **kw) -> Strategy:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    fields = dict(cell=cell, task=task, context=np.asarray(context, dtype=float), labels=labels,
                  dmp={"w_pos": rng.normal(size=(3, 20)), "w_rot": rng.normal(size=(3, 20)), "tau": np.array(1.5),
                       "goal_pos": rng.normal(size=3)},
                  demo=_demo(seed=seed), meta={"basis": 20, "alpha_z": 48.0})
    fields.update(kw)
    return Strategy.new(**fields)  # type: ignore[arg-type]


@pytest.fixture
def db(tmp_path: Path) -> Path:
    return tmp_path / "strategies.sqlite"


# -- the API -----------------------------------------------------------------------------------


def test_a_strategy_reads_back_bit_for_bit(db: Path) -> None:
    s = _strategy((0.1, -2.5, 1e-300), meta={"basis": 20, "nested": {"a": [1, 2.5, None, "t"]}})
    with SqliteStore(db) as store:
        assert store.add(s) == s.id
    with SqliteStore(db, create=False) as store:
        back = store.get(s.id)
    assert back.same_as(s) and back.digest() == s.digest()
    assert (back.id, back.cell, back.task, back.labels, back.created_at) == (s.id, s.cell, s.task, ("x", "-", "6"),
                                                                              s.created_at)
    assert back.meta == {"basis": 20, "nested": {"a": [1, 2.5, None, "t"]}}
    assert back.context.tobytes() == s.context.tobytes()
    assert set(back.dmp) == {"w_pos", "w_rot", "tau", "goal_pos"}
    for name in s.dmp:
        assert back.dmp[name].shape == s.dmp[name].shape and back.dmp[name].tobytes() == s.dmp[name].tobytes()
    for name, a in s.demo.arrays().items():
        assert back.demo.arrays()[name].tobytes() == a.tobytes()
    assert uuid.UUID(s.id).version == 4 and s.id != _strategy().id
    assert not back.context.flags.writeable  # held read-only: nobody changes a stored strategy by accident


def test_near_orders_by_context_distance_and_filters_task_and_labels(db: Path) -> None:
    store = SqliteStore(db)
    far = store.add(_strategy((3.0, 0.0, 0.0), labels=["x", "+"]))
    mid = store.add(_strategy((0.0, 2.0, 0.0), labels=["x", "-", "6"]))
    near = store.add(_strategy((0.5, 0.0, 0.0), labels=["y"]))
    store.add(_strategy((0.0, 0.0, 0.0), task="retract"))
    store.add(_strategy((0.0, 0.0, 0.0), cell="other_cell"))
    found = store.near("pih_single_arm", "insert", [0.0, 0.0, 0.0])
    assert [n.strategy.id for n in found] == [near, mid, far]
    assert [round(n.distance, 9) for n in found] == [0.5, 2.0, 3.0]
    assert [n.strategy.id for n in store.near("pih_single_arm", "insert", [0.0, 0.0, 0.0], k=2)] == [near, mid]
    assert [n.strategy.id for n in store.near("pih_single_arm", "insert", [0, 0, 0], labels=["x"])] == [mid, far]
    assert [s.id for s in store.find("pih_single_arm", "insert", labels=["x", "-"])] == [mid]
    assert [s.id for s in store.find("pih_single_arm", "insert")] == [far, mid, near]  # oldest first
    assert store.near("pih_single_arm", "nothing_yet", [0.0, 0.0, 0.0]) == []
    with pytest.raises(StrategyError, match="has 2 entries, the strategies of pih_single_arm/insert have 3"):
        store.near("pih_single_arm", "insert", [0.0, 0.0])
    with pytest.raises(StrategyError, match="k: must be a whole number"):
        store.near("pih_single_arm", "insert", [0.0, 0.0, 0.0], k=0)
    assert [i.id for i in store.list("pih_single_arm", "insert")] == [far, mid, near]
    assert len(store.list(task="insert")) == 4
    assert len(store.list()) == 5 and [i.cell for i in store.list(cell="other_cell")] == ["other_cell"]
    store.close()


def test_outcomes_delete_duplicates_and_one_context_length_per_task(db: Path) -> None:
    store = SqliteStore(db)
    s = _strategy()
    store.add(s)
    for ok in (True, np.True_, False):
        store.record_outcome(s.id, success=ok)
    back = store.get(s.id)
    assert (back.successes, back.failures) == (2, 1) and back.same_as(back) and not back.same_as(s)
    assert back.digest() == s.digest()  # counts change; the strategy does not
    with pytest.raises(DuplicateStrategyError, match=f"{s.id} is already in the store"):
        store.add(s)
    with pytest.raises(StrategyError, match="context has 4 entries, the strategies of pih_single_arm/insert have 3"):
        store.add(_strategy((0.0, 0.0, 0.0, 0.0)))
    store.add(_strategy((0.0, 0.0, 0.0, 0.0), task="other_task"))
    with pytest.raises(StrategyError, match="success: must be True or False"):
        store.record_outcome(s.id, 1)  # type: ignore[arg-type]
    store.delete(s.id)
    missing = str(uuid.uuid4())
    for call in (lambda: store.get(s.id), lambda: store.delete(s.id), lambda: store.record_outcome(missing, True)):
        with pytest.raises(UnknownStrategyError, match=f"{db}: no strategy"):
            call()
    with pytest.raises(StrategyError, match="not a UUID in canonical form"):
        store.get("../../etc/passwd")
    assert store.integrity() == ["ok"]
    store.close()


def test_import_is_all_or_nothing(db: Path) -> None:
    store = SqliteStore(db)
    kept = _strategy()
    store.add(kept)
    batch = [_strategy((1.0, 1.0, 1.0)), kept]
    with pytest.raises(DuplicateStrategyError, match="1 strategies are already in the store"):
        store.import_strategies(batch)
    assert [i.id for i in store.list()] == [kept.id]  # the new one was not written either
    with pytest.raises(StrategyError, match="context has 2 entries"):
        store.import_strategies([_strategy((1.0, 1.0, 1.0)), _strategy((1.0, 1.0))])
    assert len(store.list()) == 1
    store.record_outcome(kept.id, True)
    assert store.import_strategies(batch, replace=True) == 2
    assert {i.id for i in store.list()} == {s.id for s in batch}
    assert store.get(kept.id).successes == 0  # replaced whole, counts included
    with pytest.raises(DuplicateStrategyError, match="given twice"):
        store.import_strategies([batch[0], batch[0]], replace=True)
    store.close()


def test_a_fitted_cartesian_dmp_is_stored_and_comes_back(db: Path) -> None:
    from skills.learning.dmp import CartesianDemo, CartesianDmp

    t = np.linspace(0.0, 1.0, 200)
    angle = 0.3 * t
    demo = CartesianDemo(times=t, positions=np.stack([0.1 * t, 0.02 * np.sin(6 * t), -0.05 * t], axis=1),
                         quaternions=np.stack([np.cos(angle), np.zeros_like(t), np.zeros_like(t), np.sin(angle)], axis=1))
    dmp = CartesianDmp.fit(demo, n_weights=15)
    params = {k: v for k, v in dmp.to_arrays().items() if not k.startswith("demo_")}  # the demo has its own place
    s = Strategy.new(cell="pih_single_arm", task="insert", context=[0.2, -0.1, 0.0], labels=["x", "-"], dmp=params,
                     demo=Demonstration(demo.times, demo.positions, demo.quaternions), meta={"n_weights": 15})
    with SqliteStore(db) as store:
        store.add(s)
        back = store.near("pih_single_arm", "insert", [0.0, 0.0, 0.0], demos=False)[0].strategy
    again = CartesianDmp.from_arrays(back.dmp)  # format_version comes back as float64 1.0
    assert again.weights_position.tobytes() == dmp.weights_position.tobytes()
    assert again.goal_orientation.tobytes() == dmp.goal_orientation.tobytes() and again.tau0 == dmp.tau0


# -- validation on the way in ------------------------------------------------------------------

T = 50
_GOOD = dict(times=np.linspace(0, 1, T), positions=np.zeros((T, 3)), quaternions=np.tile([1.0, 0, 0, 0], (T, 1)))


@pytest.mark.parametrize(("change", "message"), [
    ({"times": np.r_[0.0, np.linspace(0, 1, T - 1)]}, "demo.times: must be strictly increasing"),
    ({"times": np.array([0.0])}, r"demo.times: must have shape \(T,\) with T >= 2"),
    ({"positions": np.zeros((T, 2))}, r"demo.positions: must have shape \(50, 3\)"),
    ({"quaternions": np.tile([1.0, 0.1, 0, 0], (T, 1))}, "row 0 is not a unit quaternion"),
    ({"quaternions": np.tile([1.0, 0.05, 0, 0], (T, 1))}, r"norm off by 0.00125, tolerance 0.001\)"),
    ({"positions": np.full((T, 3), np.nan)}, "demo.positions: has 150 NaN or infinite"),
    ({"times": np.array(["a", "b"])}, "demo.times: must hold real numbers"),
])
def test_bad_demonstrations_are_refused(change: dict, message: str) -> None:
    with pytest.raises(StrategyError, match=message):
        Demonstration(**{**_GOOD, **change})


@pytest.mark.parametrize(("change", "message"), [
    ({"context": [0.0, np.inf]}, "context: has 1 NaN or infinite"),
    ({"context": np.zeros((2, 2))}, "context: must be a vector"),
    ({"context": []}, "context: must be a vector of 1-4096"),
    ({"cell": "../cell"}, "cell: '../cell' is not a plain name"),
    ({"task": "in sert"}, "task: 'in sert' is not a plain name"),
    ({"labels": "x-6"}, "labels: must be a list of strings"),
    ({"labels": ["x", ""]}, r"labels\[1\]: '' is not a label"),
    ({"labels": ["x\n"]}, r"labels\[0\]"),
    ({"dmp": {}}, "dmp: must hold 1-64 arrays"),
    ({"dmp": {"a.b": np.zeros(3)}}, "dmp: array name 'a.b' is not an identifier"),
    ({"dmp": {"w": np.array([1.0, np.nan])}}, "dmp.w: has 1 NaN"),
    ({"dmp": {"w": np.array([True, False])}}, "dmp.w: must hold real numbers"),
    ({"dmp": {"w": np.array([object()])}}, "dmp.w: must hold real numbers"),
    ({"dmp": {"w": np.zeros((1, 1, 1, 1, 1))}}, "dmp.w: has 5 dimensions"),
    ({"meta": {"x": float("nan")}}, "meta.x: nan is not a finite number"),
    ({"meta": {"x": {1, 2}}}, "meta.x: set is not a JSON value"),
    ({"meta": {1: 2}}, "meta: key 1 is not a string"),
    ({"meta": [1]}, "meta: must be a JSON object"),
    ({"demo": "demo.csv"}, "demo: must be a Demonstration"),
])
def test_bad_strategies_are_refused_naming_the_field(change: dict, message: str) -> None:
    with pytest.raises(StrategyError, match=message):
        _strategy(**change)


def test_other_fields_and_size_are_checked(monkeypatch: pytest.MonkeyPatch) -> None:
    s = _strategy()
    for field, value, message in (("id", "not-a-uuid", "id: 'not-a-uuid' is not a UUID"),
                                  ("id", s.id.upper(), "is not a UUID in canonical form"),
                                  ("created_at", "yesterday", "created_at: 'yesterday' is not a UTC time"),
                                  ("created_at", "2026-02-30T00:00:00.000000Z", "not a valid date"),
                                  ("successes", -1, "successes: must be a whole number >= 0"),
                                  ("failures", True, "failures: must be a whole number")):
        fields = {f: getattr(s, f) for f in ("id", "cell", "task", "context", "labels", "dmp", "demo", "meta",
                                             "created_at", "successes", "failures")}
        with pytest.raises(StrategyError, match=message):
            Strategy(**{**fields, field: value})
    monkeypatch.setattr(store_module, "MAX_STRATEGY_BYTES", 4_000)
    with pytest.raises(StrategyError, match="bytes together, above the limit of 4,000"):
        _strategy()


# -- opening the wrong file --------------------------------------------------------------------


def test_files_that_are_not_a_store_are_one_clear_error(tmp_path: Path) -> None:
    text = tmp_path / "notes.sqlite"
    text.write_text("hello, not a database\n" * 100)
    other = tmp_path / "other.sqlite"
    with sqlite3.connect(other) as c:
        c.execute("CREATE TABLE users (name TEXT)")
    fifo = tmp_path / "fifo.sqlite"
    os.mkfifo(fifo)  # SQLite would block reading it
    empty = tmp_path / "empty.sqlite"
    empty.write_bytes(b"")
    for path, create, message in ((text, True, "not an SQLite database"),
                                  (other, True, "an SQLite database but not a strategy store .tables users"),
                                  (tmp_path / "missing.sqlite", False, "no such strategy store"),
                                  (empty, False, "an empty SQLite database, not a strategy store"),
                                  (tmp_path, True, "is a directory"),
                                  (fifo, True, "not a regular file"),
                                  (tmp_path / "no" / "dir.sqlite", True, "cannot open")):
        with pytest.raises(StoreError, match=message) as info:
            SqliteStore(path, create=create)
        assert str(path) in str(info.value)
    assert text.read_text().startswith("hello")  # not turned into a database
    newer = tmp_path / "newer.sqlite"
    SqliteStore(newer).close()
    with sqlite3.connect(newer) as c:
        c.execute("UPDATE schema_version SET version = 99")
    with pytest.raises(StoreError, match="schema version 99 is newer than this petricell's"):
        SqliteStore(newer)


def test_the_file_is_in_wal_mode_with_full_sync(db: Path) -> None:
    SqliteStore(db).close()
    with sqlite3.connect(db) as c:
        assert c.execute("PRAGMA journal_mode").fetchone()[0] == "wal"  # persistent in the file
        assert c.execute("SELECT version FROM schema_version").fetchall() == [(1,)]
    store = SqliteStore(db)
    assert store._db.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL
    assert store._db.execute("PRAGMA busy_timeout").fetchone()[0] == 10_000
    store.close()


# -- tampering ---------------------------------------------------------------------------------

_NAN = np.array([np.nan]).tobytes()


@pytest.mark.parametrize(("sql", "params", "message"), [
    ("UPDATE arrays SET data = substr(data, 1, 8) WHERE part = 'dmp' AND name = 'w_pos'", (),
     "array dmp.w_pos: 8 bytes for shape"),
    ("UPDATE arrays SET shape = '[2, 2]' WHERE part = 'dmp' AND name = 'w_pos'", (), "480 bytes for shape"),
    ("UPDATE arrays SET shape = 'three by twenty' WHERE part = 'dmp' AND name = 'w_pos'", (), "is not a list of sizes"),
    ("UPDATE arrays SET data = 'hello' WHERE part = 'demo' AND name = 'times'", (), "data is text, not a blob"),
    ("UPDATE arrays SET data = ? WHERE part = 'dmp' AND name = 'tau'", (_NAN,), "dmp.tau: data does not match its sha256"),
    ("UPDATE arrays SET sha256 = 'abc' WHERE part = 'dmp' AND name = 'tau'", (), "sha256 'abc' is not a sha256"),
    ("UPDATE arrays SET sha256 = ? WHERE part = 'demo' AND name = 'times'", ("0" * 64,),
     "does not match (its sha256|the digest)"),  # the digest when the demonstration is not read
    ("UPDATE arrays SET data = CAST(? AS TEXT) WHERE part = 'dmp' AND name = 'tau'", (b"\xff" * 8,),
     "data is text, not a blob"),
    ("UPDATE strategies SET labels = CAST(? AS TEXT)", (b"[\"\xff\"]",), "labels: stored as _Undecodable, not text"),
    ("UPDATE strategies SET id = CAST(? AS TEXT)", (b"\xff",), "id: b'.xff' is not a UUID"),
    ("UPDATE arrays SET data = zeroblob(length(data)) WHERE part = 'dmp' AND name = 'tau'", (),
     "array dmp.tau: data does not match its sha256"),
    ("INSERT INTO arrays SELECT strategy_id, 'dmp', 'extra', shape, sha256, data FROM arrays WHERE part = 'dmp' "
     "AND name = 'tau'", (), "does not match the digest"),
    ("DELETE FROM arrays WHERE part = 'demo' AND name = 'quaternions'", (), "array.s. quaternions missing"),
    ("DELETE FROM arrays WHERE part = 'context'", (), "context array is missing"),
    ("UPDATE strategies SET digest = 'feed'", (), "does not match the digest"),
    ("UPDATE strategies SET labels = '[\"x\", 6'", (), "labels or meta: not JSON"),
    ("UPDATE strategies SET labels = '{\"x\": 1}'", (), "labels: not a list"),
    ("UPDATE strategies SET meta = '[1, 2]'", (), "meta: must be a JSON object"),
    ("UPDATE strategies SET meta = x'00ff'", (), "meta: stored as bytes, not text"),
    ("UPDATE strategies SET successes = 'many'", (), "successes: must be a whole number"),
    ("UPDATE strategies SET cell = '../../x'", (), "cell: '../../x' is not a plain name"),
    ("UPDATE strategies SET created_at = 'last tuesday'", (), "created_at"),
    ("UPDATE strategies SET context_dim = 4", (), "context"),
])
def test_a_tampered_row_is_one_store_error_naming_db_and_strategy(db: Path, sql: str, params: tuple,
                                                                  message: str) -> None:
    s = _strategy()
    with SqliteStore(db) as store:
        store.add(s)
    with sqlite3.connect(db) as c:
        c.execute(sql, params)
    store = SqliteStore(db)
    reads = [store.export] if "SET id" in sql else [lambda: store.get(s.id), store.export]
    if "SET cell" not in sql and "SET id" not in sql:  # else find and near look elsewhere
        reads += [lambda: store.find(s.cell, s.task), lambda: store.near(s.cell, s.task, [0.0, 0.0, 0.0]),
                  lambda: store.find(s.cell, s.task, demos=False)]
    for read in reads:
        with pytest.raises(StoreError, match=message) as info:
            read()
        assert type(info.value) is StoreError  # not a StrategyError: the input was fine, the row is not
        named = "with an unreadable id (row 1)" if "SET id" in sql else s.id
        assert str(info.value).startswith(f"{db}: strategy {named}: damaged or tampered row: ")
        assert "\n" not in str(info.value)
    store.close()


def test_a_forgery_with_every_hash_recomputed_still_meets_validation(db: Path) -> None:
    s = _strategy()
    with SqliteStore(db) as store:
        store.add(s)
    times = s.demo.times.copy()
    times[5] = np.nan
    arrays = [(p, n, list(a.shape), store_module._array_hash(times if n == "times" else a)) for p, n, a in s._arrays()]
    with sqlite3.connect(db) as c:
        c.execute("UPDATE arrays SET data = ?, sha256 = ? WHERE name = 'times'", (times.tobytes(), arrays[-3][3]))
        c.execute("UPDATE strategies SET digest = ?", (store_module._digest(s._header(), arrays),))
    with SqliteStore(db) as store, pytest.raises(StoreError, match=f"strategy {s.id}: .*demo.times: has 1 NaN"):
        store.get(s.id)


def test_without_demonstrations_the_rest_is_read_and_checked(db: Path) -> None:
    s = _strategy()
    with SqliteStore(db) as store:
        store.add(s)
        light = store.find(s.cell, s.task, demos=False)[0]
        assert light.demo is None and light.context.tobytes() == s.context.tobytes()
        assert all(light.dmp[n].tobytes() == a.tobytes() for n, a in s.dmp.items())
        assert store.near(s.cell, s.task, [0.0, 0.0, 0.0], demos=False)[0].strategy.demo is None
        for write in (store.add, lambda x: store.import_strategies([x], replace=True)):
            with pytest.raises(StrategyError, match="has no demonstration"):
                write(light)
        with pytest.raises(StrategyError, match="read without its demonstration"):
            light.digest()


def test_an_oversized_blob_is_refused_without_fetching_it(db: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    s = _strategy()
    with SqliteStore(db) as store:
        store.add(s)
    with sqlite3.connect(db) as c:
        c.execute("UPDATE arrays SET data = zeroblob(8192), shape = '[1024]' WHERE part = 'dmp' AND name = 'tau'")
    monkeypatch.setattr(store_module, "MAX_STRATEGY_BYTES", 4096)  # the limit, scaled down
    with SqliteStore(db) as store, pytest.raises(StoreError, match="data is blob, not a blob within 4,096 bytes"):
        store.get(s.id)


# -- processes ---------------------------------------------------------------------------------

WRITER = textwrap.dedent("""
    import random, sys
    import numpy as np
    from skills.learning.store import Demonstration, SqliteStore, Strategy
    store = SqliteStore(sys.argv[1])
    rng = np.random.default_rng(int(sys.argv[2]))
    mine = []
    print("ready", flush=True)
    for i in range(int(sys.argv[3])):
        T = int(rng.integers(500, 3000))  # 30-190 kB of arrays: a kill lands inside writes
        q = rng.normal(size=(T, 4))
        demo = Demonstration(np.cumsum(rng.uniform(1e-3, 2e-3, T)), rng.normal(size=(T, 3)),
                             q / np.linalg.norm(q, axis=1, keepdims=True))
        s = Strategy.new(cell="c", task="t", context=rng.normal(size=6), labels=["x", "-", str(i % 8)],
                         dmp={"w_pos": rng.normal(size=(3, 30)), "w_rot": rng.normal(size=(3, 30))},
                         demo=demo, meta={"i": i})
        op = i % 5
        if op == 3 and mine:
            victim = mine.pop(int(rng.integers(len(mine))))
            print("begin delete", victim, flush=True); store.delete(victim)
        elif op == 4 and mine:
            print("begin outcome", mine[-1], flush=True); store.record_outcome(mine[-1], True)
        else:
            print("begin add", s.id, flush=True); store.add(s); mine.append(s.id)
        print("done", flush=True)
""")


def _writer(db: Path, seed: int, n: int) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-c", WRITER, str(db), str(seed), str(n)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)


def _replay(lines: list[str], ids: set[str]) -> tuple[set[str], tuple[str, str] | None]:
    """The ids the acknowledged operations leave, and the operation under way when killed."""
    pending = None
    for line in lines:
        if line.startswith("begin "):
            _, op, sid = line.split()
            pending = (op, sid)
        elif line == "done" and pending:
            op, sid = pending
            if op == "add":
                ids.add(sid)
            elif op == "delete":
                ids.discard(sid)
            pending = None
    return ids, pending


@pytest.mark.slow
def test_sigkill_mid_write_leaves_every_row_whole(db: Path) -> None:
    rng = random.Random(20261218)
    expected: set[str] = set()
    ops = mid_write = 0
    for round_ in range(10):
        # the writer's acknowledgements go to a file: a pipe read line by line and then by
        # communicate() loses what the line reader had buffered
        log = db.with_name(f"writer-{round_}.log")
        with open(log, "w") as out_file:
            proc = subprocess.Popen([sys.executable, "-c", WRITER, str(db), str(round_), "10000"], stdout=out_file,
                                    stderr=subprocess.PIPE, text=True, cwd=ROOT)
        # the first operation acknowledged, then a kill at a random moment
        wait_until(lambda log=log, proc=proc: "\ndone\n" in log.read_text() or proc.poll() is not None, 60,
                   "the writer's first acknowledged operation")
        time.sleep(rng.uniform(0.0, 0.5))
        proc.send_signal(signal.SIGKILL)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == -signal.SIGKILL, err
        lines = log.read_text().split("\n")
        ops += sum(line == "done" for line in lines)
        expected, pending = _replay(lines, expected)
        mid_write += pending is not None
        with SqliteStore(db, create=False) as store:
            assert store.integrity() == ["ok"]
            whole = store.export()  # every row reads back and matches its digest, or this raises
            present = {s.id for s in whole}
            assert all(s.demo.samples >= 500 and s.meta["i"] >= 0 for s in whole)
        # an acknowledged commit is never lost; the one under way is there whole or not at all
        if pending and pending[0] == "add" and pending[1] in present:
            expected.add(pending[1])
        if pending and pending[0] == "delete" and pending[1] not in present:
            expected.discard(pending[1])
        assert present == expected, f"round {round_}: {len(present ^ expected)} ids differ"
    print(f"\n{ops} operations acknowledged; {mid_write} of 10 kills during an operation")
    assert ops >= 10
    with sqlite3.connect(db) as c:
        assert c.execute("PRAGMA integrity_check").fetchall() == [("ok",)]


def test_two_processes_write_one_store_at_once(db: Path) -> None:
    shared = _strategy((0.0,) * 6, cell="c", task="t")
    with SqliteStore(db) as store:
        store.add(shared)
    counter = textwrap.dedent("""
        import sys
        from skills.learning.store import SqliteStore
        store = SqliteStore(sys.argv[1])
        for _ in range(40):
            store.record_outcome(sys.argv[2], sys.argv[3] == "ok")
    """)
    procs = [_writer(db, seed, 25) for seed in (1, 2)]
    procs += [subprocess.Popen([sys.executable, "-c", counter, str(db), shared.id, verdict], cwd=ROOT,
                               stderr=subprocess.PIPE, text=True) for verdict in ("ok", "failed")]
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    with SqliteStore(db, create=False) as store:
        assert store.integrity() == ["ok"]
        back = store.get(shared.id)
        assert (back.successes, back.failures) == (40, 40)  # no increment lost to another process
        # each writer: 25 operations, of which 15 adds, 5 deletes (of its own), 5 outcomes
        assert len(store.export()) == 1 + 2 * 10


def test_two_processes_create_the_same_store_at_once(tmp_path: Path) -> None:
    db = tmp_path / "new.sqlite"
    procs = [_writer(db, seed, 3) for seed in range(3)]
    for p in procs:
        _, err = p.communicate(timeout=60)
        assert p.returncode == 0, err
    with SqliteStore(db, create=False) as store:
        assert len(store.list()) == 3 * 3 and store.integrity() == ["ok"]


def test_a_strategy_added_by_one_process_is_found_by_anothers_near_query(db: Path) -> None:
    SqliteStore(db).close()
    watcher = textwrap.dedent("""
        import sys, time
        from skills.learning.store import SqliteStore
        store = SqliteStore(sys.argv[1], create=False)
        print("ready", flush=True)
        deadline = time.time() + 60
        while time.time() < deadline:
            found = store.near("pih_single_arm", "insert", [0.0, 0.0, 0.0], k=1)
            if found:
                print(time.time(), found[0].strategy.id, found[0].strategy.digest(), flush=True)
                break
            time.sleep(0.005)
    """)
    proc = subprocess.Popen([sys.executable, "-c", watcher, str(db)], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    s = _strategy(seed=7)
    start = time.time()
    with SqliteStore(db) as store:
        store.add(s)
    stored = time.time()
    out, _ = proc.communicate(timeout=90)
    seen_at, sid, digest = out.split()
    assert (sid, digest) == (s.id, s.digest())
    latency = float(seen_at) - start
    print(f"\nadd {1000 * (stored - start):.1f} ms; found by the other process {1000 * latency:.1f} ms "
          "after the add began (goal: 1000 ms)")
    assert latency < 30.0  # only a bound on failure: speed is measured in bench/strategy_store.py
