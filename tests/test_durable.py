"""petri.durable: a file is its old self or its whole new self, with a unique temporary name."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest

from petri.durable import (
    TEMP_PREFIX,
    atomic_open,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    fsync_dir,
)


def test_writes_replace_the_file_whole_and_leave_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "out.json"
    atomic_write_json(target, {"a": 1})
    assert json.loads(target.read_text()) == {"a": 1} and target.read_text().endswith("\n")
    atomic_write_text(target, "two")
    assert target.read_text() == "two"
    atomic_write_bytes(target, b"\x00\x01")
    assert target.read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]
    fsync_dir(tmp_path)


def test_a_failed_write_keeps_the_old_file_and_removes_its_temporary(tmp_path: Path) -> None:
    target = tmp_path / "model.json"
    atomic_write_text(target, "old")
    with pytest.raises(ValueError, match="not JSON"), atomic_open(target, "w") as fh:
        fh.write("half of the new")
        raise ValueError("not JSON")
    with pytest.raises(ValueError):  # NaN is not JSON: refused before anything is written
        atomic_write_json(target, {"x": float("nan")})
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.json"]


def test_a_directory_that_cannot_be_written_raises_oserror(tmp_path: Path) -> None:
    with pytest.raises(OSError):
        atomic_write_text(tmp_path / "no" / "such" / "dir.txt", "x")


def test_concurrent_writers_never_share_a_temporary_file(tmp_path: Path) -> None:
    # the old writers used one fixed name (<file>.tmp): two at once wrote into each other
    target = tmp_path / "summary.json"
    texts = [f"{i}:" + str(i) * 20_000 for i in range(8)]
    errors: list[BaseException] = []

    def write(text: str) -> None:
        try:
            for _ in range(20):
                atomic_write_text(target, text)
        except BaseException as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=write, args=(t,)) for t in texts]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert target.read_text() in texts  # one writer's whole text, never a mix
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_a_kill_mid_write_leaves_the_old_file(tmp_path: Path) -> None:
    # The writer is killed while its temporary file is open and half written: the target keeps
    # its old content; what is left is a temporary file, named so that readers can skip it.
    target = tmp_path / "model.json"
    atomic_write_text(target, '{"old": true}\n')
    script = textwrap.dedent(f"""
        import os, sys
        from petri.durable import atomic_open
        with atomic_open({str(target)!r}, "w") as fh:
            fh.write('{{"new": ')
            fh.flush()
            print("half", flush=True)
            sys.stdin.readline()  # killed here
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True, cwd=Path(__file__).resolve().parents[1])
    assert proc.stdout is not None and proc.stdout.readline().strip() == "half"
    proc.kill()
    proc.wait(timeout=10)
    assert json.loads(target.read_text()) == {"old": True}
    left = [p.name for p in tmp_path.iterdir() if p.name != "model.json"]
    assert len(left) == 1 and left[0].startswith(TEMP_PREFIX + "model.json."), left


def test_petri_durable_imports_nothing_of_ours() -> None:
    text = (Path(__file__).resolve().parents[1] / "petri" / "durable.py").read_text()
    imports = [ln for ln in text.splitlines() if ln.startswith(("import ", "from "))]
    assert all(ln.split()[1].split(".")[0] in {"__future__", "contextlib", "json", "os", "tempfile",
                                               "collections", "pathlib", "typing"} for ln in imports), imports
