"""``cell eval``: evaluate a saved classifier on a dataset."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from controller.cli.errors import CliError

ORDER = 61


def register(subparsers: Any) -> None:
    """Add ``cell eval``."""
    p = subparsers.add_parser(
        "eval",
        help="evaluate a trained classifier on a dataset",
        description="Load a model directory, classify every sample of a dataset (features matched by name) "
        "and print a JSON report: accuracy, macro F1, exact match ratio (seed 002 eq. 15-16), per-class "
        "figures and confusion matrix; the report and a confusion-matrix PNG are written to --out.",
    )
    p.add_argument("model", metavar="MODEL", help="model directory written by cell train")
    p.add_argument("--data", required=True, metavar="DATASET", help="dataset directory (or its manifest.json)")
    p.add_argument("--out", metavar="DIR", help="where to write eval_report.json and confusion.png (default MODEL/eval-<dataset name>)")
    p.set_defaults(func=run)


def _default_out(model: Path, name: str) -> Path:
    """``MODEL/eval-<name>``: the dataset's name is a plain name (the loader checks it), and the
    folder must lie inside the model directory all the same (a name is never a path)."""
    out = model / f"eval-{name}"
    if out.resolve().parent != model.resolve():
        raise CliError(f"dataset name {name!r} would write outside {model}; give --out")
    return out


def run(args: argparse.Namespace) -> int:
    """Handle ``cell eval``."""
    from classifiers import ClassifierError, load
    from classifiers.dataset import load_dataset
    from classifiers.training import evaluate_dataset

    try:
        model = load(args.model)
        dataset = load_dataset(args.data)
        out = Path(args.out) if args.out else _default_out(Path(args.model), dataset.manifest["name"])
        report = evaluate_dataset(model, dataset, out)
    except ClassifierError as exc:
        raise CliError(str(exc)) from None
    report["out"] = str(out)
    json.dump(report, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0
