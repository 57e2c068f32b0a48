"""CLUS, the reference implementation of PCT ensembles, driven through ``pyclus`` 1.0.1, and the
scores both it and ``pct`` are read with (seed 000 section 3.7; ``bench/pct_vs_clus.py`` and
``experiments.seed000`` use them).

- :func:`level_accuracy`: the label path is read from per-class probabilities with one rule (from
  level 1, always descend to the most probable child), and level k is right when the path's
  first k classes are the true ones (over the examples whose true path reaches level k);
- :func:`pooled_auprc`: average precision over all (example, class) pairs (micro-averaged);
- :func:`run_clus`: train and test CLUS (a Java runtime and the ``bench`` extra's ``pyclus``);
  where either is missing it says why instead.
"""

from __future__ import annotations

import importlib
import math
import re
import shutil
import time
from typing import Any

import numpy as np
from sklearn.metrics import average_precision_score

from classifiers.pct import Hierarchy


def level_accuracy(h: Hierarchy, P: np.ndarray, truth: np.ndarray) -> list[float]:
    """Per-level accuracy of the full-descent path of probabilities ``P`` (module doc)."""
    pred = [h.nodes[h.descend(p, 0.0)[-1]].split("/") for p in P.tolist()]
    true = [t.split("/") for t in truth]
    out = []
    for k in range(1, h.max_depth + 1):
        hits = [p[:k] == t[:k] for p, t in zip(pred, true, strict=True) if len(t) >= k]
        out.append(float(np.mean(hits)) if hits else math.nan)
    return out


def pooled_auprc(h: Hierarchy, P: np.ndarray, truth: np.ndarray) -> float:
    """Average precision over every (example, class) pair."""
    return float(average_precision_score(h.label_matrix(list(truth)).ravel(), P.ravel()))


def _clus_name(path: str) -> str:
    # CLUS reads class names from ARFF: keep them alphanumeric
    return path.replace("+", "p").replace("-", "n")


#: with CLUS's default Ensemble Optimize = Yes, the predictions pyclus 1.0.1 drives come back all
#: zero on this data (measured); Optimize = No writes the forest's probabilities
CLUS_EXTRA: dict[str, Any] = {"Ensemble_Optimize": "No"}


def up_the_hierarchy(h: Hierarchy, P: np.ndarray) -> np.ndarray:
    """Each class at least the sum of its children's probabilities, children first.

    CLUS's probabilities, as pyclus 1.0.1 gets them here, put the whole mass on the leaf
    classes and leave their ancestors at 0 (measured: an ``x/x+/1`` row reads ``x`` = 0); for
    single-path labels an ancestor's probability is the sum of its children's, which this
    restores so that the path rule can read CLUS's output at all."""
    P = P.copy()
    for i in sorted(range(len(h)), key=lambda i: -int(h.depth[i])):
        if h.children[i]:
            P[:, i] = np.maximum(P[:, i], P[:, h.children[i]].sum(axis=1))
    return P


#: CLUS 2.12.8 sometimes dies with a NullPointerException in one of its tree-building threads
#: (``WHTDStatistic.getMean``: ``m_ParentStat`` is null; measured: the same split then ran on
#: the next try): a run is tried this many times more
CLUS_RETRIES = 2


def run_clus(h: Hierarchy, Xtr: np.ndarray, ytr: np.ndarray, Xte: np.ndarray, *, trees: int, k: int,
             min_leaf: int, seed: int) -> dict[str, Any]:
    """Train and test CLUS through pyclus; ``{"skipped": reason}`` where it cannot run,
    ``{"failed": reason}`` where it ran and failed (:data:`CLUS_RETRIES` more tries first)."""
    if shutil.which("java") is None:
        return {"skipped": "no Java runtime (java not on PATH): install a JRE (e.g. openjdk-17-jre-headless)"}
    try:
        # imported by name: the distribution is pyclus, the module clus (an optional bench peer)
        hmlc = importlib.import_module("clus.models.hmlc.classes")
    except ImportError:
        return {"skipped": "pyclus is not installed: pip install -r bench/requirements.txt"}
    except Exception as exc:  # pyclus runs `java -version` on import
        return {"skipped": f"pyclus cannot start Java: {exc}"}

    names: list[str] = []

    class Ensemble(hmlc.HMLCEnsemble):  # type: ignore[name-defined,misc]
        """Reads CLUS's prediction file itself: pyclus 1.0.1 drops the class names and
        refuses the file's extra columns (a class attribute) with some settings."""

        def _read_predictions(self, pred_file: str) -> dict[str, list[list[Any]]]:
            with open(pred_file) as f:
                lines = f.read().splitlines()
            attrs = [ln.split(None, 1)[1].rsplit(None, 1) for ln in lines if ln.upper().startswith("@ATTRIBUTE")]
            start = next(i for i, ln in enumerate(lines) if ln.strip().upper() == "@DATA") + 1
            cols = [i for i, (name, kind) in enumerate(attrs) if "-p-" in name and kind.lower() == "numeric"]
            names[:] = [attrs[i][0].split("-p-", 1)[1] for i in cols]
            rows = [ln.split(",") for ln in lines[start:] if ln.strip()]
            return {"forest": [[float(r[i]) for i in cols] for r in rows]}

    model = Ensemble(n_trees=trees, feature_subset=k, min_leaf_size=min_leaf, random_state=seed, verbose=0,
                     ensemble_method="RForest", Hierarchical_WType="ExpAvgParentWeight",
                     Hierarchical_WParam=0.75, **CLUS_EXTRA)
    failures = []
    for _ in range(1 + CLUS_RETRIES):
        try:
            t0 = time.perf_counter()
            model.fit(Xtr.tolist(), [[_clus_name(p)] for p in ytr], hierarchy_shape="Tree",
                      hierarchy=[_clus_name(n) for n in h.nodes])
            fit_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            out = model.predict(Xte.tolist())
            predict_s = time.perf_counter() - t0
            break
        except RuntimeError as exc:  # pyclus: the JVM exited non-zero (its error is on stderr)
            code = re.search(r"exited with code (-?\d+)", str(exc))
            failures.append(f"the JVM exited with code {code.group(1)}" if code else str(exc).splitlines()[0][:120])
    else:
        return {"failed": f"CLUS failed {len(failures)} times: {failures[-1]}"}
    key = "forest"
    raw = np.asarray(out[key], dtype=np.float64)
    order = [h.index[n] for n in (next(p for p in h.nodes if _clus_name(p) == c) for c in names)]
    P = np.zeros((raw.shape[0], len(h)))
    P[:, order] = raw
    return {"P": P, "fit_s": fit_s, "predict_s": predict_s, "model": key}
