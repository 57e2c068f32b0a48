"""The dataset format: create, append, load, validation errors, and a writer killed mid-append."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from classifiers import DatasetError, wrench_features
from classifiers.dataset import DatasetWriter, create_dataset, load_dataset

ROOT = Path(__file__).resolve().parent.parent
FEATURES = wrench_features("wrist", "fixture")


def make(tmp_path: Path, n: int = 6, labels=tuple(range(8)), **kw) -> Path:
    path = tmp_path / "ds"
    writer = create_dataset(
        path, features=FEATURES, labels=list(labels), protocol={"name": "error_positions", "offset_mm": 4},
        seeds=[1], sim_version="sim-0.1", **kw,
    )
    if n:
        rng = np.random.default_rng(0)
        extra = {"seed": np.full(n, 1)} if kw.get("extra_columns") else {}
        writer.append(rng.normal(size=(n, 12)), [labels[i % len(labels)] for i in range(n)], **extra)
    return path


def test_create_append_load(tmp_path: Path) -> None:
    path = make(tmp_path, n=0, extra_columns={"seed": "int64"})
    writer = DatasetWriter.open(path)
    ds = writer.append(np.ones((3, 12)), [0, 1, 1], seed=[5, 5, 6], seeds=[5, 6])
    ds = writer.append(np.zeros((2, 12)), [7, 0], sample_id=[100, 101], seed=[6, 6])
    assert len(ds) == 5 and ds.X.shape == (5, 12)
    assert ds.sample_id.tolist() == [0, 1, 2, 100, 101]
    assert ds.y.tolist() == [0, 1, 1, 7, 0]
    assert ds.extra["seed"].tolist() == [5, 5, 6, 6, 6]
    m = ds.manifest
    assert m["counts"]["0"] == 2 and m["counts"]["1"] == 2 and m["counts"]["7"] == 1 and m["counts"]["3"] == 0
    assert m["seeds"] == [1, 5, 6] and m["sim_version"] == "sim-0.1"
    assert m["features"][0] == {"name": "wrist.fx", "sensor": "wrist", "channel": "fx", "unit": "N"}
    assert m["features"][-1] == {"name": "fixture.mz", "sensor": "fixture", "channel": "mz", "unit": "Nm"}
    assert ds.features == FEATURES
    files = sorted(p.name for p in path.iterdir())
    assert files == [".lock", "manifest.json", m["data"]["file"]]  # old arrays removed
    assert load_dataset(path / "manifest.json").sample_id.tolist() == ds.sample_id.tolist()


def test_string_labels(tmp_path: Path) -> None:
    path = make(tmp_path, labels=("+x", "-x", "insert"))
    ds = load_dataset(path)
    assert ds.y.dtype.kind == "U" and set(ds.y) == {"+x", "-x", "insert"}


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"X": np.ones((2, 11)), "y": [0, 1]}, r"X has shape \(2, 11\)"),
        ({"X": np.ones((2, 12)), "y": [0]}, r"y has shape \(1,\)"),
        ({"X": np.full((2, 12), np.nan), "y": [0, 1]}, "NaN or infinity in row 0"),
        ({"X": np.ones((1, 12)), "y": [9]}, r"labels \['9'\] not in"),
        ({"X": np.ones((1, 12)), "y": ["0"]}, r"labels \['0'\] not in"),
        ({"X": np.ones((1, 12)), "y": [0], "sample_id": [3]}, "sample_id 3 is already stored"),
        ({"X": np.ones((2, 12)), "y": [0, 0], "sample_id": [50, 50]}, "repeats ids"),
    ],
)
def test_bad_appends_write_nothing(tmp_path: Path, kwargs, message: str) -> None:
    path = make(tmp_path)
    before = (path / "manifest.json").read_bytes()
    with pytest.raises(DatasetError, match=message):
        DatasetWriter(path).append(**kwargs)
    assert (path / "manifest.json").read_bytes() == before
    assert len(load_dataset(path)) == 6


def test_create_refuses_existing_dataset(tmp_path: Path) -> None:
    path = make(tmp_path)
    with pytest.raises(DatasetError, match="already exists"):
        create_dataset(path, features=FEATURES, labels=[0, 1])


def _rewrite(path: Path, arrays: dict, manifest_change=None, declare: bool = True) -> None:
    """Replace the arrays (keeping the manifest's hash and declarations consistent)."""
    m = json.loads((path / "manifest.json").read_text())
    np.savez(path / m["data"]["file"], **arrays)
    m["data"]["sha256"] = hashlib.sha256((path / m["data"]["file"]).read_bytes()).hexdigest()
    if declare:
        m["data"]["arrays"] = {k: {"shape": list(a.shape), "dtype": a.dtype.str} for k, a in arrays.items()}
    if manifest_change:
        manifest_change(m)
    (path / "manifest.json").write_text(json.dumps(m))


def _arrays(path: Path) -> dict:
    ds = load_dataset(path)
    return {"X": ds.X.copy(), "y": ds.y.copy(), "sample_id": ds.sample_id.copy()}


def test_missing_array(tmp_path: Path) -> None:
    path = make(tmp_path)
    a = _arrays(path)
    del a["y"]
    _rewrite(path, a, declare=False)
    with pytest.raises(DatasetError, match=r"samples-\d+\.npz: missing array 'y'"):
        load_dataset(path)


def test_mismatched_lengths(tmp_path: Path) -> None:
    path = make(tmp_path)
    a = _arrays(path)
    a["y"] = a["y"][:-1]
    _rewrite(path, a)
    with pytest.raises(DatasetError, match=r"array 'y' has shape \(5,\), expected \(6,\)"):
        load_dataset(path)


def test_nan_in_X(tmp_path: Path) -> None:
    path = make(tmp_path)
    a = _arrays(path)
    a["X"][4, 2] = np.nan
    _rewrite(path, a)
    with pytest.raises(DatasetError, match="NaN or infinity in row 4"):
        load_dataset(path)


def test_manifest_counts_disagree(tmp_path: Path) -> None:
    path = make(tmp_path)
    _rewrite(path, _arrays(path), lambda m: m["counts"].update({"0": 2, "1": 0}))
    with pytest.raises(DatasetError, match=r"key 'counts.0' is 2, the arrays hold 1"):
        load_dataset(path)


def test_manifest_n_samples_disagree(tmp_path: Path) -> None:
    path = make(tmp_path)
    _rewrite(path, _arrays(path), lambda m: m.update(n_samples=7))
    with pytest.raises(DatasetError, match="add up to 6, but 'n_samples' is 7"):
        load_dataset(path)


def test_feature_count_disagrees(tmp_path: Path) -> None:
    path = make(tmp_path)
    _rewrite(path, _arrays(path), lambda m: m.update(features=m["features"][:6]))
    with pytest.raises(DatasetError, match=r"array 'X' has shape \(6, 12\), expected \(n, 6\)"):
        load_dataset(path)


def test_duplicate_sample_ids(tmp_path: Path) -> None:
    path = make(tmp_path)
    a = _arrays(path)
    a["sample_id"][1] = a["sample_id"][0]
    _rewrite(path, a)
    with pytest.raises(DatasetError, match="'sample_id' has duplicates"):
        load_dataset(path)


def test_corrupted_arrays_fail_the_hash(tmp_path: Path) -> None:
    path = make(tmp_path)
    data = path / json.loads((path / "manifest.json").read_text())["data"]["file"]
    blob = bytearray(data.read_bytes())
    blob[100] ^= 0xFF
    data.write_bytes(bytes(blob))
    with pytest.raises(DatasetError, match=r"sha256 does not match .*'data\.sha256'"):
        load_dataset(path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda m: m.pop("features"), "missing key 'features'"),
        (lambda m: m.update(format_version=2), "key 'format_version' is 2"),
        (lambda m: m["features"][0].update(sensor="elbow"), r"key 'features\[0\]' sensor/channel"),
        (lambda m: m.update(seeds=["a"]), "key 'seeds' must list integers"),
        (lambda m: m["data"].update(file="../../etc/passwd"), "key 'data.file' must be a file name"),
        (lambda m: m.update(labels=[0, 0]), "key 'labels' must list distinct labels"),
    ],
)
def test_bad_manifest_keys(tmp_path: Path, change, message: str) -> None:
    path = make(tmp_path)
    m = json.loads((path / "manifest.json").read_text())
    change(m)
    (path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match=message):
        load_dataset(path)


def test_truncated_manifest_and_missing_paths(tmp_path: Path) -> None:
    path = make(tmp_path)
    text = (path / "manifest.json").read_text()
    (path / "manifest.json").write_text(text[:40])
    with pytest.raises(DatasetError, match=r"manifest\.json:\d+:\d+: invalid JSON"):
        load_dataset(path)
    with pytest.raises(DatasetError, match="no such dataset"):
        load_dataset(tmp_path / "nope")
    (tmp_path / "file.npz").write_bytes(b"")
    with pytest.raises(DatasetError, match="not a dataset directory"):
        load_dataset(tmp_path / "file.npz")


WRITER = """
import sys
import numpy as np
from classifiers.dataset import DatasetWriter
w = DatasetWriter(sys.argv[1])
rng = np.random.default_rng(0)
have = w.sample_ids()
for i in range(int(sys.argv[2])):
    if i in have:
        continue
    w.append(rng.normal(size=(1, 12)), [i % 8], sample_id=[i])
    print(i, flush=True)
"""


def test_killed_writer_leaves_a_consistent_resumable_dataset(tmp_path: Path) -> None:
    path = make(tmp_path, n=0)
    script = tmp_path / "writer.py"
    script.write_text(textwrap.dedent(WRITER))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, str(script), str(path), "100000"], stdout=subprocess.PIPE, env=env, text=True)
    try:
        # Let it commit a few dozen appends, then kill it without warning, mid-write or not.
        for _ in range(30):
            assert proc.stdout is not None and proc.stdout.readline()
        proc.send_signal(signal.SIGKILL)  # it is inside a later append by now, or between two
    finally:
        proc.kill()
        proc.wait(timeout=30)
        if proc.stdout is not None:
            proc.stdout.close()
    ds = load_dataset(path)  # consistent: loads without error
    n = len(ds)
    assert n >= 30
    assert ds.sample_id.tolist() == list(range(n))  # nothing lost in between, nothing doubled
    # Resume: the writer skips the ids already there and fills up to 60, exactly once each.
    done = subprocess.run([sys.executable, str(script), str(path), str(n + 20)], capture_output=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    ds = load_dataset(path)
    assert sorted(ds.sample_id.tolist()) == list(range(n + 20))
    assert sum(ds.manifest["counts"].values()) == n + 20
    stray = [p.name for p in path.iterdir() if p.name not in (".lock", "manifest.json", ds.manifest["data"]["file"])]
    assert stray == []


def test_a_load_raced_by_an_append_reads_the_new_arrays(tmp_path: Path, monkeypatch) -> None:
    """An append landing between a reader's manifest and its arrays removes the arrays that
    manifest named; the reader takes no lock, so it reads the new manifest again (the clean-clone
    CI saw a campaign's progress poll fail here)."""
    from classifiers import dataset

    path = make(tmp_path)
    read_blob = dataset.safeload.read_blob
    raced = []

    def append_first(*args, **kwargs):
        if not raced:
            raced.append(True)
            DatasetWriter(path).append(np.ones((1, 12)), [3])  # the named file is gone after this
        return read_blob(*args, **kwargs)

    monkeypatch.setattr(dataset.safeload, "read_blob", append_first)
    assert len(load_dataset(path)) == 7 and raced
    monkeypatch.setattr(dataset.safeload, "read_blob", read_blob)
    os.remove(path / load_dataset(path).manifest["data"]["file"])
    with pytest.raises(DatasetError, match=r"samples-\d+\.npz: missing \(named by .*manifest\.json key 'data\.file'\)"):
        load_dataset(path)
