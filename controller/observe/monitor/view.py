"""The terminal view of monitored cells (rich): one panel per cell.

:func:`render` turns a :class:`MonitorModel` into a rich renderable; :func:`render_text` gives
the same as plain text (for ``--once`` without ``--json``, docs and tests).
"""

from __future__ import annotations

import io
import json
import time
from typing import Any

from rich.console import Console, Group, RenderableType
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from controller.observe.monitor.model import FT_POINTS, CellModel, MonitorModel

BARS = "▁▂▃▄▅▆▇█"
SPARK_WIDTH = 60
EVENTS_SHOWN = 8
DECISIONS_SHOWN = 4
_LIFECYCLE_STYLE = {"running": "bold green", "paused": "bold yellow", "faulted": "bold red",
                    "done": "cyan", "idle": "dim", "starting": "green", "stopping": "yellow"}


def sparkline(values: list[float], width: int = SPARK_WIDTH) -> str:
    """``values`` as at most ``width`` block characters scaled 0..max; more values than
    ``width`` are grouped in ``width`` consecutive buckets, each shown by its peak (a short
    contact spike stays visible)."""
    vals = list(values)
    if len(vals) > width:
        n = len(vals)
        vals = [max(vals[i * n // width:(i + 1) * n // width]) for i in range(width)]
    if not vals:
        return ""
    top = max(vals)
    if top <= 0:
        return BARS[0] * len(vals)
    return "".join(BARS[min(len(BARS) - 1, int(v / top * (len(BARS) - 1) + 0.5))] for v in vals)


def _short(value: Any, limit: int = 60) -> str:
    text = json.dumps(value, separators=(",", ":"), default=str)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _event_line(e: dict[str, Any]) -> str:
    d = e["data"]
    if e["kind"] == "firing":
        detail = f"{d.get('event') or ''}".strip()
        return f"fired {e['name']}" + (f" on {detail}" if detail else "")
    if e["kind"] == "decision":
        return f"{e['name']}: {d.get('classifier')} -> {d.get('label')} ({d.get('confidence')})"
    if e["kind"] == "skill":
        return f"skill {e['name']} {d.get('what', '')}"
    if e["kind"] == "lifecycle":
        return f"lifecycle {d.get('old')} -> {e['name']}" + (f" ({d['reason']})" if d.get("reason") else "")
    if e["kind"] == "command" and "sender" in d:  # an operator command: who, and whether refused
        who = d["sender"] + (f" ({d['role']})" if d.get("role") else "")
        return f"{e['name']} by {who}" + (f": refused: {d['refused']}" if d.get("refused") else "")
    return f"{e['kind']} {e['name']} {_short(d, 50)}"


def render_cell(cell: CellModel) -> RenderableType:
    """One cell's panel."""
    s = cell.snapshot(events=EVENTS_SHOWN)
    life = s["lifecycle"] or "unknown"
    head = Text()
    if cell.gone:
        ago = time.time() - (cell.gone_wall or time.time())
        head.append(f"GONE ({ago:.0f} s ago; last {life})", style="bold red reverse")
    else:
        head.append(life, style=_LIFECYCLE_STYLE.get(life, ""))
    head.append(f"   net {s['net'] or '-'}   cycle {s['cycle'] if s['cycle'] is not None else '-'}   t {s['t']:.3f} s")
    if s["reason"]:
        head.append(f"   reason: {s['reason']}", style="italic")
    if s["drivers"]:
        head.append("   drivers: " + ", ".join(f"{n}{'' if a else ' (gone)'}" for n, a in s["drivers"].items()))

    marking = Table(title="marking", title_justify="left", expand=True, show_edge=False, box=None)
    marking.add_column("place", style="bold")
    marking.add_column("tokens")
    for place, toks in s["marking"].items():
        shown = ", ".join(_short(t, 40) for t in toks[:3]) + (f" … (+{len(toks) - 3})" if len(toks) > 3 else "")
        marking.add_row(place, f"{len(toks)}: {shown}")
    if not s["marking"]:
        marking.add_row("-", "no tokens")

    skills = Table(title="active skills", title_justify="left", expand=True, show_edge=False, box=None)
    for col in ("place", "skill", "arm", "elapsed"):
        skills.add_column(col)
    for sk in s["active_skills"]:
        skills.add_row(sk["place"], sk["skill"], sk["arm"] or "-", f"{sk['elapsed_s']:.2f} s")
    if not s["active_skills"]:
        skills.add_row("-", "none", "", "")

    events = Table(title="last events", title_justify="left", expand=True, show_edge=False, box=None)
    events.add_column("t", justify="right")
    events.add_column("event")
    for e in s["last_events"]:
        events.add_row(f"{e['t']:.3f}", _event_line(e))

    decisions = Table(title="classifier decisions", title_justify="left", expand=True, show_edge=False, box=None)
    for col in ("t", "transition", "classifier", "label", "confidence"):
        decisions.add_column(col)
    for d in s["decisions"][-DECISIONS_SHOWN:]:
        decisions.add_row(f"{d['t']:.3f}", d["transition"], str(d["classifier"]), str(d["label"]),
                          f"{d['confidence']}")

    ft = Table(title=f"F/T force norm (N), last {FT_POINTS // 100} s", title_justify="left", expand=True, show_edge=False, box=None)
    ft.add_column("sensor")
    ft.add_column("now", justify="right")
    ft.add_column("max", justify="right")
    ft.add_column("history")
    for sensor in cell.sensors():
        hist = cell.force_history(sensor)
        if hist:
            ft.add_row(sensor, f"{hist[-1]:.1f}", f"{max(hist):.1f}", sparkline(hist))

    border = "red" if cell.gone else "blue"
    return Panel(Group(head, marking, skills, decisions, events, ft), title=f"cell {cell.cell_id}",
                 title_align="left", border_style=border)


def render(model: MonitorModel, waiting_for: str = "*") -> RenderableType:
    """Every cell's panel, or a line saying what the monitor waits for."""
    cells = model.cells()
    if not cells:
        return Text(f"waiting for cell {waiting_for!r} on the bus ...", style="dim")
    return Group(*(render_cell(c) for c in cells))


def render_text(model: MonitorModel, width: int = 100, waiting_for: str = "*") -> str:
    """The view as plain text, ``width`` columns wide."""
    out = io.StringIO()
    Console(width=width, file=out, color_system=None).print(render(model, waiting_for))
    return out.getvalue()
