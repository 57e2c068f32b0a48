"""``cell strategies list|show|delete|export|import``: real processes on a real store file.

Export + import round-trips every strategy bit for bit (outcome counts included); bad
arguments, files that are not a store and corrupt or hostile export directories are each one
``cell: error:`` line and exit 2, and a refused import writes nothing.
"""

from __future__ import annotations

import hashlib
import io
import json
import sqlite3
import subprocess
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from controller.cli.main import main
from controller.strategyexport import INDEX, write_export
from skills.learning.store import Demonstration, SqliteStore, Strategy

ROOT = Path(__file__).resolve().parent.parent


def cell(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "controller.cli.main", "strategies", *args], capture_output=True,
                          text=True, timeout=60, cwd=ROOT)


def _strategy(seed: int, cell_id: str = "pih_single_arm", task: str = "insert", sid: str | None = None) -> Strategy:
    rng = np.random.default_rng(seed)
    T = 40 + seed
    q = rng.normal(size=(T, 4))
    fields = dict(cell=cell_id, task=task, context=rng.normal(size=5), labels=["x", "-", str(seed % 8)],
                  dmp={"w_pos": rng.normal(size=(3, 25)), "w_rot": rng.normal(size=(3, 25)),
                       "goal": rng.normal(size=7), "tau": np.array(1.0 + seed)},
                  demo=Demonstration(np.linspace(0, 1.5, T), rng.normal(size=(T, 3)),
                                     q / np.linalg.norm(q, axis=1, keepdims=True)),
                  meta={"basis": 25, "seed": seed})
    if sid is None:
        return Strategy.new(**fields)  # type: ignore[arg-type]
    return Strategy(id=sid, **fields)  # type: ignore[arg-type]


@pytest.fixture
def store_a(tmp_path: Path) -> tuple[Path, list[Strategy]]:
    path = tmp_path / "a.sqlite"
    made = [_strategy(0), _strategy(1), _strategy(2, task="retract"), _strategy(3, cell_id="cell_two")]
    with SqliteStore(path) as store:
        for s in made:
            store.add(s)
        store.record_outcome(made[0].id, True)
        store.record_outcome(made[0].id, False)
        store.record_outcome(made[1].id, True)
        made = store.export()
    return path, made


def _one_error_line(result: subprocess.CompletedProcess[str], *needles: str) -> str:
    assert result.returncode == 2, result
    err = result.stderr.strip()
    assert err.startswith("cell: error: ") and "\n" not in err and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


def test_export_then_import_round_trips_every_strategy(store_a: tuple[Path, list[Strategy]], tmp_path: Path) -> None:
    a, made = store_a
    out = tmp_path / "exported"
    r = cell("export", str(a), str(out))
    assert r.returncode == 0 and "4 strategies exported" in r.stdout, r.stderr
    index = json.loads((out / INDEX).read_text())
    assert index["format"] == "petricell-strategies" and index["version"] == 1
    assert [e["id"] for e in index["strategies"]] == [s.id for s in made]
    for entry, s in zip(index["strategies"], made, strict=True):
        assert entry["context"] == s.context.tolist() and entry["labels"] == list(s.labels)
        assert (entry["successes"], entry["failures"]) == (s.successes, s.failures)
        blob = (out / entry["file"]).read_bytes()
        assert hashlib.sha256(blob).hexdigest() == entry["sha256"]
        with np.load(io.BytesIO(blob), allow_pickle=False) as npz:  # plain arrays, no pickle needed
            assert sorted(npz.files) == sorted([f"dmp.{n}" for n in s.dmp] + ["demo.times", "demo.positions",
                                                                               "demo.quaternions"])
    b = tmp_path / "b.sqlite"
    _one_error_line(cell("import", str(b), str(out)), "no such strategy store")
    assert not b.exists()
    r = cell("import", str(b), str(out), "--create")
    assert r.returncode == 0 and "4 strategies imported" in r.stdout, r.stderr
    with SqliteStore(b, create=False) as store:
        back = store.export()
    assert [s.id for s in back] == [s.id for s in made]
    assert all(x.same_as(y) for x, y in zip(back, made, strict=True))  # arrays bit for bit, counts equal
    assert (back[0].successes, back[0].failures) == (1, 1)
    _one_error_line(cell("import", str(b), str(out)), "4 strategies are already in the store", "--replace")
    assert cell("import", str(b), str(out), "--replace").returncode == 0
    only = tmp_path / "only_cell_two"
    assert cell("export", str(a), str(only), "--cell", "cell_two").returncode == 0
    assert [e["cell"] for e in json.loads((only / INDEX).read_text())["strategies"]] == ["cell_two"]
    _one_error_line(cell("export", str(a), str(out)), "exists and is not an empty directory")


def test_list_show_and_delete(store_a: tuple[Path, list[Strategy]]) -> None:
    a, made = store_a
    r = cell("list", str(a))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[0].split()[:4] == ["ID", "CELL", "TASK", "LABELS"] and len(lines) == 5
    assert lines[1].split()[:6] == [made[0].id, "pih_single_arm", "insert", "x/-/0", "5", "1"]
    listed = json.loads(cell("list", str(a), "--cell", "pih_single_arm", "--task", "insert", "--json").stdout)
    assert [e["id"] for e in listed] == [made[0].id, made[1].id]
    assert listed[0]["context"] == made[0].context.tolist()
    r = cell("show", str(a), made[2].id[:8])
    assert r.returncode == 0 and made[2].id in r.stdout and "retract" in r.stdout, r.stderr
    assert "x / - / 2" in r.stdout and "42 samples over 1.500 s" in r.stdout
    shown = json.loads(cell("show", str(a), made[1].id, "--json").stdout)
    assert np.array(shown["dmp"]["w_pos"]["values"]).tobytes() == made[1].dmp["w_pos"].tobytes()
    assert np.array(shown["demonstration"]["quaternions"]).tobytes() == made[1].demo.quaternions.tobytes()
    r = cell("delete", str(a), made[3].id)
    assert r.returncode == 0 and f"deleted strategy {made[3].id}" in r.stdout, r.stderr
    _one_error_line(cell("delete", str(a), made[3].id), f"no strategy {made[3].id}")
    with SqliteStore(a) as store:
        assert [i.id for i in store.list()] == [s.id for s in made[:3]]


def test_bad_arguments_and_files_are_one_line_and_exit_2(store_a: tuple[Path, list[Strategy]], tmp_path: Path) -> None:
    a, made = store_a
    text = tmp_path / "notes.sqlite"
    text.write_text("not a database at all\n" * 50)
    other = tmp_path / "other.sqlite"
    with sqlite3.connect(other) as c:
        c.execute("CREATE TABLE t (x)")
    _one_error_line(cell("list", str(tmp_path / "missing.sqlite")), "missing.sqlite: no such strategy store")
    _one_error_line(cell("list", str(text)), "notes.sqlite: not an SQLite database")
    _one_error_line(cell("show", str(other), "abcd"), "not a strategy store")
    _one_error_line(cell("show", str(a), "ab"), "give at least 4 characters")
    _one_error_line(cell("list", str(a), "--cell", "../x"), "is not a plain name")
    _one_error_line(cell("import", str(a), str(tmp_path)), f"{INDEX}: missing")
    _one_error_line(cell("frobnicate", str(a)), "invalid choice")
    assert text.read_text().startswith("not a database")
    # a tampered row: one line naming the store and the strategy
    with sqlite3.connect(a) as c:
        c.execute("UPDATE arrays SET data = zeroblob(length(data)) WHERE strategy_id = ? AND name = 'goal'",
                  (made[0].id,))
    _one_error_line(cell("show", str(a), made[0].id), str(a), made[0].id, "array dmp.goal: data does not match its sha256")
    r = cell("show", str(a), made[1].id)  # a whole id is shown without reading the damaged one
    assert r.returncode == 0 and made[1].id in r.stdout, r.stderr


def test_an_ambiguous_id_prefix_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "s.sqlite"
    with SqliteStore(path) as store:
        store.add(_strategy(0, sid="0badc0de-0000-4000-8000-000000000001"))
        store.add(_strategy(1, sid="0badc0de-0000-4000-8000-000000000002"))
    assert main(["strategies", "show", str(path), "0badc0de"]) == 2
    assert "names 2 strategies" in capsys.readouterr().err
    assert main(["strategies", "show", str(path), "0BADC0DE-0000-4000-8000-000000000002"]) == 0
    assert "0badc0de-0000-4000-8000-000000000002" in capsys.readouterr().out


# -- corrupt and hostile exports ---------------------------------------------------------------


def _index(d: Path) -> dict:
    return json.loads((d / INDEX).read_text())


def _save(d: Path, doc: dict) -> None:
    (d / INDEX).write_text(json.dumps(doc))


def _edit(key: str, value: object) -> Callable[[Path], None]:
    def apply(d: Path) -> None:
        doc = _index(d)
        if value is KeyError:
            del doc["strategies"][1][key]
        else:
            doc["strategies"][1][key] = value
        _save(d, doc)
    return apply


def _rewrite_npz(change: Callable[[dict], dict]) -> Callable[[Path], None]:
    """Replace strategy 1's arrays by ``change(arrays)``, with a matching sha256 in the index."""
    def apply(d: Path) -> None:
        doc = _index(d)
        entry = doc["strategies"][1]
        with np.load(d / entry["file"], allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
        buffer = io.BytesIO()
        np.savez(buffer, **change(arrays))
        (d / entry["file"]).write_bytes(buffer.getvalue())
        entry["sha256"] = hashlib.sha256(buffer.getvalue()).hexdigest()
        _save(d, doc)
    return apply


def _pickled_npz(d: Path) -> None:
    doc = _index(d)
    entry = doc["strategies"][1]
    buffer = io.BytesIO()
    np.savez(buffer, **{"dmp.w": np.array([{"evil": 1}], dtype=object)})  # an object array is a pickle
    (d / entry["file"]).write_bytes(buffer.getvalue())
    entry["sha256"] = hashlib.sha256(buffer.getvalue()).hexdigest()
    _save(d, doc)


def _huge_header(d: Path) -> None:
    doc = _index(d)
    entry = doc["strategies"][1]
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as zf:  # a header that claims 10^12 floats in a few bytes
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                      "shape": (10**12,)})
        zf.writestr("dmp.w.npy", b"\x93NUMPY\x01\x00" + header.getvalue()[8:] + b"\x00" * 16)
    (d / entry["file"]).write_bytes(buffer.getvalue())
    entry["sha256"] = hashlib.sha256(buffer.getvalue()).hexdigest()
    _save(d, doc)


def _flip_a_byte(d: Path) -> None:
    entry = _index(d)["strategies"][1]
    blob = bytearray((d / entry["file"]).read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    (d / entry["file"]).write_bytes(bytes(blob))


CORRUPT = {
    "not_json": (lambda d: (d / INDEX).write_text('{"format": "petricell-strategies", '), "invalid JSON"),
    "wrong_format": (lambda d: _save(d, {**_index(d), "format": "something-else"}), "not a strategy export"),
    "newer_version": (lambda d: _save(d, {**_index(d), "version": 2}), "this petricell reads version 1"),
    "missing_key": (_edit("labels", KeyError), "missing key(s) labels"),
    "unknown_key": (_edit("pickle", "yes"), "unknown key(s) pickle"),
    "path_traversal": (_edit("file", "../a.sqlite"), "key 'file' must be '<id>.npz'"),
    "sha256_mismatch": (_flip_a_byte, "does not match its sha256"),
    "npz_missing": (lambda d: (d / f"{_index(d)['strategies'][1]['id']}.npz").unlink(), ".npz is missing"),
    "npz_truncated": (_rewrite_npz(lambda a: a), None),  # replaced below by a truncated one
    "pickled_array": (_pickled_npz, "not plain numbers or strings"),
    "huge_header": (_huge_header, "claims shape [1000000000000]"),
    "demo_missing": (_rewrite_npz(lambda a: {k: v for k, v in a.items() if k != "demo.times"}),
                     "lacks array(s) demo.times"),
    "stray_array": (_rewrite_npz(lambda a: {**a, "other": np.zeros(2)}), "unknown array(s) other"),
    "nan_in_dmp": (_rewrite_npz(lambda a: {**a, "dmp.goal": np.full(7, np.nan)}), "dmp.goal: has 7 NaN"),
    "bad_quaternions": (_rewrite_npz(lambda a: {**a, "demo.quaternions": a["demo.quaternions"] * 2}),
                        "not a unit quaternion"),
    "context_strings": (_edit("context", ["1.0", "2.0"]), "context: must be a list of numbers"),
    "context_nan": (lambda d: (d / INDEX).write_text((d / INDEX).read_text().replace(
        '"context": [', '"context": [NaN, ', 1)), "context: has 1 NaN"),
    "bad_label": (_edit("labels", ["x", ""]), "labels[1]"),
    "bad_cell": (_edit("cell", "a/b"), "cell: 'a/b' is not a plain name"),
    "negative_count": (_edit("successes", -3), "successes: must be a whole number"),
    "duplicate": (lambda d: _save(d, {**_index(d), "strategies": _index(d)["strategies"][:2]
                                      + _index(d)["strategies"][1:2]}), "appears twice"),
}


def _truncated(d: Path) -> None:
    doc = _index(d)
    entry = doc["strategies"][1]
    blob = (d / entry["file"]).read_bytes()[:200]
    (d / entry["file"]).write_bytes(blob)
    entry["sha256"] = hashlib.sha256(blob).hexdigest()
    _save(d, doc)


CORRUPT["npz_truncated"] = (_truncated, "not a readable .npz")


@pytest.mark.parametrize("case", sorted(CORRUPT))
def test_a_corrupt_export_is_refused_whole(case: str, store_a: tuple[Path, list[Strategy]], tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    _, made = store_a
    out = tmp_path / "exported"
    write_export(made, out)
    corrupt, message = CORRUPT[case]
    corrupt(out)
    target = tmp_path / "target.sqlite"
    with SqliteStore(target) as store:
        store.add(_strategy(9))
    assert main(["strategies", "import", str(target), str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("cell: error: strategies import: ") and "\n" not in err, err
    assert message in err and str(out) in err, err
    with SqliteStore(target) as store:
        assert len(store.list()) == 1  # nothing of the export was written


def test_a_corrupt_export_fails_the_same_in_a_real_process(store_a: tuple[Path, list[Strategy]],
                                                           tmp_path: Path) -> None:
    _, made = store_a
    out = tmp_path / "exported"
    write_export(made, out)
    _pickled_npz(out)
    _one_error_line(cell("import", str(tmp_path / "t.sqlite"), str(out), "--create"), "not plain numbers")
    assert not (tmp_path / "t.sqlite").exists()  # validated before the store was created
