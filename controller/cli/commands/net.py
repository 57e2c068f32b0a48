"""``cell net``: commands on a net file (YAML or PNML) that need no cell.

``cell net analyze FILE`` explores the net's state space (see :mod:`petri.analysis`).
Further ``cell net`` subcommands register themselves by adding a function to
:data:`SUBCOMMANDS`: each takes the ``net`` group's subparsers and adds one parser with
``set_defaults(func=handler)``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from controller.cli.argtypes import positive_int
from controller.cli.errors import CliError
from controller.cli.netrender import register_render

ORDER = 30
#: default --max-states: far above the MCC conformance nets (300,000 states), and a stop
#: for nets whose unboundedness the cover check cannot see (inhibitor arcs, long loops)
DEFAULT_MAX_STATES = 2_000_000


def load_net(path: str) -> Any:
    """Load a YAML or PNML net file, turning every load problem into a one-line CliError."""
    import petri
    from petri.errors import NetError

    try:
        # a path the user typed may be a FIFO or /dev/stdin: read once, bounded (petri.limits)
        return petri.load(path, explicit=True)  # by extension: .yaml/.yml, .pnml/.pnml.gz
    except NetError as exc:
        raise CliError(str(exc)) from None
    except OSError as exc:
        raise CliError(f"{path}: cannot read: {exc.strerror or exc}") from None


def check_expressions(path: str, net: Any) -> None:
    """Every guard, binding and ``=`` action parameter parses and passes the checks ``cell
    validate`` makes of it (forbidden constructs, costs, undeclared names): each problem
    a located line, :class:`CliError` (exit 2) if any. Analysis ignores
    expressions, but a net it calls fine must not hide one that could never run."""
    import sys

    from petri.validate import check_expressions as check

    problems = check(net)
    if len(problems) == 1:
        raise CliError(str(problems[0]))
    if problems:
        for problem in problems:
            print(problem, file=sys.stderr)
        raise CliError(f"{path}: {len(problems)} problems with its expressions (above); nothing analysed")


def _register_analyze(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyze",
        help="state space of a net: states, deadlocks, boundedness, soundness",
        description=(
            "Explore the reachability graph of a YAML or PNML net. Guards are taken as free "
            "choices and token data is ignored, so the result over-approximates the controller."
        ),
    )
    p.add_argument("file", metavar="FILE", help="net file: .yaml/.yml or .pnml/.pnml.gz")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument(
        "--max-states",
        type=positive_int,
        default=DEFAULT_MAX_STATES,
        metavar="N",
        help=f"stop after N states (default: {DEFAULT_MAX_STATES:,}); unbounded nets are usually detected sooner",
    )
    p.set_defaults(func=analyze)


#: registration functions of the ``cell net`` subcommands
SUBCOMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [_register_analyze, register_render]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``cell net`` group and its subcommands."""
    parser = subparsers.add_parser("net", help="analyse and inspect net files (YAML or PNML)")
    sub = parser.add_subparsers(dest="net_command", metavar="SUBCOMMAND", parser_class=type(parser))
    sub.required = True
    for add in SUBCOMMANDS:
        add(sub)


def _marking_text(m: dict[str, int]) -> str:
    return "{" + ", ".join(p if v == 1 else f"{p}*{v}" for p, v in m.items()) + "}"


def _summary(path: str, r: Any) -> str:
    from petri.analysis import JSON_LIST_CAP, OVER_APPROXIMATION

    lines = [f"{path}: state-space analysis", f"  note: {OVER_APPROXIMATION}"]
    if r.bounded is False:
        lines.append(
            f"  bounded: no - a reachable marking strictly covers an earlier one; "
            f"unbounded places: {', '.join(r.unbounded_places)}"
        )
        lines.append(f"  (search stopped after {r.explored_states} states)")
    elif not r.complete:
        lines.append(
            f"  stopped: more than --max-states {r.max_states} states; figures unknown"
        )
        lines.append(
            "  bounded: yes (structural proof)" if r.bounded else "  bounded: unknown (raise --max-states)"
        )
    else:
        lines += [
            f"  states: {r.num_states}",
            f"  edges: {r.num_edges}",
            "  bounded: yes",
            f"  max tokens in a place: {r.max_tokens_in_place}",
            f"  max tokens in a marking: {r.max_tokens_per_marking}",
        ]
        kind = "non-final markings with nothing enabled" if r.has_final_places else "markings with nothing enabled"
        lines.append(f"  deadlocks ({kind}): {r.num_deadlocks}")
        for m in r.deadlocks[:JSON_LIST_CAP]:
            lines.append(f"    {_marking_text(m)}")
        if r.num_deadlocks > len(r.deadlocks[:JSON_LIST_CAP]):
            lines.append(f"    ... and {r.num_deadlocks - len(r.deadlocks[:JSON_LIST_CAP])} more")
        dead = r.dead_transitions
        shown = ", ".join(dead[:JSON_LIST_CAP]) + (f", ... and {len(dead) - JSON_LIST_CAP} more" if len(dead) > JSON_LIST_CAP else "")
        lines.append(f"  dead transitions: {len(dead)}" + (f" ({shown})" if dead else ""))
    if not r.has_final_places:
        lines.append("  sound: not applicable (no final place)")
    elif r.sound is None:
        lines.append("  sound: unknown")
    elif r.sound:
        lines.append("  sound: yes - a final marking is reachable from every reachable marking")
    elif r.num_unsound:
        lines.append(f"  sound: no - {r.num_unsound} reachable markings cannot reach a final marking")
    else:
        lines.append("  sound: no - the net is unbounded")
    return "\n".join(lines)


def analyze(args: argparse.Namespace) -> int:
    """``cell net analyze``: print the analysis of ``args.file``."""
    from petri.analysis import reachability

    if not Path(args.file).exists():
        raise CliError(f"{args.file}: no such file")
    net = load_net(args.file)
    check_expressions(args.file, net)
    try:
        result = reachability(net, max_states=args.max_states)
    except MemoryError:
        raise CliError(f"{args.file}: out of memory exploring the state space; use --max-states") from None
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        print(_summary(args.file, result))
    if not result.complete and result.bounded is not False:
        import sys

        print(
            f"cell: net analyze: stopped after --max-states {args.max_states} states; "
            "states and edges are unknown",
            file=sys.stderr,
        )
        return 1
    return 0
