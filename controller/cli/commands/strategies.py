"""``cell strategies``: inspect and manage a store of exception strategies (docs/strategies.md).

``list STORE [--cell ID] [--task T] [--json]``, ``show STORE ID [--json]``, ``delete STORE ID``,
``export STORE DIR [--cell ID] [--task T]``, ``import STORE DIR [--replace] [--create]``. STORE
is the store's SQLite file; ID a strategy's UUID or a unique prefix of it (at least 4
characters). Every problem is one ``cell: error:`` line and exit status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import uuid
from typing import Any

from controller.cli.errors import CliError

ORDER = 62
MIN_PREFIX = 4


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``strategies`` subcommand and its actions."""
    p = subparsers.add_parser(
        "strategies", help="inspect and manage a store of exception strategies",
        description="List, show, delete, export and import the exception strategies (DMPs learnt "
                    "from demonstrations) of a strategy store (docs/strategies.md).")
    sub = p.add_subparsers(dest="strategies_action", metavar="ACTION", required=True, parser_class=type(p))
    ls = sub.add_parser("list", help="one line per strategy (or --json)")
    ls.add_argument("store", metavar="STORE", help="the store's SQLite file")
    ls.add_argument("--cell", metavar="ID", help="only this cell's strategies")
    ls.add_argument("--task", metavar="T", help="only this task's strategies")
    ls.add_argument("--json", action="store_true", help="a JSON list (contexts included)")
    ls.set_defaults(func=_list)
    show = sub.add_parser("show", help="one strategy: context, labels, outcomes, DMP and demonstration")
    show.add_argument("store", metavar="STORE")
    show.add_argument("id", metavar="ID", help="a strategy id or a unique prefix of it")
    show.add_argument("--json", action="store_true", help="everything as JSON, arrays as nested lists")
    show.set_defaults(func=_show)
    rm = sub.add_parser("delete", help="remove one strategy")
    rm.add_argument("store", metavar="STORE")
    rm.add_argument("id", metavar="ID", help="a strategy id or a unique prefix of it")
    rm.set_defaults(func=_delete)
    ex = sub.add_parser("export", help="write strategies to a new directory (JSON + .npz, no pickle)")
    ex.add_argument("store", metavar="STORE")
    ex.add_argument("dir", metavar="DIR", help="a directory that does not exist yet (or is empty)")
    ex.add_argument("--cell", metavar="ID", help="only this cell's strategies")
    ex.add_argument("--task", metavar="T", help="only this task's strategies")
    ex.set_defaults(func=_export)
    im = sub.add_parser("import", help="add the strategies of an export directory, all or none")
    im.add_argument("store", metavar="STORE")
    im.add_argument("dir", metavar="DIR")
    im.add_argument("--replace", action="store_true", help="overwrite strategies whose id is already stored")
    im.add_argument("--create", action="store_true", help="create STORE if it does not exist")
    im.set_defaults(func=_import)


def _open(args: argparse.Namespace, create: bool = False) -> Any:
    from skills.learning.store import SqliteStore, StoreError

    try:
        return SqliteStore(args.store, create=create)
    except StoreError as exc:
        raise CliError(f"strategies {args.strategies_action}: {exc}") from None


def _call(args: argparse.Namespace, fn) -> Any:  # type: ignore[no-untyped-def]
    from skills.learning.store import StoreError

    try:
        return fn()
    except StoreError as exc:
        raise CliError(f"strategies {args.strategies_action}: {exc}") from None
    except OSError as exc:
        raise CliError(f"strategies {args.strategies_action}: {exc.filename or ''}: {exc.strerror}") from None


def _resolve(args: argparse.Namespace, store: Any) -> str:
    """The full id ``args.id`` names: itself, or the one stored id it is a prefix of."""
    wanted = args.id.strip().lower()
    with contextlib.suppress(ValueError):
        if str(uuid.UUID(wanted)) == wanted:
            return wanted  # a whole id: no need to list (and check) the other strategies
    if len(wanted) < MIN_PREFIX:
        raise CliError(f"strategies {args.strategies_action}: id {args.id!r}: give at least {MIN_PREFIX} "
                       "characters of a strategy id")
    ids = [info.id for info in _call(args, store.list)]
    matches = [sid for sid in ids if sid.startswith(wanted)]
    if not matches:
        raise CliError(f"strategies {args.strategies_action}: {args.store}: no strategy {args.id}")
    if len(matches) > 1:
        raise CliError(f"strategies {args.strategies_action}: {args.store}: {args.id!r} names "
                       f"{len(matches)} strategies ({', '.join(matches[:3])}...); give more of the id")
    return matches[0]


def _list(args: argparse.Namespace) -> int:
    store = _open(args)
    try:
        infos = _call(args, lambda: store.list(args.cell, args.task))
    finally:
        store.close()
    if args.json:
        print(json.dumps([i.to_json() for i in infos], indent=2))
        return 0
    if not infos:
        print(f"{args.store}: no strategies")
        return 0
    rows = [("ID", "CELL", "TASK", "LABELS", "CONTEXT", "OK", "FAILED", "CREATED")]
    rows += [(i.id, i.cell, i.task, "/".join(i.labels) or "-", str(i.context.shape[0]), str(i.successes),
              str(i.failures), i.created_at) for i in infos]
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    for r in rows:
        print("  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)).rstrip())
    return 0


def _strategy_json(s: Any) -> dict[str, Any]:
    out = s.info.to_json()
    out["dmp"] = {name: {"shape": list(a.shape), "values": a.tolist()} for name, a in s.dmp.items()}
    out["demonstration"] = {name: a.tolist() for name, a in s.demo.arrays().items()}
    return out


def _show(args: argparse.Namespace) -> int:
    store = _open(args)
    try:
        s = _call(args, lambda: store.get(_resolve(args, store)))
    finally:
        store.close()
    if args.json:
        print(json.dumps(_strategy_json(s), indent=2))
        return 0
    d = s.demo
    context = ", ".join(f"{v:.6g}" for v in s.context[:12]) + (", ..." if s.context.shape[0] > 12 else "")
    lines = [
        ("id", s.id), ("cell", s.cell), ("task", s.task), ("created_at", s.created_at),
        ("labels", " / ".join(s.labels) or "(none)"),
        ("context", f"[{context}] ({s.context.shape[0]} entries)"),
        ("outcomes", f"{s.successes} succeeded, {s.failures} failed"),
        ("meta", json.dumps(s.meta, sort_keys=True)),
        ("dmp", ", ".join(f"{name} {tuple(a.shape)}" for name, a in s.dmp.items())),
        ("demo", f"{d.samples} samples over {float(d.times[-1] - d.times[0]):.3f} s, from "
                 f"{_xyz(d.positions[0])} to {_xyz(d.positions[-1])} m"),
    ]
    for key, value in lines:
        print(f"{key:<11} {value}")
    return 0


def _xyz(p: Any) -> str:
    return "(" + ", ".join(f"{v:.4f}" for v in p) + ")"


def _delete(args: argparse.Namespace) -> int:
    store = _open(args)
    try:
        sid = _resolve(args, store)
        _call(args, lambda: store.delete(sid))
    finally:
        store.close()
    print(f"{args.store}: deleted strategy {sid}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from controller.strategyexport import write_export

    store = _open(args)
    try:
        strategies = _call(args, lambda: store.export(args.cell, args.task))
    finally:
        store.close()
    _call(args, lambda: write_export(strategies, args.dir))
    print(f"{args.dir}: {len(strategies)} strategies exported from {args.store}")
    return 0


def _import(args: argparse.Namespace) -> int:
    from controller.strategyexport import read_export

    # everything is read and validated before the store is opened (or created)
    strategies = _call(args, lambda: read_export(args.dir))
    store = _open(args, create=args.create)
    try:
        n = _call(args, lambda: store.import_strategies(strategies, replace=args.replace))
    finally:
        store.close()
    print(f"{args.store}: {n} strategies imported from {args.dir}")
    return 0
