"""Petri-net model, YAML/PNML I/O, execution semantics and analysis.

Knows nothing of robots and imports nothing else of petricell. The public API::

    net = petri.load("cells/pih.yaml")          # .yaml/.yml, .pnml, .pnml.gz
    problems = petri.validate("cells/pih.yaml", env)   # [] when valid
    engine = petri.Engine(net, env, clock=petri.VirtualClock(), observers=[...])
    engine.post("skill.done", {"force": 12.0}); engine.run()
"""

from __future__ import annotations

from typing import Any

from petri.clock import VirtualClock, WallClock
from petri.compiled import CompiledNet, compile_net
from petri.engine import Engine
from petri.env import Environment
from petri.errors import NetError
from petri.files import load, validate
from petri.model import Action, Arc, ArcKind, Net, Place, SourcePos, Transition
from petri.observers import Fault, Firing, Observer, Recorder
from petri.records import ActionRun, Event
from petri.validate import check_net
from petri.yaml_io import dump_yaml, load_yaml, loads_yaml

__all__ = [
    "Action",
    "ActionRun",
    "Arc",
    "ArcKind",
    "CompiledNet",
    "Engine",
    "Environment",
    "Event",
    "Fault",
    "Firing",
    "Net",
    "NetError",
    "Observer",
    "Place",
    "Recorder",
    "SourcePos",
    "Transition",
    "VirtualClock",
    "WallClock",
    "check_net",
    "compile_net",
    "dump_yaml",
    "load",
    "load_yaml",
    "loads_yaml",
    "reachability",
    "validate",
]


def __getattr__(name: str) -> Any:
    # The analysis lives in its own module, loaded on first use (and possibly written later).
    if name == "reachability":
        from petri.analysis import reachability

        return reachability
    raise AttributeError(f"module 'petri' has no attribute {name!r}")
