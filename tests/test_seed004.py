"""Seed 004's experiment (experiments.seed004) on a tiny real campaign: 3 cycles per clearance
from the simulator, 3 random splits; the figures' structure and sanity, the report section
quoting the paper, and bad input as one line with a non-zero exit."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bus.testing import free_port
from experiments import contact_campaign
from experiments.seed004 import main, public_results, split

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def campaigns(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("seed004")
    for clearance, seed in (("tight", 0), ("loose", 1)):
        rc = contact_campaign.main(["collect", "--cycles", "3", "--seed", str(seed), "--clearance", clearance,
                                    "--out", str(root / clearance), "--runs", str(root / "runs"),
                                    "--endpoint", f"tcp/127.0.0.1:{free_port()}"])
        assert rc == 0
    return root / "tight", root / "loose"


def test_splits_are_seeded_and_disjoint() -> None:
    a = split(10, np.random.default_rng((0, 1)))
    assert a == split(10, np.random.default_rng((0, 1)))
    train, test = a
    assert len(test) == 2 and sorted(train + test) == list(range(10))
    assert split(2, np.random.default_rng(0))[1].__len__() == 1  # always something to train on


def test_the_figures_on_a_small_campaign(campaigns: tuple[Path, Path], tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    tight, loose = campaigns
    out, md = tmp_path / "results.json", tmp_path / "seed004.md"
    assert main(["--tight", str(tight), "--loose", str(loose), "--splits", "3", "--out", str(out),
                 "--markdown", str(md)]) == 0
    printed = json.loads(capsys.readouterr().out)
    figures = json.loads(out.read_text())
    assert printed == figures
    sc = figures["scale"]
    assert sc["tight_series"] == sc["loose_series"] == 3
    assert sc["main_train_series"] == 2 and sc["main_test_series"] == 1
    for name in ("paa30", "kmeans10", "paa30_chain", "baseline_rf"):
        m = figures["main"][name]
        assert 0.0 <= m["accuracy"] <= 1.0 and m["fit_s"] > 0 and m["predict_s"] > 0
        assert sum(map(sum, m["confusion"])) == sc["main_test_samples"]
        s = figures["splits"][name]
        assert len(s["accuracies"]) == 3 and all(0.0 <= a <= 1.0 for a in s["accuracies"])
        assert min(s["accuracies"]) <= s["mean"] <= max(s["accuracies"]) and s["sd"] >= 0
    for c in figures["cross"].values():
        assert set(c) == {"tight_on_tight", "tight_on_loose", "loose_on_loose", "loose_on_tight"}
        assert all(0.0 <= v <= 1.0 for v in c.values())
    # the layout docs/results.json takes (the keys)
    pub = public_results(figures)["seed004"]
    for value in (pub["hmm_sax"]["paa30"]["accuracy"], pub["hmm_sax"]["kmeans10"]["accuracy"],
                  pub["splits100"]["mean"], pub["baseline_rf"]["accuracy"]):
        assert 0.0 <= value <= 1.0
    assert pub["splits100"]["sd"] >= 0 and pub["splits100"]["n"] == 3
    assert pub["scale"]["tight_series"] == 3 and "fit_s" in pub["hmm_sax"]["paa30"]
    assert pub["hmm_sax"]["paa30_chain"]["substates"] == 12 and 0.0 <= pub["splits100"]["paa30_chain"]["mean"] <= 1.0
    assert set(figures["cross"]) == {"paa30", "paa30_chain", "baseline_rf"}
    json.dumps(pub)  # plain JSON
    # the report section puts the paper's figures, cited, beside the sim's
    section = md.read_text()
    for quoted in ("94%", "95%", "90%", "1.38%", "76%", "82.4%", "64%", "0.88 s", "11.86 s",
                   "Fig. 14", "Table 3", "3 random splits", "12 sub-states a state"):
        assert quoted in section, quoted


def test_bad_input_is_one_line_and_a_nonzero_exit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "missing"
    empty = tmp_path / "empty"
    contact_campaign.store(empty, [], seed=0, clearance=0.00011, protocol={"test": True})  # a dataset, no series
    for tight in (missing, empty, tmp_path):  # tmp_path: a directory that is no dataset
        assert main(["--tight", str(tight), "--loose", str(empty), "--splits", "1"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("seed004: error: ") and str(tight) in err, err
    # and as a command: no traceback
    proc = subprocess.run([sys.executable, "-m", "experiments.seed004", "--tight", str(missing), "--loose",
                           str(missing)], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr and str(missing) in proc.stderr
