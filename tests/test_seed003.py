"""Seed 003's Table IV (experiments.seed003) on a tiny real primitive campaign (tests/conftest.py
``primitive_campaign``: demonstrator 0's two sequences train and test, demonstrator 1 is unseen)
with tiny trainings: every public key in 0..1, the section quoting the paper and saying met or
missed, bad input as one line with exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from experiments.seed003 import Seed003Error, main, public_results, split

pytestmark = pytest.mark.slow


def test_the_split_keeps_unseen_demonstrators_out() -> None:
    info = [{"demonstrator": d, "sequence": k} for d in range(4) for k in range(3)]
    train, test, unseen, held = split(info, n_unseen=1)
    assert held == [3] and len(unseen) == 3 and len(test) == 3 and len(train) == 6
    assert not {info[i]["demonstrator"] for i in train + test} & set(held)
    assert all(info[i]["sequence"] == 2 for i in test)
    assert split(info, unseen=[0, 1])[3] == [0, 1]
    with pytest.raises(Seed003Error, match="not in the data"):
        split(info, unseen=[7])
    with pytest.raises(Seed003Error, match="no test set"):
        split([{"demonstrator": 0, "sequence": 0}, {"demonstrator": 1, "sequence": 0}], n_unseen=1)


def test_table_iv_on_a_tiny_campaign(primitive_campaign: Path, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    out, md = tmp_path / "seed003.json", tmp_path / "seed003.md"
    assert main(["--data", str(primitive_campaign), "--runs", "1", "--n-unseen", "1", "--epochs", "1",
                 "--batches", "2", "--out", str(out), "--markdown", str(md)]) == 0
    figures = json.loads(out.read_text())
    assert json.loads(capsys.readouterr().out) == figures
    sc = figures["scale"]
    assert sc["series_per_set"] == {"train": 1, "test": 1, "unseen": 1} and sc["unseen_demonstrators"] == [1]
    pub = public_results(figures)["seed003"]
    for name in ("cnn_lstm", "cnn_only", "lstm_only"):
        for key in ("test_accuracy", "unseen_accuracy", "test_accuracy_sd", "unseen_f1_macro"):
            assert 0.0 <= pub[name][key] <= 1.0, (name, key)
        assert pub[name]["runs"] == 1 and pub[name]["fit_s"] > 0 and pub[name]["test_accuracy_sd"] == 0.0
        assert len(figures["models"][name]["test_accuracy"]["values"]) == 1
    assert 0.0 <= pub["baseline_rf"]["test_accuracy"] <= 1.0 and 0.0 <= pub["baseline_rf"]["unseen_accuracy"] <= 1.0
    json.dumps(pub)
    assert figures["models"]["cnn_lstm"]["params"]["architecture"] == "mixed"
    section = md.read_text()
    for quoted in ("0.777 ± 0.032", "0.625 ± 0.065", "0.705 ± 0.043", "0.396 ± 0.062", "Table IV", "77.7%", "62.5%"):
        assert quoted in section, quoted
    assert section.count("met") + section.count("missed") >= 4
    # the report's seed003 part renders and publishes these as they are
    from experiments import report

    part = {"figures": figures, "section": section}
    assert report.render_extra("seed003", part) == section
    assert report.public_extra("seed003", part) == public_results(figures)
    assert report._tables("3,seed003") == (3, "seed003") and "seed003" in report.EXTRA_PARTS


def test_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--data", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err
    assert err == f"seed003: error: {tmp_path / 'nothing'}: no such directory\n"
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "manifest.json").write_text("[]")
    assert main(["--data", str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("seed003: error: ") and err.count("\n") == 1
    with pytest.raises(SystemExit):
        main(["--data", str(tmp_path), "--runs", "0"])
