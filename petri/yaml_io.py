"""Reading and writing nets in petricell's YAML format (see ``docs/petri.md``).

Reading composes the YAML node graph with petricell's one position-tracking loader
(:mod:`petri.yamlpos`: ``yaml.SafeLoader``-level, only plain data tags, merge keys resolved,
recursive aliases and alias bombs refused) and walks the nodes itself, so that every element
and every key keeps its line and column, duplicate keys are errors (a plain ``safe_load``
silently keeps the last one), YAML 1.1 surprises do not apply to keys (``on:`` stays the
string ``on``, not ``True``), and every problem is collected and reported at once rather than
only the first.

This module checks the *format*; :mod:`petri.validate` checks the *meaning* (unknown places,
expressions, events, cycles...).

Hostile files are bounded (:mod:`petri.limits`): a file is read up to ``YAML_BYTES``; a net's
initial tokens (all places together) up to ``TOKENS``; a subnet ``file:`` resolves relative to
the file that names it, must be a regular file and must lie inside the *roots* of the load
(by default the directory of the top-level net file); and a file that is not a net at all
(its top level is not a mapping, or has neither ``net`` nor ``places``) is reported as such,
without quoting any of its content.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any

import yaml

from petri import limits
from petri.errors import NetError
from petri.model import KINDS, Action, Arc, ArcKind, Net, Place, Transition
from petri.schema import (
    ACTION_KEYS,
    NET_KEYS,
    PLACE_KEYS,
    SUBNET_FILE_KEYS,
    TRANSITION_KEYS,
    USES_KEYS,
)
from petri.yamlpos import (
    FLOAT_TAG,
    INT_TAG,
    MERGE_TAG,
    NULL_TAG,
    SAFE_TAGS,
    STR_TAG,
    YamlDocument,
    YamlError,
    compose,
    describe,
    read_text,
)

ARC_KEYS = {"in": ArcKind.NORMAL, "out": ArcKind.NORMAL, "inhibit": ArcKind.INHIBITOR, "read": ArcKind.READ}


def loads_yaml(text: str, source: str = "<string>", base_dir: str | Path | None = None) -> Net:
    """Read a net from YAML ``text``; ``source`` names it in errors, ``base_dir`` resolves
    ``subnets: {x: {file: ...}}`` (default: the directory of ``source``, or the cwd).

    Raises :class:`NetError` carrying every format problem found (``.problems``).
    """
    net, problems = read_yaml(text, source, base_dir)
    if problems or net is None:
        raise NetError.collect(problems or [NetError("no net", file=source)])
    return net


def load_yaml(path: str | Path, roots: tuple[Path, ...] | None = None, explicit: bool = False) -> Net:
    """Read a net from a YAML file (see :func:`read_yaml_file` for ``roots`` and ``explicit``)."""
    net, problems = read_yaml_file(path, roots=roots, explicit=explicit)
    if problems or net is None:
        raise NetError.collect(problems or [NetError("no net", file=str(path))])
    return net


def read_yaml_file(
    path: str | Path,
    _stack: tuple[Path, ...] = (),
    roots: tuple[Path, ...] | None = None,
    explicit: bool = False,
    _budget: list[int] | None = None,
) -> tuple[Net | None, list[NetError]]:
    """Read a YAML net file, returning the net (None if unusable) and every problem found.

    Subnet files must lie inside ``roots`` (default: the directory of ``path``); ``explicit``
    says ``path`` was given by the user on the command line (then it may be a FIFO or a
    device, still read within the size limit)."""
    path = Path(path)
    try:
        text = read_text(path, explicit)
    except YamlError as exc:
        return None, [exc]
    except OSError as exc:
        return None, [NetError(f"cannot read: {exc.strerror or type(exc).__name__}", file=str(path))]
    if roots is None:
        roots = (path.resolve().parent,)
    return read_yaml(text, str(path), path.parent, (*_stack, path.resolve()), roots=roots, _budget=_budget)


def read_yaml(
    text: str,
    source: str = "<string>",
    base_dir: str | Path | None = None,
    _stack: tuple[Path, ...] = (),
    roots: tuple[Path, ...] | None = None,
    _budget: list[int] | None = None,
) -> tuple[Net | None, list[NetError]]:
    """Read a net from YAML text, returning the net (None if unusable) and every problem.
    Subnet files must lie inside ``roots`` (default: ``base_dir``)."""
    if base_dir is None:
        base_dir = Path(source).parent if source and not source.startswith("<") else Path.cwd()
    try:
        doc = compose(text, source)
    except YamlError as exc:
        return None, [exc]
    if doc.root is None:
        return None, [NetError("empty file: expected a net (a mapping with 'net' and 'places')", file=source)]
    not_a_net = _not_a_net(doc.root)
    if not_a_net:
        # say what the file is, never what it says: it may be any file the path reached
        return None, [NetError(f"not a petricell net ({not_a_net})", doc.pos(doc.root))]
    budget = _budget if _budget is not None else [limits.limit("TOKENS")]
    reader = _Reader(doc, Path(base_dir), _stack, roots or (Path(base_dir).resolve(),), budget)
    net = reader.net(doc.root, top=True)
    return net, sorted(reader.problems, key=NetError.sort_key)


def _not_a_net(root: yaml.Node) -> str | None:
    """Why a document is not a net at all, in words that quote none of it; None if it may be one."""
    if isinstance(root, yaml.SequenceNode):
        return "top level is a list, not a mapping"
    if isinstance(root, yaml.ScalarNode):
        kind = {STR_TAG: "a string", INT_TAG: "a number", FLOAT_TAG: "a number"}.get(root.tag, "a scalar")
        return f"top level is {kind}, not a mapping"
    if isinstance(root, yaml.MappingNode) and not any(
        isinstance(k, yaml.ScalarNode) and (k.value in ("net", "places") or k.tag == MERGE_TAG) for k, _v in root.value
    ):
        return "top level has neither 'net' nor 'places'"
    return None


class _Reader:
    def __init__(
        self, doc: YamlDocument, base_dir: Path, stack: tuple[Path, ...], roots: tuple[Path, ...], budget: list[int]
    ) -> None:
        self.doc = doc
        self.file = doc.file
        self.base_dir = base_dir
        self.stack = stack
        self.roots = roots
        #: initial tokens the net may still declare (shared with its subnet files)
        self.budget = budget
        self.problems: list[NetError] = []
        self.pos = doc.pos
        self.text_pos = doc.text_pos

    # -- helpers -------------------------------------------------------------------------

    def problem(self, node: yaml.Node | None, message: str) -> None:
        self.problems.append(NetError(message, self.pos(node) if node is not None else None, self.file))

    def mapping(
        self, node: yaml.Node, what: str, keys: dict[str, str] | None
    ) -> dict[str, tuple[yaml.Node, yaml.Node]] | None:
        """The entries of a mapping node by key text; reports non-mappings, non-string and
        duplicate keys, and (when ``keys`` is given) unknown keys with a suggestion."""
        if isinstance(node, yaml.ScalarNode) and node.tag == NULL_TAG:
            return {}
        if not isinstance(node, yaml.MappingNode):
            self.problem(node, f"{what} must be a mapping, not {describe(node)}")
            return None
        if node.tag not in SAFE_TAGS:
            self.problem(node, f"{what}: tag {node.tag} is not allowed (plain YAML data only)")
            return None
        try:
            pairs = self.doc.pairs(node)  # '<<' merge keys resolved
        except YamlError as exc:
            self.problems.append(exc)
            return None
        out: dict[str, tuple[yaml.Node, yaml.Node]] = {}
        for key_node, value_node in pairs:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag == NULL_TAG:
                self.problem(key_node, f"keys of {what} must be names, not {describe(key_node)}")
                continue
            key = key_node.value
            if key in out:
                first = self.pos(out[key][0])
                self.problem(key_node, f"duplicate key '{key}' in {what} (first at line {first.line})")
                continue
            if keys is not None and key not in keys:
                hint = difflib.get_close_matches(key, keys, n=1)
                suggestion = f" (did you mean '{hint[0]}'?)" if hint else f"; expected one of: {', '.join(keys)}"
                self.problem(key_node, f"unknown key '{key}' in {what}{suggestion}")
                continue
            out[key] = (key_node, value_node)
        return out

    def string(self, node: yaml.Node, what: str) -> str | None:
        if node.tag not in SAFE_TAGS:
            self.problem(node, f"{what}: tag {node.tag} is not allowed (plain YAML data only)")
            return None
        if not isinstance(node, yaml.ScalarNode) or (node.tag == NULL_TAG and node.style is None):
            self.problem(node, f"{what} must be a string, not {describe(node)}")
            return None
        return str(node.value)

    def data(self, node: yaml.Node, what: str) -> Any:
        """Plain data (token fields, action parameters), with duplicate keys rejected."""
        if node.tag not in SAFE_TAGS:
            self.problem(node, f"{what}: tag {node.tag} is not allowed (plain YAML data only)")
            return None
        if isinstance(node, yaml.MappingNode):
            entries = self.mapping(node, what, None) or {}
            return {k: self.data(v, f"{what}.{k}") for k, (_kn, v) in entries.items()}
        if isinstance(node, yaml.SequenceNode):
            return [self.data(item, f"{what}[{i}]") for i, item in enumerate(node.value)]
        try:
            return self.doc.value(node)
        except YamlError as exc:
            self.problem(node, f"{what}: {exc.message}")
            return None

    def integer(self, node: yaml.Node, what: str, minimum: int | None = None) -> int | None:
        value = self.data(node, what) if isinstance(node, yaml.ScalarNode) else None
        if not isinstance(node, yaml.ScalarNode) or node.tag != INT_TAG or not isinstance(value, int):
            self.problem(node, f"{what} must be an integer, not {describe(node)}")
            return None
        if minimum is not None and value < minimum:
            self.problem(node, f"{what} must be at least {minimum}, not {value}")
            return None
        return value

    # -- elements ------------------------------------------------------------------------

    def net(self, node: yaml.Node, top: bool = False, default_id: str | None = None) -> Net | None:
        what = "the net" if top else f"subnet '{default_id}'"
        entries = self.mapping(node, what, NET_KEYS)
        if entries is None:
            return None
        net = Net(id=default_id or "", source=self.file, pos=self.pos(node))
        if "net" in entries:
            key_node, value = entries["net"]
            net.key_pos["net"] = self.pos(value)
            net.id = self.string(value, "'net' (the net id)") or net.id
        elif top:
            self.problem(node, "missing key 'net' (the net id)")
        if "places" not in entries:
            self.problem(node, f"{what} has no 'places'")
        for key, (key_node, value) in entries.items():
            net.key_pos[key] = self.pos(key_node)
            if key == "uses":
                self.uses(net, value)
            elif key == "places":
                for pid, (pkey, pnode) in (self.mapping(value, "'places'", None) or {}).items():
                    net.places[pid] = self.place(pid, pkey, pnode)
            elif key == "transitions":
                for tid, (tkey, tnode) in (self.mapping(value, "'transitions'", None) or {}).items():
                    transition = self.transition(tid, tkey, tnode)
                    if transition is not None:
                        net.transitions[tid] = transition
            elif key == "subnets":
                for sid, (_skey, snode) in (self.mapping(value, "'subnets'", None) or {}).items():
                    sub = self.subnet(sid, snode)
                    if sub is not None:
                        net.subnets[sid] = sub
        return net

    def uses(self, net: Net, node: yaml.Node) -> None:
        for kind, (_k, value) in (self.mapping(node, "'uses'", USES_KEYS) or {}).items():
            if not isinstance(value, yaml.SequenceNode):
                self.problem(value, f"uses.{kind} must be a list of names, not {describe(value)}")
                continue
            names = [self.string(item, f"uses.{kind} items") for item in value.value]
            net.uses[kind] = [n for n in names if n is not None]
            for item, name in zip(value.value, names, strict=True):
                if name is not None:
                    net.key_pos.setdefault(f"uses.{kind}.{name}", self.pos(item))

    def place(self, pid: str, key_node: yaml.Node, node: yaml.Node) -> Place:
        place = Place(id=pid, pos=self.pos(key_node))
        what = f"place '{pid}'"
        for key, (_k, value) in (self.mapping(node, what, PLACE_KEYS) or {}).items():
            place.key_pos[key] = self.text_pos(value)
            if key == "name":
                place.name = self.string(value, f"{what}: name")
            elif key == "tokens":
                place.initial = self.tokens(value, what)
            elif key == "capacity":
                place.capacity = self.integer(value, f"{what}: capacity", minimum=1)
            elif key == "action":
                place.action = self.action(value, what)
            elif key == "subnet":
                place.subnet = self.string(value, f"{what}: subnet")
            elif key == "final":
                place.final = self.string(value, f"{what}: final")
        return place

    def take_tokens(self, node: yaml.Node, count: int, what: str) -> bool:
        """Whether ``count`` more initial tokens fit the ``TOKENS`` limit (reported if not)."""
        if count <= self.budget[0]:
            self.budget[0] -= count
            return True
        total = limits.limit("TOKENS")
        self.problem(node, f"{what}: {count:,} tokens is more than the net may hold "
                     f"(at most {total:,} initial tokens in all; PETRICELL_LIMIT_TOKENS)")
        self.budget[0] = 0
        return False

    def tokens(self, node: yaml.Node, what: str) -> list[dict[str, Any]]:
        if isinstance(node, yaml.ScalarNode):
            count = self.integer(node, f"{what}: tokens", minimum=0)
            if not count or not self.take_tokens(node, count, what):
                return []
            return [{} for _ in range(count)]
        if isinstance(node, yaml.SequenceNode):
            if not self.take_tokens(node, len(node.value), what):
                return []
            out: list[dict[str, Any]] = []
            for i, item in enumerate(node.value):
                if isinstance(item, yaml.ScalarNode) and item.tag == NULL_TAG:
                    out.append({})
                elif isinstance(item, yaml.MappingNode):
                    out.append(self.data(item, f"{what}: tokens[{i}]"))
                else:
                    self.problem(item, f"{what}: tokens[{i}] must be a mapping of token data, not {describe(item)}")
            return out
        self.problem(node, f"{what}: tokens must be a count or a list of token-data mappings")
        return []

    def action(self, node: yaml.Node, what: str) -> Action | None:
        if isinstance(node, yaml.ScalarNode):
            name = self.string(node, f"{what}: action")
            return Action(name, pos=self.text_pos(node)) if name else None
        entries = self.mapping(node, f"{what}: action", ACTION_KEYS)
        if entries is None:
            return None
        if "name" not in entries:
            self.problem(node, f"{what}: action has no 'name'")
            return None
        name = self.string(entries["name"][1], f"{what}: action name")
        params: dict[str, Any] = {}
        if "params" in entries:
            pnode = entries["params"][1]
            if isinstance(pnode, yaml.MappingNode) or (
                isinstance(pnode, yaml.ScalarNode) and pnode.tag == NULL_TAG
            ):
                params = self.data(pnode, f"{what}: action params") or {}
            else:
                self.problem(pnode, f"{what}: action params must be a mapping, not {describe(pnode)}")
        return Action(name, params, pos=self.pos(node)) if name else None

    def transition(self, tid: str, key_node: yaml.Node, node: yaml.Node) -> Transition | None:
        what = f"transition '{tid}'"
        entries = self.mapping(node, what, TRANSITION_KEYS)
        if entries is None:
            return None
        t = Transition(id=tid, pos=self.pos(key_node))
        for key, (_k, value) in entries.items():
            t.key_pos[key] = self.text_pos(value)
            if key in ARC_KEYS:
                arcs = self.arcs(value, f"{what}: {key}", ARC_KEYS[key])
                {"in": t.inputs, "out": t.outputs, "inhibit": t.inhibitors, "read": t.reads}[key].extend(arcs)
            elif key == "name":
                t.name = self.string(value, f"{what}: name")
            elif key == "on":
                t.on = self.string(value, f"{what}: on")
            elif key == "guard":
                t.guard = self.string(value, f"{what}: guard")
            elif key == "after":
                number = self.data(value, f"{what}: after") if isinstance(value, yaml.ScalarNode) else None
                if (
                    not isinstance(value, yaml.ScalarNode)
                    or value.tag not in (INT_TAG, FLOAT_TAG)
                    or not isinstance(number, int | float)
                    or number < 0
                    or number != number
                ):
                    self.problem(value, f"{what}: after must be a number of seconds >= 0")
                else:
                    t.after = float(number)
            elif key == "priority":
                priority = self.integer(value, f"{what}: priority")
                t.priority = priority if priority is not None else 0
            elif key == "set":
                for field_name, (_fk, fv) in (self.mapping(value, f"{what}: set", None) or {}).items():
                    if not isinstance(fv, yaml.ScalarNode):
                        self.problem(fv, f"{what}: set.{field_name} must be an expression, not {describe(fv)}")
                        continue
                    t.bindings[field_name] = str(fv.value)
                    t.key_pos[f"set.{field_name}"] = self.text_pos(fv)
        return t

    def arcs(self, node: yaml.Node, what: str, kind: ArcKind) -> list[Arc]:
        arcs: list[Arc] = []
        seen: dict[str, Arc] = {}
        if isinstance(node, yaml.SequenceNode):
            for item in node.value:
                pid = self.string(item, f"{what} items (place ids)")
                if pid is None:
                    continue
                if pid in seen:
                    self.problem(item, f"{what}: place '{pid}' listed twice (write {{{pid}: 2}} for weight 2)")
                    continue
                seen[pid] = arc = Arc(pid, 1, kind, self.pos(item))
                arcs.append(arc)
        elif isinstance(node, yaml.MappingNode):
            for pid, (key_node, wnode) in (self.mapping(node, what, None) or {}).items():
                weight = self.integer(wnode, f"{what}: weight of '{pid}'", minimum=1)
                if weight is not None:
                    arcs.append(Arc(pid, weight, kind, self.pos(key_node)))
        elif isinstance(node, yaml.ScalarNode) and node.tag == STR_TAG:
            arcs.append(Arc(node.value, 1, kind, self.pos(node)))
        elif not (isinstance(node, yaml.ScalarNode) and node.tag == NULL_TAG):
            self.problem(node, f"{what} must be a list of place ids or a mapping id -> weight")
        return arcs

    def subnet(self, sid: str, node: yaml.Node) -> Net | None:
        if isinstance(node, yaml.MappingNode) and any(
            isinstance(k, yaml.ScalarNode) and k.value == "file" for k, _v in node.value
        ):
            entries = self.mapping(node, f"subnet '{sid}'", SUBNET_FILE_KEYS)
            if not entries or "file" not in entries:
                return None
            fnode = entries["file"][1]
            rel = self.string(fnode, f"subnet '{sid}': file")
            if rel is None:
                return None
            path = self.base_dir / rel
            if not limits.within(path, self.roots):
                self.problem(fnode, f"subnet '{sid}': file {rel} is outside the directories subnet files "
                             f"may come from ({', '.join(str(r) for r in self.roots)})")
                return None
            if path.resolve() in self.stack:
                self.problem(fnode, f"subnet '{sid}': file {rel} includes itself (cycle of subnet files)")
                return None
            if not path.exists():
                self.problem(fnode, f"subnet '{sid}': no such file {rel} (relative to {self.base_dir})")
                return None
            if not path.is_file():
                self.problem(fnode, f"subnet '{sid}': {rel} is not a regular file")
                return None
            sub, problems = read_yaml_file(path, self.stack, roots=self.roots, _budget=self.budget)
            self.problems.extend(problems)
            return sub
        return self.net(node, default_id=sid)



# -- writing ---------------------------------------------------------------------------------


def net_to_data(net: Net, inline_id: str | None = None) -> dict[str, Any]:
    """The plain-data form of ``net`` (what :func:`dump_yaml` writes)."""
    data: dict[str, Any] = {}
    if inline_id is None or net.id != inline_id:
        data["net"] = net.id
    uses = {kind: list(net.uses[kind]) for kind in KINDS if net.uses.get(kind)}
    if uses:
        data["uses"] = uses
    data["places"] = {pid: _place_data(p) for pid, p in net.places.items()}
    if net.transitions:
        data["transitions"] = {tid: _transition_data(t) for tid, t in net.transitions.items()}
    if net.subnets:
        data["subnets"] = {sid: net_to_data(sub, inline_id=sid) for sid, sub in net.subnets.items()}
    return data


def _place_data(p: Place) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if p.name is not None:
        out["name"] = p.name
    if p.initial:
        out["tokens"] = len(p.initial) if all(not t for t in p.initial) else [dict(t) for t in p.initial]
    if p.capacity is not None:
        out["capacity"] = p.capacity
    if p.action is not None:
        out["action"] = (
            {"name": p.action.name, "params": dict(p.action.params)} if p.action.params else p.action.name
        )
    if p.subnet is not None:
        out["subnet"] = p.subnet
    if p.final is not None:
        out["final"] = p.final
    return out


def _arcs_data(arcs: list[Arc]) -> list[str] | dict[str, int]:
    if all(a.weight == 1 for a in arcs) and len({a.place for a in arcs}) == len(arcs):
        return [a.place for a in arcs]
    return {a.place: a.weight for a in arcs}


def _transition_data(t: Transition) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if t.name is not None:
        out["name"] = t.name
    for key, arcs in (("in", t.inputs), ("out", t.outputs), ("inhibit", t.inhibitors), ("read", t.reads)):
        if arcs:
            out[key] = _arcs_data(arcs)
    if t.on is not None:
        out["on"] = t.on
    if t.guard is not None:
        out["guard"] = t.guard
    if t.after is not None:
        out["after"] = t.after
    if t.priority:
        out["priority"] = t.priority
    if t.bindings:
        out["set"] = dict(t.bindings)
    return out


class _Dumper(yaml.SafeDumper):
    """Block style for structure; short flow lists for arcs would need per-node control."""


def dump_yaml(net: Net) -> str:
    """Write ``net`` as YAML text that :func:`loads_yaml` reads back as an equal net.

    Subnets are written inline (a subnet read from ``{file: ...}`` is inlined).
    """
    return yaml.dump(
        net_to_data(net), Dumper=_Dumper, sort_keys=False, allow_unicode=True, default_flow_style=False
    )
