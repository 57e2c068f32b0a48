"""Pictures of a net and a marking: a layered layout and an SVG writer (no dependencies).

:func:`layout` places the nodes in columns by their distance from the initially marked places
(a breadth-first layering, then one barycentre pass to reduce crossings); :func:`render_svg`
draws it with a marking: places holding tokens are highlighted with their count and the data
of their first token, transitions carry their trigger (``on``), timeout and guard. A marking
may name the places of a running subnet as ``<subnet place>.<place>`` (as the controller
does): they are listed under the subnet's place.
"""

from __future__ import annotations

import json
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any
from xml.sax.saxutils import escape

from petri.model import Net

DX = 170.0  #: column spacing
DY = 95.0  #: row spacing
R = 18.0  #: place radius
TW, TH = 10.0, 38.0  #: transition bar size
MARGIN = 70.0
LABEL_CHARS = 34

Marking = Mapping[str, Any]
"""place -> tokens (a list of token data) or a token count."""


@dataclass
class Layout:
    """Node positions (centre x, y), edges ``(place, transition, kind, direction)``, size."""

    places: dict[str, tuple[float, float]] = field(default_factory=dict)
    transitions: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: (place, transition, kind, "in" | "out"); kind: normal, read, inhibitor
    edges: list[tuple[str, str, str, str]] = field(default_factory=list)
    width: float = 0.0
    height: float = 0.0


def layout(net: Net) -> Layout:
    """Columns by breadth-first distance from the initially marked places; final places
    (outcomes) last."""
    succ: dict[str, list[str]] = {}
    pred: dict[str, list[str]] = {}
    edges: list[tuple[str, str, str, str]] = []
    nodes = [f"p:{p}" for p in net.places] + [f"t:{t}" for t in net.transitions]
    for tid, t in net.transitions.items():
        for kind, arcs, direction in (("normal", t.inputs, "in"), ("read", t.reads, "in"),
                                      ("inhibitor", t.inhibitors, "in"), ("normal", t.outputs, "out")):
            for a in arcs:
                edges.append((a.place, tid, kind, direction))
                src, dst = (f"p:{a.place}", f"t:{tid}") if direction == "in" else (f"t:{tid}", f"p:{a.place}")
                if kind == "normal":
                    succ.setdefault(src, []).append(dst)
                    pred.setdefault(dst, []).append(src)
    level: dict[str, int] = {}
    starts = [f"p:{p.id}" for p in net.places.values() if p.initial] or nodes[:1]
    pending = deque((s, 0) for s in starts)
    while True:
        while pending:
            node, lv = pending.popleft()
            if node in level:
                continue
            level[node] = lv
            for nxt in succ.get(node, ()):
                if nxt not in level:
                    pending.append((nxt, lv + 1))
        rest = [n for n in nodes if n not in level]
        if not rest:
            break
        # an unreached node: one column after its placed predecessors (or a new column)
        n = rest[0]
        lv = max((level[p] + 1 for p in pred.get(n, ()) if p in level), default=max(level.values(), default=-1) + 1)
        pending.append((n, lv))
    # outcomes in one last column: failure arcs then run forward instead of back across
    finals = [f"p:{p.id}" for p in net.places.values() if p.final]
    others = [lv for n, lv in level.items() if n not in finals]
    if finals and others:
        for n in finals:
            level[n] = max(others) + 1
    columns: dict[int, list[str]] = {}
    for n in nodes:
        columns.setdefault(level[n], []).append(n)
    row: dict[str, float] = {}
    for lv in sorted(columns):
        col = columns[lv]
        if lv > 0:
            def bary(n: str, col: list[str] = col) -> float:
                ps = [row[p] for p in pred.get(n, ()) if p in row]
                return sum(ps) / len(ps) if ps else float(col.index(n))
            col.sort(key=bary)
        for i, n in enumerate(col):
            row[n] = float(i)
    tallest = max(len(c) for c in columns.values())
    out = Layout(edges=edges)
    for lv, col in columns.items():
        offset = (tallest - len(col)) / 2.0
        for i, n in enumerate(col):
            x, y = MARGIN + lv * DX, MARGIN + (i + offset) * DY
            (out.places if n.startswith("p:") else out.transitions)[n[2:]] = (x, y)
    out.width = 2 * MARGIN + (max(columns) * DX if columns else 0) + 60
    out.height = 2 * MARGIN + (tallest - 1) * DY + 40
    return out


def tokens_of(marking: Marking | None, place: str) -> list[Any]:
    """The tokens of ``place`` in ``marking`` (counts become black tokens ``{}``)."""
    if not marking or place not in marking:
        return []
    value = marking[place]
    return [{}] * int(value) if isinstance(value, int) else list(value)


def _clip(text: str, n: int = LABEL_CHARS) -> str:
    return text if len(text) <= n else text[: n - 1] + "…"


def transition_label(net: Net, tid: str) -> list[str]:
    """The lines under a transition: trigger/timeout, then the guard."""
    t = net.transitions[tid]
    lines = []
    trigger = " ".join(x for x in ((f"on {t.on}" if t.on else ""), (f"after {t.after:g} s" if t.after is not None else "")) if x)
    if trigger:
        lines.append(trigger)
    if t.guard:
        lines.append(f"[{t.guard}]")
    return [_clip(s) for s in lines]


def token_text(tokens: list[Any]) -> str:
    """A short text of a place's first token's data (empty for black tokens)."""
    if not tokens or tokens[0] in ({}, None):
        return ""
    return _clip(json.dumps(tokens[0], separators=(",", ":"), sort_keys=True), 30)


def subnet_lines(marking: Marking | None, place: str) -> list[str]:
    """``<sub place>: n`` for every marked place of the subnet running in ``place``."""
    if not marking:
        return []
    prefix = place + "."
    return [f"{k[len(prefix):]}: {len(tokens_of(marking, k))}" for k in marking if k.startswith(prefix) and tokens_of(marking, k)]


def render_svg(net: Net, marking: Marking | None = None, *, title: str | None = None) -> str:
    """The net as an SVG document, with ``marking`` (default: the initial marking)."""
    if marking is None:
        marking = {p.id: list(p.initial) for p in net.places.values() if p.initial}
    lay = layout(net)
    top = 30.0
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{lay.width:.0f}" height="{lay.height + top:.0f}" '
        f'viewBox="0 {-top:.0f} {lay.width:.0f} {lay.height + top:.0f}" font-family="sans-serif" font-size="11">',
        '<defs><marker id="arrow" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="7" markerHeight="7" '
        'orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" fill="#444"/></marker></defs>',
        f'<rect x="0" y="{-top:.0f}" width="100%" height="100%" fill="white"/>',
        f'<text x="10" y="-10" font-size="14" font-weight="bold">{escape(title or net.id)}</text>',
    ]
    for place, tid, kind, direction in lay.edges:
        (px, py), (tx, ty) = lay.places[place], lay.transitions[tid]
        a, b = ((px, py), (tx, ty)) if direction == "in" else ((tx, ty), (px, py))
        parts.append(_edge(a, b, a == (px, py), kind))
    for tid, (x, y) in lay.transitions.items():
        parts.append(f'<rect x="{x - TW / 2:.1f}" y="{y - TH / 2:.1f}" width="{TW}" height="{TH}" fill="#333"/>')
        parts.append(f'<text x="{x:.1f}" y="{y - TH / 2 - 5:.1f}" text-anchor="middle" font-weight="bold">{escape(tid)}</text>')
        for i, line in enumerate(transition_label(net, tid)):
            parts.append(f'<text x="{x:.1f}" y="{y + TH / 2 + 12 + 11 * i:.1f}" text-anchor="middle" fill="#555" font-size="9">{escape(line)}</text>')
    for pid, (x, y) in lay.places.items():
        p = net.places[pid]
        toks = tokens_of(marking, pid)
        sub = subnet_lines(marking, pid)
        marked = bool(toks) or bool(sub)
        fill, stroke, sw = ("#ffd54f", "#e65100", 3) if marked else ("white", "#333", 1.5)
        dash = ' stroke-dasharray="4,3"' if p.subnet else ""
        parts.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="{R}" fill="{fill}" stroke="{stroke}" stroke-width="{sw}"{dash}/>')
        if p.final:
            parts.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="{R - 4}" fill="none" stroke="{stroke}" stroke-width="1.2"/>')
        if toks:
            parts.append(f'<text x="{x:.1f}" y="{y + 4:.1f}" text-anchor="middle" font-weight="bold" font-size="13">{len(toks)}</text>')
        parts.append(f'<text x="{x:.1f}" y="{y + R + 13:.1f}" text-anchor="middle">{escape(pid)}</text>')
        extra = []
        if p.final:
            extra.append(f"final: {p.final}")
        if p.subnet:
            extra.append(f"subnet: {p.subnet}")
        if p.action:
            extra.append(f"action: {p.action.name}")
        data = token_text(toks)
        lines = [*extra, *( [data] if data else []), *sub]
        for i, line in enumerate(lines):
            color = "#e65100" if (line == data and data) or line in sub else "#555"
            parts.append(f'<text x="{x:.1f}" y="{y + R + 25 + 11 * i:.1f}" text-anchor="middle" fill="{color}" font-size="9">{escape(_clip(line, 30))}</text>')
    parts.append("</svg>")
    return "\n".join(parts) + "\n"


def _edge(a: tuple[float, float], b: tuple[float, float], from_place: bool, kind: str) -> str:
    (ax, ay), (bx, by) = a, b
    # leave/enter at the node's border: a circle of radius R, a bar half TW wide
    ra, rb = (R, TW / 2) if from_place else (TW / 2, R)
    style = {"normal": 'stroke="#444"', "read": 'stroke="#1565c0" stroke-dasharray="5,3"',
             "inhibitor": 'stroke="#c62828"'}[kind]
    end = ' marker-end="url(#arrow)"' if kind == "normal" else ""
    if bx > ax + 1:  # forward: a straight line
        dx, dy = bx - ax, by - ay
        d = max((dx * dx + dy * dy) ** 0.5, 1e-9)
        x1, y1, x2, y2 = ax + dx / d * ra, ay + dy / d * ra, bx - dx / d * rb, by - dy / d * rb
        line = f'<line x1="{x1:.1f}" y1="{y1:.1f}" x2="{x2:.1f}" y2="{y2:.1f}" {style} fill="none"{end}/>'
    else:  # backward or same column: a curve below
        cy = max(ay, by) + DY * 0.6
        line = (f'<path d="M{ax:.1f},{ay + ra:.1f} Q{(ax + bx) / 2:.1f},{cy:.1f} {bx:.1f},{by + rb:.1f}" '
                f'{style} fill="none"{end}/>')
    return line
