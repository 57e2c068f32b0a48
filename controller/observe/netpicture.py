"""Pictures of a cell's net: the marking replayed from a run log, drawn as SVG or PNG.

:func:`marking_at` rebuilds the marking of one cycle of a recorded run at a time from its
``firing`` records (``consumed``/``produced`` token data, by net instance path), in the
controller's naming (subnet places as ``<subnet place>.<place>``). :func:`write_picture` writes
``.svg`` (:func:`petri.render.render_svg`) or ``.png`` (the same layout drawn with matplotlib).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import petri
from petri.durable import atomic_open, atomic_write_text
from petri.model import Net
from petri.render import TH, TW, R, layout, subnet_lines, token_text, tokens_of, transition_label


class ReplayError(ValueError):
    """The run log does not hold what was asked (no such cycle, no firings)."""


def _prefix(path: str) -> str:
    # "pih_insert" -> "", "pih_insert/s8_adjust" -> "s8_adjust." (Controller.marking_snapshot)
    return "" if "/" not in path else path.split("/", 1)[1].replace("/", ".") + "."


def _subnet_of(net: Net, path: str) -> Net | None:
    """The net running at instance ``path`` (root id, then subnet places)."""
    cur: Net | None = net
    for place in path.split("/")[1:]:
        if cur is None or place not in cur.places or cur.places[place].subnet is None:
            return None
        cur = cur.subnets.get(cur.places[place].subnet or "")
    return cur


def marking_at(net: Net, events: Iterable[Mapping[str, Any]], cycle: int = 0,
               at: float | None = None, *, final_tokens: bool = True) -> tuple[dict[str, list[Any]], int]:
    """The marking of ``cycle`` ``at`` seconds after its start (None: at its end), and how
    many firings were replayed. Raises :class:`ReplayError` if the cycle is not in the log.

    ``final_tokens``: keep the token that reached a final place of the main net (for
    pictures); the engine removes it as the net ends, so the controller's own published
    marking is the replay with ``final_tokens=False``."""
    marking: dict[str, list[Any]] = {}
    started = False
    t0 = 0.0
    fired = 0
    for rec in events:
        kind = rec.get("type")
        if kind == "cycle":
            if started:
                break
            if rec.get("cycle") == cycle:
                started = True
                t0 = float(rec.get("t", 0.0))
                marking = {p.id: [dict(tok) for tok in p.initial] for p in net.places.values() if p.initial}
            continue
        if not started:
            continue
        if kind == "cycle.end":
            break
        if kind != "firing":
            continue
        if at is not None and float(rec.get("t", 0.0)) - t0 > at + 1e-9:
            break
        path = str(rec.get("path", net.id))
        prefix = _prefix(path)
        here = _subnet_of(net, path)
        for place, toks in (rec.get("consumed") or {}).items():
            key = prefix + place
            have = marking.get(key, [])
            for tok in toks if isinstance(toks, list) else []:
                if tok in have:
                    have.remove(tok)
                elif have:
                    have.pop(0)
            if not have:
                marking.pop(key, None)
            # a token leaving a subnet place ends the subnet running there
            if here is not None and place in here.places and here.places[place].subnet:
                for k in [k for k in marking if k.startswith(key + ".")]:
                    del marking[k]
        for place, toks in (rec.get("produced") or {}).items():
            key = prefix + place
            toks = list(toks) if isinstance(toks, list) else []
            marking.setdefault(key, []).extend(toks)
            if here is not None and place in here.places and here.places[place].subnet:
                sub = here.subnets.get(here.places[place].subnet or "")
                if sub is not None:  # its initial tokens carry the entering token's data
                    for sp in sub.places.values():
                        if sp.initial:
                            marking.setdefault(f"{key}.{sp.id}", []).extend(
                                [dict(toks[0]) if toks else {} for _ in sp.initial])
            if here is not None and place in here.places and here.places[place].final:
                # the engine ends a net whose token reaches a final place: a subnet's tokens
                # go (its outcome is the parent's event); the main net's stay only if asked
                if prefix:
                    for k in [k for k in marking if k.startswith(prefix)]:
                        del marking[k]
                elif not final_tokens:
                    marking.pop(key, None)
        fired += 1
    if not started:
        raise ReplayError(f"cycle {cycle} is not in the run log")
    return {k: v for k, v in marking.items() if v}, fired


def write_picture(net: Net, marking: Mapping[str, Any] | None, out: Path, title: str | None = None) -> None:
    """Write ``out`` (.svg or .png) showing ``net`` with ``marking`` (None: initial)."""
    from petri.render import render_svg

    suffix = out.suffix.lower()
    if suffix == ".svg":
        atomic_write_text(out, render_svg(net, marking, title=title))
    elif suffix == ".png":
        _write_png(net, marking, out, title)
    else:
        raise ValueError(f"{out}: the output must end in .svg or .png")


def _write_png(net: Net, marking: Mapping[str, Any] | None, out: Path, title: str | None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, FancyArrowPatch, Rectangle

    if marking is None:
        marking = {p.id: list(p.initial) for p in net.places.values() if p.initial}
    lay = layout(net)
    dpi = 100
    fig = plt.figure(figsize=(lay.width / dpi, (lay.height + 30) / dpi), dpi=dpi)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, lay.width)
    ax.set_ylim(lay.height, -30)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.text(10, -10, title or net.id, fontsize=11, fontweight="bold")
    for place, tid, kind, direction in lay.edges:
        p, t = lay.places[place], lay.transitions[tid]
        a, b = (p, t) if direction == "in" else (t, p)
        color = {"normal": "#444", "read": "#1565c0", "inhibitor": "#c62828"}[kind]
        rad = 0.0 if b[0] > a[0] + 1 else 0.4
        ax.add_patch(FancyArrowPatch(a, b, arrowstyle="-|>" if kind == "normal" else "-", mutation_scale=9,
                                     color=color, lw=0.8, shrinkA=R if a is p else TW / 2,
                                     shrinkB=R if b is p else TW / 2, connectionstyle=f"arc3,rad={rad}",
                                     linestyle="--" if kind == "read" else "-"))
    for tid, (x, y) in lay.transitions.items():
        ax.add_patch(Rectangle((x - TW / 2, y - TH / 2), TW, TH, color="#333"))
        ax.text(x, y - TH / 2 - 4, tid, ha="center", va="bottom", fontsize=7, fontweight="bold")
        for i, line in enumerate(transition_label(net, tid)):
            ax.text(x, y + TH / 2 + 4 + 10 * i, line, ha="center", va="top", fontsize=5.5, color="#555")
    for pid, (x, y) in lay.places.items():
        pl = net.places[pid]
        toks = tokens_of(marking, pid)
        sub = subnet_lines(marking, pid)
        marked = bool(toks) or bool(sub)
        ax.add_patch(Circle((x, y), R, facecolor="#ffd54f" if marked else "white",
                            edgecolor="#e65100" if marked else "#333", lw=2.5 if marked else 1.2,
                            linestyle="--" if pl.subnet else "-"))
        if pl.final:
            ax.add_patch(Circle((x, y), R - 4, fill=False, edgecolor="#333", lw=0.8))
        if toks:
            ax.text(x, y, str(len(toks)), ha="center", va="center", fontsize=9, fontweight="bold")
        ax.text(x, y + R + 3, pid, ha="center", va="top", fontsize=7)
        extra = [f"final: {pl.final}"] if pl.final else []
        extra += [f"subnet: {pl.subnet}"] if pl.subnet else []
        extra += [f"action: {pl.action.name}"] if pl.action else []
        data = token_text(toks)
        for i, line in enumerate([*extra, *([data] if data else []), *sub]):
            ax.text(x, y + R + 13 + 9 * i, line, ha="center", va="top", fontsize=5.5,
                    color="#e65100" if (data and line == data) or line in sub else "#555")
    with atomic_open(out) as fh:  # temp file, fsync, rename: never half a picture
        fig.savefig(fh, format="png", dpi=dpi * 2)
    plt.close(fig)


def load_net_or_cell(path: Path) -> tuple[Net, str]:
    """A net file, or a cell file (its ``nets.main``, subnets confined to the cell's roots);
    returns the net and what it came from. Both are read through the bounded loaders."""
    from controller.cellfile import is_cell_file, load_cell

    if path.suffix.lower() in (".yaml", ".yml") and path.is_file() and is_cell_file(path):
        cell = load_cell(path)
        net_path = cell.resolve(cell.spec.nets.main)
        return petri.load(net_path, roots=cell.roots), f"cell {cell.spec.cell}: {net_path.name}"
    return petri.load(path, explicit=True), path.name
