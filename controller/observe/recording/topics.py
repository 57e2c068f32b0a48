"""The Foxglove topics of a cell: their JSON schemas, and bus messages turned into their rows.

One topic per stream, the same for an MCAP recording (:mod:`controller.observe.recording.recorder`) and
the live Foxglove bridge (:mod:`controller.observe.recording.bridge`), so a layout made on a recording
works on a live cell:

==============================  ===========================================  ============
topic                           one message per                              bus key
==============================  ===========================================  ============
``/ft/<sensor>``                F/T sample (1 kHz): force, torque, norm       hw/ft/*/wrench
``/arm/<arm>/state``            arm state (100 Hz): pose, target, status      hw/arm/*/state
``/sim/truth``                  sim ground truth: depth, contact, inserted    sim/truth
``/ctl/state``                  lifecycle change                              ctl/state
``/ctl/marking``                marking (after each tick's firings)           ctl/marking
``/ctl/skills``                 change of the running skills                  ctl/skills
``/ctl/events``                 controller event (firing, decision, ...)      ctl/events
``/ctl/decisions``              classifier decision: label and confidence     ctl/events
==============================  ===========================================  ============

Every message carries ``t``, the driver clock of the cell (s); the MCAP log time is the wall
clock when it was received. ``/ctl/marking.active`` and ``/ctl/state.lifecycle`` are strings
for Foxglove's State Transitions panel; ``/ft/<sensor>.force_norm`` and the components for
its Plot panel.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bus.messages import (
    ActiveSkills,
    ArmState,
    Event,
    GroundTruth,
    Marking,
    WrenchBatch,
)

SCHEMA_PREFIX = "petricell."

_NUMBER = {"type": "number"}
_XYZ = {"type": "object", "properties": {"x": _NUMBER, "y": _NUMBER, "z": _NUMBER}}
_QUAT = {"type": "object", "properties": {"x": _NUMBER, "y": _NUMBER, "z": _NUMBER, "w": _NUMBER}}
_POSE = {"type": "object", "properties": {"position": _XYZ, "orientation": _QUAT}}
_T = {"type": "number", "description": "driver clock of the cell (s)"}


def _schema(title: str, description: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {"title": SCHEMA_PREFIX + title, "description": description, "type": "object",
            "properties": properties}


FT_SAMPLE = _schema("FtSample", "one F/T sample, tared, sensor frame (N, Nm)", {
    "t": _T,
    "seq": {"type": "integer", "description": "the bus batch the sample came in (ft.wrench seq)"},
    "force": _XYZ, "torque": _XYZ,
    "force_norm": {"type": "number", "description": "|(fx, fy, fz)| (N)"},
})
ARM_STATE = _schema("ArmState", "measured TCP pose and the impedance target, world frame (m)", {
    "t": _T, "status": {"type": "string"}, "gripper": {"type": "string"},
    "cmd_id": {"type": "integer"}, "pose": _POSE, "target": _POSE,
    "gripper_width": _NUMBER,
})
TRUTH = _schema("GroundTruth", "what really happens in the sim", {
    "t": _T, "cycle": {"type": "integer"}, "insertion_depth_m": _NUMBER,
    "inserted": {"type": "boolean"}, "contact": {"type": "string"}, "primitive": {"type": "string"},
    "injection": {"type": "object"},
})
CTL_STATE = _schema("ControllerState", "the controller's lifecycle", {
    "t": _T, "seq": {"type": "integer"}, "lifecycle": {"type": "string"}, "net": {"type": "string"},
    "cycle": {"type": "integer"}, "reason": {"type": ["string", "null"]},
})
MARKING = _schema("Marking", "places holding tokens, with their tokens", {
    "t": _T, "seq": {"type": "integer"},
    "places": {"type": "object", "additionalProperties": {"type": "array"}},
    "active": {"type": "string", "description": "the marked places, sorted, comma-separated"},
})
SKILLS = _schema("ActiveSkills", "the skills running now", {
    "t": _T, "seq": {"type": "integer"},
    "skills": {"type": "array", "items": {"type": "object"}},
    "active": {"type": "string", "description": "the running skills, comma-separated"},
})
EVENT = _schema("Event", "a controller event (docs/protocol.md section 9)", {
    "t": _T, "seq": {"type": "integer"}, "kind": {"type": "string"}, "name": {"type": "string"},
    "data": {"type": "object"},
})
DECISION = _schema("Decision", "a classifier's decision of a guard", {
    "t": _T, "transition": {"type": "string"}, "classifier": {"type": "string"},
    "label": {"type": "string"}, "confidence": {"type": ["number", "null"]},
})

def ft_topic(sensor: str) -> str:
    """The topic of one F/T sensor."""
    return f"/ft/{sensor}"


def arm_topic(arm: str) -> str:
    """The topic of one arm's state."""
    return f"/arm/{arm}/state"


def _xyz(v: Any) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _pose(p: Any) -> dict[str, Any]:
    return {"position": _xyz(p[:3]),
            "orientation": {"x": float(p[3]), "y": float(p[4]), "z": float(p[5]), "w": float(p[6])}}


_FT_ROW = ('{"t":%.6f,"seq":%d,"force":{"x":%.5f,"y":%.5f,"z":%.5f},'
           '"torque":{"x":%.5f,"y":%.5f,"z":%.5f},"force_norm":%.5f}')


def ft_json(msg: WrenchBatch) -> list[bytes]:
    """One ``/ft/<sensor>`` message (JSON) per sample of a batch: the recorder's hot path (a
    format string per sample is several times cheaper than building and dumping a dict, and
    plain floats beat numpy for the few rows of a batch). 0.01 mN, 0.01 mNm and 1 us: far below
    the sensor's noise, and short rows compress well. The bus has checked every value finite,
    so the text is always valid JSON."""
    seq = msg.seq
    sqrt = math.sqrt
    return [(_FT_ROW % (t, seq, fx, fy, fz, tx, ty, tz, sqrt(fx * fx + fy * fy + fz * fz))).encode()
            for t, (fx, fy, fz, tx, ty, tz) in zip(msg.t.tolist(), msg.wrench.tolist(), strict=True)]


def batch_of(rows: list[dict[str, Any]]) -> WrenchBatch:
    """The bus batch of the decoded rows :func:`ft_json` made of one (for replay)."""
    t = np.array([r["t"] for r in rows], dtype=float)
    w = np.array([[r["force"]["x"], r["force"]["y"], r["force"]["z"],
                   r["torque"]["x"], r["torque"]["y"], r["torque"]["z"]] for r in rows], dtype=float)
    return WrenchBatch(seq=int(rows[0]["seq"]), t=t, wrench=w.reshape(len(rows), 6))


def arm_row(msg: ArmState) -> dict[str, Any]:
    """The row of an arm state (joints left out: the pose is what a person plots)."""
    return {"t": msg.t, "status": msg.status, "gripper": msg.gripper, "cmd_id": msg.cmd_id,
            "pose": _pose(msg.pose), "target": _pose(msg.target), "gripper_width": msg.gripper_width}


def truth_row(msg: GroundTruth) -> dict[str, Any]:
    """The row of the sim's ground truth (poses left out)."""
    d = msg.to_dict()
    d.pop("peg_pose", None)
    d.pop("hole_pose", None)
    return d


def marking_row(msg: Marking) -> dict[str, Any]:
    """The row of a marking, with its marked places as one string."""
    d = msg.to_dict()
    d["active"] = ",".join(sorted(d["places"]))
    return d


def skills_row(msg: ActiveSkills) -> dict[str, Any]:
    """The row of the running skills, with their names as one string."""
    d = msg.to_dict()
    d["active"] = ",".join(f"{s['place']}:{s['skill']}" for s in d["skills"])
    return d


def decision_row(msg: Event) -> dict[str, Any] | None:
    """A decision event as label and confidence, or None for other events."""
    if msg.kind != "decision":
        return None
    data = msg.data
    conf = data.get("confidence")
    return {"t": msg.t, "transition": msg.name, "classifier": str(data.get("classifier", "")),
            "label": str(data.get("label", "")),
            "confidence": float(conf) if isinstance(conf, (int, float)) and not isinstance(conf, bool) else None}
