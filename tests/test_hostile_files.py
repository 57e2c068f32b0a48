"""Hostile files: issue 12's findings 1, 2, 3, 4, 6, 7 and 8, and a crafted corpus run through the
real ``cell validate`` / ``cell net analyze`` / ``cell eval`` processes.

Every answer is exit 2 with one located line (``FILE:LINE:COL: message`` or ``FILE: message``),
no traceback, no content of a file that is not the expected kind, within seconds and under
1 GiB, and nothing written outside the model folder.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import resource
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import classifiers
from classifiers import ModelFormatError
from classifiers.dataset import create_dataset, load_dataset
from classifiers.errors import DatasetError
from classifiers.synthetic import error_position_wrenches
from classifiers.training import train
from controller.cellfile import CellError, load_cell
from fastcell import shipped_cell_text

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "models" / "pih_single_arm" / "threshold_orientation"
GiB = 1 << 30
#: CPU seconds a hostile file may take to be refused, a process start included (CPU time, not
#: wall time: the test machine may be loaded); a process still running after HANG_S is killed
PROMPT_S = 10.0
HANG_S = 180.0


# -- running the CLI as a process, measuring it ----------------------------------------------------


def cell(*argv: str, cwd: Path | None = None) -> tuple[int, str, str, float, int]:
    """Run ``cell ARGV`` as a process: (exit code, stdout, stderr, CPU seconds, peak RSS bytes)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    started = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "controller.cli.main", *argv], cwd=cwd or ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killer = threading.Timer(HANG_S, proc.kill)  # a hang fails the test, it does not block it
    killer.start()
    out_lines: list[str] = []
    err_lines: list[str] = []
    readers = [threading.Thread(target=lambda: out_lines.append(proc.stdout.read())),
               threading.Thread(target=lambda: err_lines.append(proc.stderr.read()))]
    for r in readers:
        r.start()
    _pid, status, usage = os.wait4(proc.pid, 0)
    killer.cancel()
    for r in readers:
        r.join()
    proc.returncode = os.waitstatus_to_exitcode(status)
    assert time.monotonic() - started < HANG_S, f"cell {' '.join(argv)}: killed after {HANG_S} s"
    return (proc.returncode, "".join(out_lines), "".join(err_lines), usage.ru_utime + usage.ru_stime,
            usage.ru_maxrss * 1024)


def assert_refused(
    result: tuple[int, str, str, float, int], file: Path, *, secret: str | None = None, files: int = 1
) -> str:
    """The common shape of every refusal (``files`` files in one process: a line each);
    returns the (first) line."""
    code, out, err, seconds, rss = result
    text = (out + err).strip()
    assert code == 2, (code, text[:2000])
    assert "Traceback" not in text, text[:2000]
    lines = text.splitlines()
    assert len(lines) == files, lines[:10]
    if files == 1:
        assert str(file) in lines[0] or file.name in lines[0], lines[0]
    if secret is not None:
        assert secret not in text, text[:2000]
    assert seconds < PROMPT_S * files, seconds
    assert rss < GiB, rss
    return lines[0]


def write(path: Path, text: str | bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def minimal_cell(tmp_path: Path, extra: str = "", main: str = "net.yaml") -> Path:
    """The shipped single-arm cell, copied beside a copy of its nets so that paths stay inside."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    text = shipped_cell_text().replace("nets/pih_insert.yaml", main)
    text = text.replace("roots: [../models]", f"roots: [{ROOT / 'models'}]")
    text = text.replace("../models/", f"{ROOT / 'models'}/")
    for name in ("pih_insert.yaml", "pih_recovery.yaml"):
        (tmp_path / name).write_text((ROOT / "cells" / "nets" / name).read_text())
    if main == "net.yaml":
        (tmp_path / "net.yaml").write_text((ROOT / "cells" / "nets" / "pih_insert.yaml").read_text())
    return write(tmp_path / "cell.yaml", text + extra)


def one_line_in_process(path: Path, expect: int = 2) -> str:
    """``cell validate PATH`` in this process (cheaper than a process): its one line."""
    import contextlib

    from controller.cli.main import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        code = main(["validate", str(path)])
    lines = out.getvalue().strip().splitlines()
    assert code == expect and len(lines) == 1, (code, lines[:10])
    return lines[0]


def bomb(levels: int, width: int = 10, prefix: str = "b") -> str:
    """YAML anchors whose expansion is ``width ** levels`` scalars ("billion laughs")."""
    lines = [f"{prefix}0: &{prefix}0 [" + ", ".join(["x"] * width) + "]"]
    for i in range(1, levels):
        lines.append(f"{prefix}{i}: &{prefix}{i} [" + ", ".join([f"*{prefix}{i - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


NET = "net: n\nplaces:\n  p: {tokens: 1}\n  q: {}\ntransitions:\n  t: {in: [p], out: [q]}\n"


# -- finding 1: no file content disclosed -----------------------------------------------------------


def test_finding1_a_subnet_path_to_a_system_file_is_refused_without_quoting_it(tmp_path: Path) -> None:
    net = write(tmp_path / "net.yaml", NET + "subnets:\n  s: {file: ../../../../../../../../etc/passwd}\n")
    line = assert_refused(cell("validate", str(net)), net, secret="root:")
    assert line.startswith(f"{net}:8:") and "outside" in line
    line = assert_refused(cell("net", "analyze", str(net)), net, secret="root:")
    assert "outside" in line


def test_finding1_a_file_that_is_not_a_net_is_named_not_quoted(tmp_path: Path) -> None:
    # a readable "YAML-ish" file inside the tree (what /etc/passwd parses as: one string)
    secret = "root:x:0:0:root:/root:/bin/bash"
    write(tmp_path / "sub.yaml", f"{secret}\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n")
    net = write(tmp_path / "net.yaml", NET + "subnets:\n  s: {file: sub.yaml}\n")
    line = assert_refused(cell("validate", str(net)), tmp_path / "sub.yaml", secret="root:x")
    assert "not a petricell net (top level is a string" in line
    # a mapping of something else: its keys are not quoted either
    write(tmp_path / "sub.yaml", "password: hunter2\napi_key: s3cr3t\n")
    line = assert_refused(cell("validate", str(net)), tmp_path / "sub.yaml", secret="hunter2")
    assert "api_key" not in line and "not a petricell net" in line


def test_finding1_a_cell_path_that_leaves_the_cell_tree_is_refused(tmp_path: Path) -> None:
    path = minimal_cell(tmp_path / "c", main="../../../../../../etc/hostname.yaml")
    with pytest.raises(CellError) as e:
        load_cell(path)
    assert e.value.problems[0].startswith(f"{path}:") and "nets.main: the path leaves the cell's directories" in str(e.value)
    # the same directory named in paths.roots is allowed (then the file is simply missing)
    text = path.read_text().replace("  roots: [", f"  roots: [{tmp_path}, ")
    path.write_text(text.replace("../../../../../../etc/hostname.yaml", "../elsewhere/net.yaml"))
    assert load_cell(path).spec.nets.main == "../elsewhere/net.yaml"


def test_finding1_a_cells_subnets_may_lie_in_its_roots_and_nowhere_else(tmp_path: Path) -> None:
    from controller.validate import check_cell

    common = tmp_path / "common"
    write(common / "recovery.yaml", (ROOT / "cells" / "nets" / "pih_recovery.yaml").read_text())
    path = minimal_cell(tmp_path / "c")
    net = tmp_path / "c" / "net.yaml"
    net.write_text(net.read_text().replace("file: pih_recovery.yaml", "file: ../common/recovery.yaml"))
    assert "../common/recovery.yaml" in net.read_text()
    # the net's subnet leaves the cell's tree: refused, located in the net file
    problems = check_cell(path)
    outside = [p for p in problems if "outside" in p]
    assert outside and outside[0].startswith(f"{net}:55:"), problems
    # the cell names that directory in paths.roots: the net loads and validates with it
    path.write_text(path.read_text().replace("  roots: [", f"  roots: [{common}, "))
    assert check_cell(path) == []


# -- finding 2: a cell file's YAML error is reported as such -------------------------------------------


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        ("cell: again\n", "duplicate key 'cell'"),
        ("extra: !!python/object/apply:os.system [echo pwned]\n", "tag tag:yaml.org,2002:python/object/apply:os.system is not allowed"),
        ("merged: {<<: [1, 2]}\n", "a merge key (<<) takes a mapping"),
    ],
)
def test_finding2_a_cell_files_yaml_error_is_reported(tmp_path: Path, edit: str, words: str) -> None:
    path = minimal_cell(tmp_path, extra=edit)
    line = assert_refused(cell("validate", str(path)), path) if "python" in edit else one_line_in_process(path)
    assert words in line, line
    assert line.startswith(f"{path}:{len(path.read_text().splitlines())}:"), line
    assert "unknown key" not in line


# -- finding 3: alias bombs, recursive aliases, deep nesting --------------------------------------------


def test_finding3_alias_bombs_and_deep_nesting_are_refused_promptly(tmp_path: Path) -> None:
    cases = {
        # 10**9 once expanded, and one just under the old 1,000,000-node limit (which hung)
        "bomb_cell.yaml": "cell: c\n" + bomb(9),
        "small_bomb_cell.yaml": "cell: c\n" + bomb(6, width=9),
        "recursive_cell.yaml": "cell: c\nx: &a [*a]\n",
        "deep_cell.yaml": "cell: c\nx: " + "[" * 5000 + "]" * 5000 + "\n",
        "deep_map_cell.yaml": "cell: c\nx: " + "{a: " * 3000 + "1" + "}" * 3000 + "\n",
        "token_bomb_net.yaml": "net: n\n" + bomb(7, prefix="t") + "places:\n  p: {tokens: [{d: *t6}, {d: *t6}]}\n",
    }
    paths = [write(tmp_path / name, text) for name, text in cases.items()]
    result = cell("validate", *map(str, paths))
    assert_refused(result, paths[0], files=len(paths))
    for path, line in zip(paths, (result[1] + result[2]).strip().splitlines(), strict=True):
        assert line.startswith(f"{path}:"), line
        where = line.split(": ", 1)[0].split(":")
        assert len(where) == 3 and where[1].isdigit() and where[2].isdigit(), line
        assert (int(where[1]), int(where[2])) != (1, 1) or "recursive" in line, line
        assert any(w in line for w in ("aliases expand", "recursive alias", "nested deeper")), line


# -- finding 4: token counts ----------------------------------------------------------------------------


def test_finding4_a_huge_token_count_is_refused_at_load(tmp_path: Path) -> None:
    net = write(tmp_path / "net.yaml", "net: n\nplaces:\n  p: {tokens: 1000000000000}\n")
    for argv in (("validate", str(net)), ("net", "analyze", str(net))):
        line = assert_refused(cell(*argv), net)
        assert f"{net}:3:15: place 'p': 1,000,000,000,000 tokens is more than the net may hold" in line
    # the limit is for the whole net, subnets included
    write(tmp_path / "sub.yaml", "net: s\nplaces:\n  a: {tokens: 60000}\n")
    net.write_text("net: n\nplaces:\n  p: {tokens: 60000}\nsubnets:\n  s: {file: sub.yaml}\n")
    line = assert_refused(cell("validate", str(net)), tmp_path / "sub.yaml")
    assert "at most 100,000 initial tokens" in line


# -- findings 6 and 7: tampered models --------------------------------------------------------------


def copy_model(src: Path, dst: Path) -> Path:
    dst.mkdir(parents=True)
    for f in src.iterdir():
        if f.is_file():
            (dst / f.name).write_bytes(f.read_bytes())
    return dst


def rewrite_weights(model: Path, arrays: dict[str, np.ndarray] | bytes) -> None:
    """New weights with model.json's sha256 (and declared shapes) made to agree: only the
    loader's own checks stand between them and a guard."""
    if isinstance(arrays, bytes):
        blob = arrays
    else:
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        blob = buffer.getvalue()
    (model / "weights.npz").write_bytes(blob)
    meta = json.loads((model / "model.json").read_text())
    meta["weights"]["sha256"] = hashlib.sha256(blob).hexdigest()
    if not isinstance(arrays, bytes):
        meta["weights"]["arrays"] = {k: {"shape": list(a.shape), "dtype": a.dtype.str} for k, a in arrays.items()}
    (model / "model.json").write_text(json.dumps(meta))


def test_finding6_nan_and_inf_weights_are_refused(tmp_path: Path) -> None:
    for bad in (np.nan, np.inf, -np.inf):
        model = copy_model(MODEL, tmp_path / f"m{bad}")
        arrays = dict(np.load(MODEL / "weights.npz"))
        arrays["sigma"] = arrays["sigma"].copy()
        arrays["sigma"][0, 0] = bad
        rewrite_weights(model, arrays)
        with pytest.raises(ModelFormatError, match=r"weights\.npz: array 'sigma' has 1 NaN or infinite value"):
            classifiers.load(model)
    model = copy_model(MODEL, tmp_path / "scaling")
    meta = json.loads((model / "model.json").read_text())
    meta["params"]["k"] = float("nan")
    (model / "model.json").write_text(json.dumps(meta))  # json.dumps writes NaN
    with pytest.raises(ModelFormatError, match="NaN or Infinity"):
        classifiers.load(model)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A threshold model trained by cell train's code, with its stored validation rows."""
    root = tmp_path_factory.mktemp("trained")
    X, y, features = error_position_wrenches(12, labels=list(range(8)), seed=5)
    create_dataset(root / "ds", features=features, labels=list(range(8)), seeds=[5]).append(X, y)
    train("threshold", load_dataset(root / "ds"), root / "model")
    return root / "model"


def test_finding6_a_model_constant_on_its_own_validation_rows_is_refused(trained: Path, tmp_path: Path) -> None:
    assert (trained / "validation.npz").is_file()
    classifiers.load(trained)  # as trained: fine
    model = copy_model(trained, tmp_path / "flat")
    arrays = dict(np.load(trained / "weights.npz"))
    arrays["mu"] = np.zeros_like(arrays["mu"])  # every class alike: one answer for everything
    arrays["sigma"] = np.ones_like(arrays["sigma"])
    rewrite_weights(model, arrays)
    with pytest.raises(ModelFormatError, match=r"answers .* for all \d+ of its own validation rows"):
        classifiers.load(model)
    # the guard never gets it: cell eval refuses it too
    line = assert_refused(cell("eval", str(model), "--data", str(trained.parent / "ds")), model)
    assert "constant classifier" in line


def npy_claiming(shape: tuple[int, ...]) -> bytes:
    """A .npz whose one member's header claims ``shape`` float64 but holds 8 bytes."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": shape})
    member = b"\x93NUMPY\x01\x00" + header.getvalue()[8:] + b"\x00" * 8
    out = io.BytesIO()
    import zipfile

    with zipfile.ZipFile(out, "w") as zf:
        zf.writestr("sigma.npy", member)
    return out.getvalue()


def test_finding7_model_loaders_are_bounded(tmp_path: Path) -> None:
    # a header claiming 10**12 floats: refused before allocation, not a MemoryError
    model = copy_model(MODEL, tmp_path / "claims")
    rewrite_weights(model, npy_claiming((10**12,)))
    with pytest.raises(ModelFormatError, match=r"claims shape \[1000000000000\]"):
        classifiers.load(model)
    # a weights file above the limit is not read (sparse: no disk used)
    model = copy_model(MODEL, tmp_path / "huge")
    with open(model / "weights.npz", "r+b") as f:
        f.truncate(2 * GiB)
    started = time.monotonic()
    with pytest.raises(ModelFormatError, match="above the limit of"):
        classifiers.load(model)
    assert time.monotonic() - started < 5
    # model.json as /dev/zero (a symbolic link) or a FIFO: refused without reading
    for kind in ("devzero", "fifo"):
        model = copy_model(MODEL, tmp_path / kind)
        (model / "model.json").unlink()
        if kind == "devzero":
            (model / "model.json").symlink_to("/dev/zero")
        else:
            os.mkfifo(model / "model.json")
        with pytest.raises(ModelFormatError, match="not a regular file"):
            classifiers.load(model)
    # deeply nested JSON: a located error, not RecursionError
    model = copy_model(MODEL, tmp_path / "deep")
    (model / "model.json").write_text('{"format": ' + "[" * 100000 + "]" * 100000 + "}")
    with pytest.raises(ModelFormatError, match=r"model\.json:1:\d+: model\.json is nested deeper than 64"):
        classifiers.load(model)
    # an oversized model.json
    model = copy_model(MODEL, tmp_path / "bigjson")
    (model / "model.json").write_text(" " * (5 << 20) + "{}")
    with pytest.raises(ModelFormatError, match="above the limit"):
        classifiers.load(model)


# -- finding 8: dataset names are names -------------------------------------------------------------


def test_finding8_a_dataset_name_is_never_a_path(trained: Path, tmp_path: Path) -> None:
    ds = tmp_path / "ds"
    ds.mkdir()
    for f in (trained.parent / "ds").iterdir():
        (ds / f.name).write_bytes(f.read_bytes())
    manifest = json.loads((ds / "manifest.json").read_text())
    manifest["name"] = "x/../../../escaped"
    (ds / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(DatasetError, match="key 'name' must be a plain name"):
        load_dataset(ds)
    model = copy_model(trained, tmp_path / "models" / "m")
    before = {p for p in tmp_path.rglob("*")}
    assert_refused(cell("eval", str(model), "--data", str(ds)), ds / "manifest.json")
    assert {p for p in tmp_path.rglob("*")} == before  # nothing written anywhere
    with pytest.raises(DatasetError, match="not a plain name"):
        create_dataset(tmp_path / "new", features=["wrist.fx"], labels=[0, 1], name="../up")


# -- the crafted corpus ------------------------------------------------------------------------------


def corpus(tmp_path: Path) -> list[tuple[str, Path, tuple[str, ...], str | None]]:
    """(name, the file the error must name, argv, a secret the output must not contain)."""
    cases: list[tuple[str, Path, tuple[str, ...], str | None]] = []
    d = tmp_path / "corpus"
    d.mkdir()

    def add(name: str, text: str | bytes, argv0: tuple[str, ...] = ("validate",), secret: str | None = None) -> None:
        path = write(d / name, text)
        cases.append((name, path, (*argv0, str(path)), secret))

    add("bomb.yaml", "net: n\n" + bomb(9))
    add("bomb_analyze.yaml", "net: n\n" + bomb(8), ("net", "analyze"))
    add("recursive.yaml", "net: n\nplaces: &p {a: *p}\n")
    add("deep.yaml", "net: n\nplaces: " + "[" * 20000 + "]" * 20000 + "\n")
    add("deep_analyze.yaml", "net: n\nplaces: " + "{a: " * 4000 + "b" + "}" * 4000 + "\n", ("net", "analyze"))
    add("traversal.yaml", NET + "subnets:\n  s: {file: ../../../../../../../../../etc/shadow}\n")
    add("system.yaml", NET + "subnets:\n  s: {file: /etc/passwd}\n", ("net", "analyze"), "root:")
    add("devzero.yaml", NET + "subnets:\n  s: {file: /dev/zero}\n")
    add("tokens.yaml", "net: n\nplaces:\n  p: {tokens: 99999999999999999999}\n")
    add("tokens_list.yaml", "net: n\nplaces:\n  p: {tokens: [" + ", ".join(["{}"] * 100001) + "]}\n")
    add("oversized.yaml", "net: n\n" + "#" * (5 << 20) + "\n")
    add("binary.yaml", b"\x00\xff" * 1000)
    add("notnet.yaml", "hunter2-secret\n", ("net", "analyze"), "hunter2")
    add("python.yaml", "net: !!python/object/apply:os.system [touch /tmp/pwned]\nplaces: {}\n")
    add("bomb.pnml", '<?xml version="1.0"?><!DOCTYPE x [<!ENTITY a "aaaaaaaaaa">]><pnml>&a;</pnml>')
    add("deep.pnml", "<pnml>" + "<page>" * 5000 + "</page>" * 5000 + "</pnml>")
    add("tokens.pnml", '<pnml><net id="n" type="http://www.pnml.org/version-2009/grammar/ptnet"><page id="g">'
        '<place id="p"><initialMarking><text>1000000000000</text></initialMarking></place></page></net></pnml>')
    import gzip

    add("bomb.pnml.gz", gzip.compress(b"<pnml>" + b" " * (80 << 20) + b"</pnml>"), ("net", "analyze"))
    # a cell file that leaves its tree for its net
    cellfile = minimal_cell(d / "cell", main="../../../../../../../../etc/passwd.yaml")
    cases.append(("cell_traversal", cellfile, ("validate", str(cellfile)), "root:"))
    return cases


def test_crafted_corpus_through_the_cli(tmp_path: Path) -> None:
    cases = corpus(tmp_path)
    # every validate case in one process (a line each, each naming its file), analyze one by one
    validate = [c for c in cases if c[2][0] == "validate"]
    result = cell("validate", *(c[2][1] for c in validate))
    out, err = result[1], result[2]
    assert_refused(result, validate[0][1], files=len(validate))
    lines = (out + err).strip().splitlines()
    for (name, file, _argv, secret), line in zip(validate, lines, strict=True):
        assert line.startswith(str(file)) or line.startswith(str(file.parent)), (name, line)
        assert secret is None or secret not in line, (name, line)
    for name, file, argv, secret in cases:
        if argv[0] == "validate":
            continue
        try:
            assert_refused(cell(*argv), file, secret=secret)
        except AssertionError as exc:
            raise AssertionError(f"{name}: {exc}") from None
    assert not Path("/tmp/pwned").exists()


def test_crafted_models_through_cell_eval(trained: Path, tmp_path: Path) -> None:
    ds = trained.parent / "ds"
    cases = {}
    m = copy_model(trained, tmp_path / "m" / "nan")
    arrays = dict(np.load(trained / "weights.npz"))
    arrays["mu"] = arrays["mu"].copy()
    arrays["mu"][0, 0] = np.nan
    rewrite_weights(m, arrays)
    cases["nan"] = m
    m = copy_model(trained, tmp_path / "m" / "claims")
    rewrite_weights(m, npy_claiming((10**6, 10**6)))
    cases["claims"] = m
    m = copy_model(trained, tmp_path / "m" / "deep")
    (m / "model.json").write_text("[" * 50000 + "]" * 50000)
    cases["deep"] = m
    m = copy_model(trained, tmp_path / "m" / "zero")
    (m / "model.json").unlink()
    (m / "model.json").symlink_to("/dev/zero")
    cases["zero"] = m
    for name, model in cases.items():
        before = sorted(p.name for p in model.iterdir())
        try:
            assert_refused(cell("eval", str(model), "--data", str(ds)), model)
        except AssertionError as exc:
            raise AssertionError(f"{name}: {exc}") from None
        assert sorted(p.name for p in model.iterdir()) == before  # no report written


def test_limits_are_configurable(tmp_path: Path) -> None:
    net = write(tmp_path / "net.yaml", NET)
    assert one_line_in_process(net, expect=0) == f"{net}: ok"
    os.environ["PETRICELL_LIMIT_YAML_BYTES"] = "20"
    try:
        line = assert_refused(cell("validate", str(net)), net)
    finally:
        del os.environ["PETRICELL_LIMIT_YAML_BYTES"]
    assert "above the limit of 20" in line


def test_an_explicit_fifo_on_the_command_line_is_read_within_the_limit(tmp_path: Path) -> None:
    fifo = tmp_path / "net.yaml"
    os.mkfifo(fifo)
    stop = threading.Event()

    def feed() -> None:  # more than the limit, for as long as the reader reads
        try:
            with open(fifo, "wb") as f:
                while not stop.is_set():
                    f.write(b"# " * 65536)
        except (BrokenPipeError, OSError):
            pass

    os.environ["PETRICELL_LIMIT_YAML_BYTES"] = str(1 << 20)
    writer = threading.Thread(target=feed, daemon=True)
    writer.start()
    try:
        result = cell("net", "analyze", str(fifo))
    finally:
        stop.set()
        del os.environ["PETRICELL_LIMIT_YAML_BYTES"]
    code, out, err, seconds, _rss = result
    assert code == 2 and "Traceback" not in err and seconds < PROMPT_S, (code, out, err)
    assert f"{fifo}:1:1: the file is larger than the limit" in err, err  # read, as the net it was given as


def test_a_net_piped_through_a_fifo_is_analysed(tmp_path: Path) -> None:
    fifo = tmp_path / "net.yaml"
    os.mkfifo(fifo)

    def feed() -> None:
        with open(fifo, "wb") as f:
            f.write(NET.encode())

    writer = threading.Thread(target=feed, daemon=True)
    writer.start()
    code, out, err, _seconds, _rss = cell("net", "analyze", str(fifo))
    writer.join(timeout=5)
    assert code == 0 and "states: 2" in out, (code, out, err)


def test_resource_module_is_real() -> None:
    # the peak RSS figure above comes from the kernel (wait4); a process that allocates shows it
    code, _out, _err, _s, rss = 0, "", "", 0.0, 0
    proc = subprocess.Popen([sys.executable, "-c", "b = bytearray(200 << 20); b[::4096] = b'x' * len(b[::4096])"])
    _pid, status, usage = os.wait4(proc.pid, 0)
    code, rss = os.waitstatus_to_exitcode(status), usage.ru_maxrss * 1024
    assert code == 0 and rss > 150 << 20
    assert resource.getpagesize() > 0
