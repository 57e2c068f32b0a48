"""``cell plot``: the F/T force norms of a recorded run with every firing marked.

Two sources: ``run.mcap``, the run's recording (:mod:`controller.observe.recording`: every F/T sample,
drawn here as the mean of each 10 ms), drawn as lines; and the run log's contact-skill results,
whose ``ft`` is every sensor's newest wrench (concatenated in the cell's sensor order) when the
skill ended, drawn as dots (the only source for a run recorded with ``--no-record``). Cycles
restart the driver clock; they are laid end to end.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from petri.durable import atomic_open


@dataclass
class RunSeries:
    """What :func:`collect` found: per sensor ``(x, force norm)`` points, firings
    ``(x, transition)``, cycle spans ``(x0, x1, cycle, outcome)``."""

    sensors: list[str]
    points: dict[str, list[tuple[float, float]]] = field(default_factory=dict)
    firings: list[tuple[float, str]] = field(default_factory=list)
    cycles: list[tuple[float, float, int, str]] = field(default_factory=list)
    #: the recorded F/T stream (``run.mcap``) per sensor, on the same x axis; {} if none
    stream: dict[str, list[tuple[float, float]]] = field(default_factory=dict)


def sensor_order(run_dir: Path) -> list[str]:
    """The F/T sensor names of the run's cell file (its copy in the run directory)."""
    import yaml

    try:
        data = yaml.safe_load((run_dir / "cell.yaml").read_text(encoding="utf-8"))
        return [str(s["name"]) for s in data["hardware"]["ft_sensors"]]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return []


def collect(events: Iterable[Mapping[str, Any]], sensors: list[str]) -> RunSeries:
    """Lay the run's cycles end to end and gather the points, firings and cycle spans."""
    out = RunSeries(list(sensors))
    offset = 0.0
    start: tuple[float, int] | None = None  # (x of the cycle start, cycle)
    last_x = 0.0
    t0 = 0.0
    for rec in events:
        kind = rec.get("type")
        t = float(rec.get("t", 0.0) or 0.0)
        if kind == "cycle":
            offset = last_x
            t0 = t
            start = (offset, int(rec.get("cycle", 0)))
            continue
        x = offset + (t - t0)
        last_x = max(last_x, x)
        if kind == "firing":
            out.firings.append((x, str(rec.get("name", ""))))
        elif kind == "skill" and isinstance(rec.get("ft"), list):
            ft = rec["ft"]
            n = len(ft) // 6
            names = out.sensors if len(out.sensors) == n else [f"sensor{i}" for i in range(n)]
            out.sensors = names
            for i, name in enumerate(names):
                fx, fy, fz = (float(v) for v in ft[6 * i: 6 * i + 3])
                out.points.setdefault(name, []).append((x, math.sqrt(fx * fx + fy * fy + fz * fz)))
        elif kind == "cycle.end" and start is not None:
            out.cycles.append((start[0], x, start[1], str(rec.get("outcome", ""))))
            start = None
    return out


def add_stream(series: RunSeries, events: list[Mapping[str, Any]], rows: Iterable[Mapping[str, Any]]) -> None:
    """Put the recorded F/T stream (:func:`recorded_rows`) on the same x axis as ``series``:
    a row belongs to the cycle whose wall-time window holds it, at its driver time since the
    cycle's start; rows between cycles (resets) are left out."""
    windows = []  # (wall0, wall1, t0, t1, x0)
    start: Mapping[str, Any] | None = None
    spans = iter(series.cycles)
    for rec in events:
        if rec.get("type") == "cycle":
            start = rec
        elif rec.get("type") == "cycle.end" and start is not None:
            span = next(spans, None)
            if span is None:
                break
            windows.append((float(start["wall"]), float(rec["wall"]), float(start["t"]), float(rec["t"]), span[0]))
            start = None
    stream: dict[str, list[tuple[float, float]]] = {}
    for row in rows:
        wall, t = float(row["wall"]), float(row["t"])
        for w0, w1, t0, t1, x0 in windows:
            if w0 <= wall <= w1 and t0 - 1e-6 <= t <= t1 + 1e-6:
                fx, fy, fz = (float(v) for v in row["mean"][:3])
                stream.setdefault(str(row["sensor"]), []).append((x0 + t - t0, math.sqrt(fx * fx + fy * fy + fz * fz)))
                break
    series.stream = {k: sorted(v) for k, v in stream.items()}


def recorded_rows(run_dir: Path, every: int = 10) -> list[dict[str, Any]]:
    """The run recording's F/T samples as the mean of each ``every`` samples: rows of ``wall``
    (s), ``t`` (driver clock, s), ``sensor`` and ``mean`` (fx, fy, fz, tx, ty, tz); [] if the
    run has no recording."""
    from controller.observe.recording.reader import ft_streams
    from controller.observe.recording.recorder import FILENAME

    path = Path(run_dir) / FILENAME
    if not path.is_file():
        return []
    rows = []
    for sensor, s in ft_streams(path).items():
        for i in range(0, len(s.t), every):
            j = min(i + every, len(s.t))
            rows.append({"wall": float(s.log_ns[j - 1]) / 1e9, "t": float(s.t[j - 1]), "sensor": sensor,
                         "mean": s.wrench[i:j].mean(axis=0).tolist()})
    return rows


def plot_run(run_dir: Path, out: Path) -> RunSeries:
    """Write the plot of ``run_dir`` to ``out`` (.png, .svg or .pdf); return the data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from controller.runlog import read_events

    events = list(read_events(run_dir))
    series = collect(events, sensor_order(run_dir))
    add_stream(series, events, recorded_rows(run_dir))
    fig, ax = plt.subplots(figsize=(14, 5), dpi=110)
    for i, (x0, x1, cycle, outcome) in enumerate(series.cycles):
        ax.axvspan(x0, x1, color="#e8f5e9" if outcome == "success" else "#ffebee", alpha=0.6 if i % 2 else 0.35, lw=0)
        ax.text((x0 + x1) / 2, 1.0, f"cycle {cycle}: {outcome}", transform=ax.get_xaxis_transform(),
                ha="center", va="bottom", fontsize=8)
    for name, pts in sorted(series.stream.items()):
        ax.plot([p[0] for p in pts], [p[1] for p in pts], lw=0.7, label=f"{name} |F| (run.mcap, 10 ms means)")
    for name in series.sensors:
        pts = series.points.get(name, [])
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", ms=3, lw=0 if series.stream else 1,
                    label=f"{name} |F| at skill end")
    for x, name in series.firings:
        ax.axvline(x, color="#9e9e9e", lw=0.6, ls=":")
        ax.text(x, 0.98, name, rotation=90, transform=ax.get_xaxis_transform(), ha="right", va="top",
                fontsize=6, color="#424242")
    ax.set_xlabel("driver time, cycles end to end (s)")
    ax.set_ylabel("force norm (N)")
    ax.set_title(f"run {run_dir.name}: {len(series.firings)} firings", pad=16)
    if any(series.points.values()):
        ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    with atomic_open(out) as fh:  # temp file, fsync, rename: never half a picture
        fig.savefig(fh, format=Path(out).suffix[1:] or None)
    plt.close(fig)
    return series
