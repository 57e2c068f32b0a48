"""``cell train``: fit a classifier on a dataset and save it as a model directory."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from controller.cli.errors import CliError

ORDER = 60


def register(subparsers: Any) -> None:
    """Add ``cell train``."""
    p = subparsers.add_parser(
        "train",
        help="train a classifier on a dataset",
        description="Fit a classifier (threshold, dnn, centering_dnn, random_forest, decision_tree, knn, mlp, "
        "or a plugin) on a stratified split of a dataset; save the model directory with a JSON report "
        "(accuracy, macro F1, exact match ratio, confusion) and PNG plots.",
    )
    p.add_argument("--model", required=True, help="classifier type (see classifiers.names())")
    p.add_argument("--data", required=True, metavar="DATASET", help="dataset directory (or its manifest.json)")
    p.add_argument("--out", required=True, metavar="DIR", help="model directory to write (replaced if it holds a model)")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="classifier parameter, VALUE as JSON if it parses (e.g. hidden_layer_sizes=[24,48]); repeatable",
    )
    p.add_argument("--epochs", type=int, help="shortcut for --param epochs=N (dnn, centering_dnn)")
    p.add_argument("--sensors", help="comma-separated sensors to use (default: all features of the dataset)")
    p.add_argument("--test-fraction", type=float, default=0.3, help="held out for the test report (default 0.3, as in seed 002)")
    p.add_argument("--seed", type=int, default=0, help="seed of the train/test split (default 0)")
    p.set_defaults(func=run)


def parse_params(items: list[str]) -> dict[str, Any]:
    """``["epochs=5", "activation=tanh"]`` -> ``{"epochs": 5, "activation": "tanh"}``."""
    params: dict[str, Any] = {}
    for item in items:
        key, eq, raw = item.partition("=")
        if not eq or not key.isidentifier():
            raise CliError(f"train: --param {item!r} is not KEY=VALUE")
        try:
            params[key] = json.loads(raw)
        except json.JSONDecodeError:
            params[key] = raw
        if isinstance(params[key], list):
            params[key] = tuple(params[key])
    return params


def run(args: argparse.Namespace) -> int:
    """Handle ``cell train``."""
    from classifiers import ClassifierError
    from classifiers.dataset import load_dataset
    from classifiers.training import train

    params = parse_params(args.param)
    if args.epochs is not None:
        params["epochs"] = args.epochs
    sensors = [s for s in args.sensors.split(",") if s] if args.sensors else None
    try:
        dataset = load_dataset(args.data)
        report = train(
            args.model,
            dataset,
            args.out,
            params=params,
            test_fraction=args.test_fraction,
            seed=args.seed,
            sensors=sensors,
        )
    except ClassifierError as exc:
        raise CliError(str(exc)) from None
    report.pop("history", None)  # in train_report.json; too long for the terminal
    json.dump(report, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0
