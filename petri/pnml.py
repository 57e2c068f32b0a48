"""PNML import and export of place/transition nets (grammar ``ptnet``, PNML 2009).

Reads places (ids, names, initial markings), transitions (ids, names) and arcs (weights from
``inscription``), across nested pages; ``graphics`` and other tools' ``toolspecific`` elements
are skipped. The parser is expat with DOCTYPE and entity declarations refused, so a file can
neither fetch external resources nor expand entities; every problem is a
:class:`~petri.errors.NetError` with file, line and column.

petricell's own extensions of the P/T grammar (inhibitor and read arcs, place capacities, final
places) are written in ``<toolspecific tool="petricell">`` elements and read back from them;
guards, events, timeouts, actions and token data are not part of PNML and are not written.
"""

from __future__ import annotations

import gzip
import io
import os
import re
import zlib
from dataclasses import dataclass, field
from xml.parsers import expat
from xml.sax.saxutils import escape, quoteattr

from petri import limits
from petri.durable import atomic_write_bytes
from petri.errors import NetError
from petri.model import Arc, ArcKind, Net, Place, SourcePos, Transition

PNML_NS = "http://www.pnml.org/version-2009/grammar/pnml"
PTNET_TYPE = "http://www.pnml.org/version-2009/grammar/ptnet"
TOOL = "petricell"
TOOL_VERSION = "1"

_INT = re.compile(r"\s*[+]?\d+\s*")
#: the model keeps one dict per token, so an initial marking is kept to a sane size (the
#: default of petri.limits' ``TOKENS``, all places together)
MAX_INITIAL_TOKENS = limits.DEFAULTS["TOKENS"]
MAX_WEIGHT = 2**31 - 1


@dataclass
class _Element:
    """An XML element with the position it starts at (namespaces stripped from tags)."""

    tag: str
    attrs: dict[str, str]
    pos: SourcePos
    children: list[_Element] = field(default_factory=list)
    text_parts: list[str] = field(default_factory=list)

    @property
    def text(self) -> str:
        return "".join(self.text_parts)

    def child(self, tag: str) -> _Element | None:
        for c in self.children:
            if c.tag == tag:
                return c
        return None


def _local(name: str) -> str:
    # expat with namespace processing reports "uri tag"; keep the tag.
    return name.rsplit(" ", 1)[-1]


def _parse_xml(data: bytes, source: str) -> _Element:
    parser = expat.ParserCreate(namespace_separator=" ")
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    stack: list[_Element] = []
    root: list[_Element] = []

    def here() -> SourcePos:
        return SourcePos(source, parser.CurrentLineNumber, parser.CurrentColumnNumber + 1)

    def refuse_doctype(*_args: object) -> None:
        raise NetError("DOCTYPE declarations are not accepted in PNML", here())

    def refuse_entity(*_args: object) -> None:
        raise NetError("entity declarations are not accepted in PNML", here())

    max_depth = limits.limit("PNML_DEPTH")

    def start(name: str, attrs: dict[str, str]) -> None:
        if len(stack) >= max_depth:  # nested pages are walked recursively
            raise NetError(f"elements nested deeper than {max_depth} levels", here())
        el = _Element(_local(name), {_local(k): v for k, v in attrs.items()}, here())
        if stack:
            stack[-1].children.append(el)
        else:
            root.append(el)
        stack.append(el)

    def end(_name: str) -> None:
        stack.pop()

    def chars(data: str) -> None:
        if stack:
            stack[-1].text_parts.append(data)

    parser.StartDoctypeDeclHandler = refuse_doctype
    parser.EntityDeclHandler = refuse_entity
    parser.UnparsedEntityDeclHandler = refuse_entity
    parser.ExternalEntityRefHandler = refuse_entity
    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    try:
        parser.Parse(data, True)
    except expat.ExpatError as exc:
        msg = expat.ErrorString(exc.code)
        raise NetError(f"not well-formed XML: {msg}", SourcePos(source, exc.lineno, exc.offset + 1)) from None
    if not root:
        raise NetError("empty PNML document", None, file=source)
    return root[0]


def _text_of(el: _Element | None) -> str | None:
    """The ``<text>`` content of a label element (``name``, ``initialMarking``...)."""
    if el is None:
        return None
    t = el.child("text")
    return t.text if t is not None else None


def _count(el: _Element | None, what: str, budget: list[int]) -> int:
    """A non-negative integer label (initial marking), 0 when absent; at most ``budget[0]``
    (the tokens the net may still hold), which it lowers."""
    if el is None:
        return 0
    raw = _text_of(el)
    if raw is None or not raw.strip():
        return 0
    if not _INT.fullmatch(raw):
        raise NetError(f"{what} must be a non-negative integer, got {raw.strip()!r}", el.pos)
    if int(raw) > budget[0]:
        total = limits.limit("TOKENS")
        raise NetError(f"{what} {int(raw)} is above the supported {total:,} tokens (all places together; "
                       "PETRICELL_LIMIT_TOKENS)", el.pos)
    budget[0] -= int(raw)
    return int(raw)


def _positive(el: _Element, raw: str, what: str) -> int:
    if not _INT.fullmatch(raw) or int(raw) < 1:
        raise NetError(f"{what} must be a positive integer, got {raw.strip()!r}", el.pos)
    if int(raw) > MAX_WEIGHT:
        raise NetError(f"{what} {int(raw)} is above the supported {MAX_WEIGHT}", el.pos)
    return int(raw)


def _own_tool(el: _Element) -> dict[str, str]:
    """Attributes of petricell's ``toolspecific`` child, if any (others are skipped)."""
    for c in el.children:
        if c.tag == "toolspecific" and c.attrs.get("tool") == TOOL:
            for d in c.children:
                return dict(d.attrs, _tag=d.tag)
    return {}


def _build(root: _Element, source: str) -> Net:
    if root.tag != "pnml":
        raise NetError(f"root element is <{root.tag}>, expected <pnml>", root.pos)
    nets = [c for c in root.children if c.tag == "net"]
    if not nets:
        raise NetError("no <net> element in PNML document", root.pos)
    if len(nets) > 1:
        raise NetError(f"{len(nets)} <net> elements: only one net per file is supported", nets[1].pos)
    net_el = nets[0]
    net_type = net_el.attrs.get("type", "")
    if net_type and not net_type.rstrip("/#").endswith("ptnet"):
        raise NetError(f"net type {net_type!r} is not supported (only P/T nets, grammar ptnet)", net_el.pos)
    net_id = net_el.attrs.get("id")
    if not net_id:
        raise NetError("<net> has no id", net_el.pos)
    net = Net(id=net_id, source=source, pos=net_el.pos)
    arcs: list[_Element] = []
    ids: dict[str, SourcePos] = {}
    budget = [limits.limit("TOKENS")]

    def take_id(el: _Element) -> str:
        ident = el.attrs.get("id")
        if not ident:
            raise NetError(f"<{el.tag}> has no id", el.pos)
        if ident in ids:
            raise NetError(f"duplicate id {ident!r} (first at line {ids[ident].line})", el.pos)
        ids[ident] = el.pos
        return ident

    def walk(container: _Element) -> None:
        for el in container.children:
            if el.tag == "page":
                take_id(el)
                walk(el)
            elif el.tag == "place":
                pid = take_id(el)
                tool = _own_tool(el)
                cap = tool.get("capacity")
                net.places[pid] = Place(
                    id=pid,
                    name=_text_of(el.child("name")),
                    initial=[{} for _ in range(_count(el.child("initialMarking"), "initial marking", budget))],
                    capacity=_positive(el, cap, "capacity") if cap is not None else None,
                    final=tool.get("final"),
                    pos=el.pos,
                )
            elif el.tag == "transition":
                tid = take_id(el)
                net.transitions[tid] = Transition(id=tid, name=_text_of(el.child("name")), pos=el.pos)
            elif el.tag == "arc":
                take_id(el)
                arcs.append(el)
            elif el.tag in ("referencePlace", "referenceTransition"):
                raise NetError(f"<{el.tag}> is not supported (flatten the pages first)", el.pos)
            # name, graphics, toolspecific and unknown labels of the net/page: skipped

    walk(net_el)
    for el in arcs:
        src, dst = el.attrs.get("source"), el.attrs.get("target")
        if not src or not dst:
            raise NetError("<arc> needs both source and target", el.pos)
        insc = _text_of(el.child("inscription"))
        weight = 1 if insc is None or not insc.strip() else _positive(el, insc, "arc inscription")
        kind_name = _own_tool(el).get("kind", ArcKind.NORMAL.value)
        try:
            kind = ArcKind(kind_name)
        except ValueError:
            raise NetError(f"unknown arc kind {kind_name!r}", el.pos) from None
        if src in net.places and dst in net.transitions:
            t = net.transitions[dst]
            arc = Arc(place=src, weight=weight, kind=kind, pos=el.pos)
            {ArcKind.NORMAL: t.inputs, ArcKind.INHIBITOR: t.inhibitors, ArcKind.READ: t.reads}[kind].append(arc)
        elif src in net.transitions and dst in net.places:
            if kind is not ArcKind.NORMAL:
                raise NetError(f"a {kind.value} arc must go from a place to a transition", el.pos)
            net.transitions[src].outputs.append(Arc(place=dst, weight=weight, pos=el.pos))
        else:
            for end_id in (src, dst):
                if end_id not in net.places and end_id not in net.transitions:
                    raise NetError(f"arc refers to unknown node {end_id!r}", el.pos)
            raise NetError(f"arc {src!r} -> {dst!r} must join a place and a transition", el.pos)
    return net


def loads_pnml(data: str | bytes, source: str = "<pnml>") -> Net:
    """Parse PNML text (str or bytes) into a :class:`~petri.model.Net`.

    ``source`` names the input in error positions. Raises :class:`~petri.errors.NetError`.
    """
    raw = data.encode("utf-8") if isinstance(data, str) else data
    if isinstance(data, str) and raw.lstrip().startswith(b"<?xml"):
        # the declaration may name another encoding; the text is already decoded
        raw = re.sub(rb"^\s*<\?xml[^>]*\?>", b'<?xml version="1.0" encoding="utf-8"?>', raw, count=1)
    return _build(_parse_xml(raw, source), source)


def load_pnml(path: str | os.PathLike[str], explicit: bool = False) -> Net:
    """Load a PNML file (``.pnml``, or gzip-compressed ``.pnml.gz``) into a Net.

    The file, and its content once decompressed, is read up to ``PNML_BYTES``
    (:mod:`petri.limits`), a regular file unless ``explicit`` (named on the command line).
    Raises :class:`~petri.errors.NetError` naming the file (and line) for unreadable input.
    """
    source = str(path)
    max_bytes = limits.limit("PNML_BYTES")
    try:
        data = limits.read_bounded(path, max_bytes, "the file", explicit)
    except limits.LimitError as exc:
        raise NetError(exc.message, None, file=source) from None
    except OSError as exc:
        raise NetError(f"cannot read: {exc.strerror or type(exc).__name__}", None, file=source) from None
    if data[:2] == b"\x1f\x8b":
        try:
            with gzip.GzipFile(fileobj=io.BytesIO(data)) as gz:
                data = gz.read(max_bytes + 1)  # a gzip bomb stops here, not in memory
        except (OSError, EOFError, zlib.error) as exc:
            raise NetError(f"bad gzip data: {exc}", None, file=source) from None
        if len(data) > max_bytes:
            raise NetError(f"decompresses to more than the limit of {max_bytes:,} bytes", None, file=source)
    elif source.endswith(".gz"):
        raise NetError("not gzip data, though the name ends in .gz", None, file=source)
    return loads_pnml(data, source)


_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")


def _xml_safe(text: str) -> str:
    if _NOT_XML.search(text):
        raise ValueError(f"{text!r} holds characters XML 1.0 cannot represent")
    return text


def _attr(text: str) -> str:
    return quoteattr(_xml_safe(text))


def _label(tag: str, text: str, indent: str) -> str:
    return f"{indent}<{tag}><text>{escape(_xml_safe(text), {chr(13): '&#13;'})}</text></{tag}>\n"


def dump_pnml(net: Net) -> str:
    """The net as PNML text (grammar ptnet), with petricell extensions as toolspecific.

    Raises ValueError for ids or names with characters XML cannot hold (control characters).
    """
    out = [
        '<?xml version="1.0" encoding="utf-8"?>\n',
        f'<pnml xmlns="{PNML_NS}">\n',
        f"  <net id={_attr(net.id)} type={_attr(PTNET_TYPE)}>\n",
        f"    <page id={_attr(_page_id(net))}>\n",
    ]
    ind = "      "
    for p in net.places.values():
        out.append(f"{ind}<place id={_attr(p.id)}>\n")
        if p.name is not None:
            out.append(_label("name", p.name, ind + "  "))
        if p.initial:
            out.append(_label("initialMarking", str(len(p.initial)), ind + "  "))
        ext = {}
        if p.capacity is not None:
            ext["capacity"] = str(p.capacity)
        if p.final is not None:
            ext["final"] = p.final
        if ext:
            out.append(_toolspecific("place", ext, ind + "  "))
        out.append(f"{ind}</place>\n")
    for t in net.transitions.values():
        out.append(f"{ind}<transition id={_attr(t.id)}>\n")
        if t.name is not None:
            out.append(_label("name", t.name, ind + "  "))
        out.append(f"{ind}</transition>\n")
    used = set(net.places) | set(net.transitions) | {_page_id(net)}
    n = 0
    for t in net.transitions.values():
        ends = [(a, a.place, t.id) for a in (*t.inputs, *t.inhibitors, *t.reads)]
        ends += [(a, t.id, a.place) for a in t.outputs]
        for arc, src, dst in ends:
            n += 1
            aid = f"a{n}"
            while aid in used:
                n += 1
                aid = f"a{n}"
            used.add(aid)
            out.append(f"{ind}<arc id={_attr(aid)} source={_attr(src)} target={_attr(dst)}>\n")
            if arc.weight != 1:
                out.append(_label("inscription", str(arc.weight), ind + "  "))
            if arc.kind is not ArcKind.NORMAL:
                out.append(_toolspecific("arc", {"kind": arc.kind.value}, ind + "  "))
            out.append(f"{ind}</arc>\n")
    out.append("    </page>\n  </net>\n</pnml>\n")
    return "".join(out)


def _page_id(net: Net) -> str:
    base = f"{net.id}-page"
    while base in net.places or base in net.transitions:
        base += "_"
    return base


def _toolspecific(tag: str, attrs: dict[str, str], indent: str) -> str:
    body = " ".join(f"{k}={_attr(v)}" for k, v in attrs.items())
    return (
        f"{indent}<toolspecific tool={_attr(TOOL)} version={_attr(TOOL_VERSION)}>"
        f"<{tag} {body}/></toolspecific>\n"
    )


def save_pnml(net: Net, path: str | os.PathLike[str]) -> None:
    """Write the net as PNML to ``path`` (gzip-compressed when the name ends in ``.gz``)."""
    text = dump_pnml(net).encode("utf-8")
    if str(path).endswith(".gz"):
        text = gzip.compress(text, mtime=0)
    atomic_write_bytes(path, text)  # temp file, fsync, rename: never half a file
