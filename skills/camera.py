"""The camera as skills see it, and ``observe``: one snapshot of the outcome with the wrenches.

Seed 000 determines a failure's context from what the cell sees when the insertion stopped: the
F/T measurements and an RGB snapshot. :class:`CameraLink` asks the driver's camera for one
snapshot over the bus without waiting (``camera.request`` -> ``camera.snapshot``, protocol
§8); the ``observe`` skill takes one and finishes with an :class:`Observation` (the snapshot
and every sensor's mean wrench), which a guard hands to a hierarchical classifier:
``context('pih_context', event.observation)``. The observation's arrays stay in memory: the
run log and the bus see one line describing it, never the image.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydantic import Field

from bus.errors import BusTimeout, CommandError
from bus.messages import CameraRequest, CameraSnapshot
from skills.base import Outcome, Skill, SkillContext, SkillParams
from skills.registry import SKILLS


@dataclass(frozen=True, eq=False)
class Observation:
    """What the cell saw at one instant: a camera snapshot and each sensor's mean wrench.

    ``rgb`` (h, w, 3) uint8; ``labels`` (h, w) instance ids, 0 background, with ``names`` id ->
    part (the camera's own segmentation where the driver has one, e.g. the simulator; a real
    camera may send none, and the cell's mask network provides the masks); ``wrench`` sensor ->
    6 floats (N, Nm; docs/protocol.md §5)."""

    t: float
    camera: str
    rgb: np.ndarray
    labels: np.ndarray
    names: Mapping[int, str]
    wrench: Mapping[str, np.ndarray] = field(default_factory=dict)

    def mask(self, part: str) -> np.ndarray:
        """The driver's boolean mask of ``part`` (all False if it is not in view)."""
        ids = [i for i, n in self.names.items() if n == part]
        return np.isin(self.labels, ids)

    def __str__(self) -> str:  # what the run log and the bus carry instead of the arrays
        h, w = self.rgb.shape[:2]
        return f"observation {self.camera} {w}x{h} at t={self.t:.3f}, wrenches of {', '.join(self.wrench) or 'no sensor'}"


class CameraLink:
    """One camera's snapshots, requested without waiting; the reply arrives on a Zenoh thread.

    ``client`` is anything with :meth:`bus.rpc.CommandClient.send`'s signature."""

    def __init__(self, name: str, client: Any) -> None:
        self.name = name
        self._client = client
        self._lock = threading.Lock()
        self._pending: dict[int, CameraSnapshot | str | None] = {}

    def request(self) -> int:
        """Ask for one snapshot; the request's id for :meth:`take`."""
        box: dict[str, int] = {}

        def replied(result: Any) -> None:
            with self._lock:
                cid = box.get("id", 0)
                if isinstance(result, CameraSnapshot):
                    self._pending[cid] = result
                elif isinstance(result, CommandError | BusTimeout):
                    self._pending[cid] = str(result)
                else:
                    self._pending[cid] = f"camera {self.name}: unexpected reply {type(result).__name__}"

        with self._lock:  # the reply may come before send() returns: it waits for the id
            cid = self._client.send(CameraRequest(id=0), replied)
            box["id"] = cid
            self._pending.setdefault(cid, None)
        return cid

    def take(self, cid: int) -> CameraSnapshot | str | None:
        """The snapshot (or the refusal as text) once it came; None while it has not."""
        with self._lock:
            got = self._pending.get(cid)
            if got is not None:
                del self._pending[cid]
            return got

    def forget(self, cid: int) -> None:
        """Drop a request whose answer is no longer wanted (the skill was cancelled)."""
        with self._lock:
            self._pending.pop(cid, None)


class ObserveParams(SkillParams):
    camera: str = Field(default="camera", description="the cell's camera (hardware.camera.name)")
    window_s: float = Field(default=0.1, gt=0.0, le=4.0, description="the wrenches' averaging window")
    timeout_s: float = Field(default=5.0, gt=0.0, le=60.0, description="driver time to wait for the snapshot")


@SKILLS.register
class Observe(Skill):
    """Take one camera snapshot and the mean wrench of every sensor: the outcome as seed 000
    records it, for a ``context`` guard (``event.observation``). Commands no motion."""

    kind = "observe"
    Params = ObserveParams

    def on_start(self, ctx: SkillContext) -> None:
        cameras: Callable[[str], CameraLink] | None = getattr(ctx, "camera", None)
        self._link: CameraLink | None = None
        self._error: str | None = None
        self._since = ctx.now
        try:
            if cameras is None:
                raise KeyError(self.params.camera)
            self._link = cameras(self.params.camera)
            self._wrench = {s: ctx.readings.mean(s, self.params.window_s) for s in ctx.readings.sensors}
            self._cid = self._link.request()
        except KeyError:
            self._error = f"no camera {self.params.camera!r} on this cell"
        except Exception as exc:  # the bus refused the request: fail with the reason, never raise
            self._error = f"camera {self.params.camera}: {exc}"

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        if self._error is not None:
            return Outcome.failed(self._error)
        assert self._link is not None
        got = self._link.take(self._cid)
        if got is None:
            if ctx.now - self._since > self.params.timeout_s:
                self._link.forget(self._cid)
                return Outcome.failed(f"camera {self.params.camera}: no snapshot within {self.params.timeout_s} s")
            return None
        if isinstance(got, str):
            return Outcome.failed(got)
        obs = Observation(t=got.t, camera=self.params.camera, rgb=got.rgb, labels=got.masks,
                          names={p.id: p.name for p in got.parts}, wrench=self._wrench)
        return Outcome.done(observation=obs, wrench={s: w.tolist() for s, w in self._wrench.items()})

    def on_cancel(self, ctx: SkillContext) -> None:
        """Nothing was commanded; a snapshot still on its way is dropped."""
        if getattr(self, "_link", None) is not None:
            self._link.forget(self._cid)
