"""The cell's book of exception strategies: seed 001's loop (Fig. 2) over a strategy store.

A :class:`StrategyBook` is what the learning skills share while a cell runs: the store
(:mod:`skills.learning.store`), the cell and task its strategies belong to, and the rules
that turn a failure into a query and a query into a strategy:

**Context** (seed 001 eqs. 7-10). Each strategy keeps the wrenches at its failure of the
book's ``sensors`` (seed 001: the wrist; a cell with a sensor under the fixture too, whose
torques say where the peg touches the plate, gives both), concatenated and scaled (forces in
N, torques times ``torque_scale``, 10 in seed 001): the raw vector, so the context space can
be learned again as strategies accumulate. A query is compared with the
stored contexts in that space until ``pca_min`` strategies exist; from then on both are
projected on the principal directions of the stored contexts that carry ``energy`` of their
singular values (:class:`classifiers`-free: plain SVD, as :class:`~classifiers.context_features.
PCAContext` does it). Seed 001 found one direction carrying the grasp offset and the rest
noise; the projection drops the noise from the distances.

**Close enough.** A query is answered only if (a) some stored context lies strictly within
``h`` of it in the projected space (LWR's tricube kernel is zero beyond, eq. 14), and (b) its
distance to the projection's subspace is within ``h`` too: a failure unlike every stored one
along a direction the stored ones never varied in (another failure family) is not a neighbour
of theirs just because its projection falls among them.

**Generalisation** (eqs. 13-17): :class:`~skills.learning.lwr.StrategyTable` over the
strategies' DMPs fitted on their demonstrations. The store keeps each demonstration once
(its ``demo``) and the DMP's parameters without it; the book puts them together to regress
(the one copy is the store's).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from skills.learning.store import Demonstration, SqliteStore, Strategy, StrategyStore

__all__ = ["Answer", "BookError", "StrategyBook"]

_DEMO_KEYS = ("demo_times", "demo_positions", "demo_quaternions")


class BookError(ValueError):
    """A wrench, context or demonstration the book cannot use; the message says which."""


@dataclass(frozen=True, eq=False)
class Answer:
    """A generalised strategy for a query: the DMP to execute (``dmp``, start pose unset), the
    ids of the strategies it was weighted from with their kernel weights, and the distance to
    the nearest stored context."""

    dmp: Any  # skills.learning.dmp.CartesianDmp (imported lazily: movement_primitives is heavy)
    strategy_ids: tuple[str, ...]
    weights: tuple[float, ...]
    nearest: float


class StrategyBook:
    """Strategies of ``cell``'s ``task`` in ``store``; see the module doc for the rules."""

    def __init__(self, store: StrategyStore, *, cell: str, task: str, h: float, sensors: Sequence[str] = ("wrist",),
                 torque_scale: float = 10.0,
                 pca_min: int = 3, energy: float = 0.95, n_weights: int = 30, demonstrator: str = "sim") -> None:
        if not (math.isfinite(h) and h > 0.0):
            raise BookError(f"h: {h!r} must be a positive finite radius")
        if not sensors:
            raise BookError("sensors: at least one F/T sensor gives the context")
        self.store = store
        self.sensors = tuple(sensors)
        self.dim = 6 * len(self.sensors)
        self.cell = cell
        self.task = task
        self.h = float(h)
        self.torque_scale = float(torque_scale)
        self.pca_min = int(pca_min)
        self.energy = float(energy)
        self.n_weights = int(n_weights)
        #: who answers a request for a demonstration: ``sim``, ``operator`` (cell teach), ``none``
        self.demonstrator = demonstrator
        self._table_key: tuple[str, ...] | None = None
        self._table: Any = None
        self._ids: tuple[str, ...] = ()
        self._contexts = np.zeros((0, self.dim))
        self._proj: tuple[np.ndarray, np.ndarray] | None = None
        #: id -> (context, its table part): what has been read and prepared of the store
        self._parts: dict[str, tuple[np.ndarray, Any]] = {}
        self._revision: Any = None
        self._prefix: tuple[str, ...] = ()

    @classmethod
    def open(cls, path: str | Path, **settings: Any) -> StrategyBook:
        """A book over the SQLite store at ``path`` (created if missing)."""
        return cls(SqliteStore(path), **settings)

    def close(self) -> None:
        """Close the store (the strategies stay in it)."""
        self.store.close()

    # -- context -----------------------------------------------------------------------------------

    def context_of(self, wrenches: Mapping[str, Sequence[float]]) -> np.ndarray:
        """The stored form of a failure's wrenches (sensor -> ``[fx, fy, fz, tx, ty, tz]``):
        the book's sensors in order, torques scaled."""
        if not isinstance(wrenches, Mapping):
            raise BookError(f"wrench: a mapping of sensor to wrench, not {type(wrenches).__name__}")
        missing = [s for s in self.sensors if s not in wrenches]
        if missing:
            raise BookError(f"wrench: no wrench of sensor {missing[0]!r} (the context needs {', '.join(self.sensors)})")
        parts = []
        for s in self.sensors:
            try:
                w = np.asarray(wrenches[s], dtype=np.float64).reshape(-1)
            except (TypeError, ValueError):
                raise BookError(f"wrench.{s}: not numbers") from None
            if w.shape != (6,) or not np.isfinite(w).all():
                raise BookError(f"wrench.{s}: expected 6 finite numbers, got {np.asarray(wrenches[s]).tolist()!r}")
            parts.append(w * np.array([1.0, 1.0, 1.0, self.torque_scale, self.torque_scale, self.torque_scale]))
        return np.concatenate(parts)

    def _check_context(self, context: Any) -> np.ndarray:
        try:
            c = np.asarray(context, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise BookError("context: not numbers") from None
        if c.shape != (self.dim,) or not np.isfinite(c).all():
            raise BookError(f"context: expected {self.dim} finite numbers (the scaled wrenches of "
                            f"{', '.join(self.sensors)}), got {len(c)}")
        return c

    def _projection(self, contexts: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(mean, components dim x p) of the stored contexts, or None below ``pca_min``."""
        if len(contexts) < self.pca_min:
            return None
        mean = contexts.mean(axis=0)
        _, s, vt = np.linalg.svd(contexts - mean, full_matrices=False)
        total = float((s**2).sum())
        p = 1 if total == 0.0 else int(np.searchsorted(np.cumsum(s**2) / total, self.energy - 1e-12) + 1)
        return mean, vt[:p].T

    # -- lookup ------------------------------------------------------------------------------------

    def _refresh(self, labels: Sequence[str]) -> None:
        # The store may be shared (another process taught something): when its revision moved,
        # its ids are read (one narrow query) and the table rebuilt if they changed, from the
        # parts kept of the strategies already seen: only a new strategy is read and prepared.
        from skills.learning.dmp import CartesianDmp
        from skills.learning.lwr import StrategyTable, TablePart

        prefix = tuple(labels)
        revision = self.store.revision()
        if revision is not None and revision == self._revision and prefix == self._prefix:
            return  # nothing was written since the last look
        rows = self.store.ids(self.cell, self.task)
        ids = [sid for sid, path in rows if path[: len(prefix)] == prefix]
        key = (*prefix, "|", *ids)
        if key == self._table_key:
            self._revision, self._prefix = revision, prefix
            return
        new = [sid for sid in ids if sid not in self._parts]
        fresh = (self.store.find(self.cell, self.task, labels=list(prefix) or None) if len(new) > len(ids) // 2
                 else [self.store.get(sid) for sid in new])
        for st in fresh:
            if st.id in self._parts or st.demo is None or st.context.shape != (self.dim,):
                continue
            dmp = CartesianDmp.from_arrays({**st.dmp, "demo_times": st.demo.times, "demo_positions": st.demo.positions,
                                            "demo_quaternions": st.demo.quaternions})
            self._parts[st.id] = (st.context, TablePart.of(dmp))
        for sid in set(self._parts) - {sid for sid, _ in rows}:  # deleted from the store
            del self._parts[sid]
        kept = [sid for sid in ids if sid in self._parts]
        self._ids = tuple(kept)
        self._contexts = np.array([self._parts[sid][0] for sid in kept]).reshape(-1, self.dim)
        self._proj = self._projection(self._contexts)
        proj = self._proj
        projected = self._contexts if proj is None else (self._contexts - proj[0]) @ proj[1]
        self._table = StrategyTable.from_parts(projected, [self._parts[sid][1] for sid in kept]) if kept else None
        self._table_key = key
        self._revision, self._prefix = revision, prefix

    def __len__(self) -> int:
        return len(self.store.ids(self.cell, self.task))

    def lookup(self, context: Any, labels: Sequence[str] = ()) -> Answer | None:
        """The strategy generalised to ``context`` (a scaled wrench, :meth:`context_of`) over
        the stored ones (label path starting with ``labels``), or None when none is close
        enough (module doc)."""
        c = self._check_context(context)
        self._refresh(labels)
        if self._table is None:
            return None
        proj = self._proj
        if proj is None:
            q = c
        else:
            mean, comps = proj
            q = (c - mean) @ comps
            residual = float(np.linalg.norm((c - mean) - comps @ q))
            if residual >= self.h:
                return None
        g = self._table.generalise(q, self.h)
        if g is None:
            return None
        nearest = float(np.min(np.linalg.norm(self._table.contexts - q, axis=1)))
        return Answer(dmp=g.dmp(), strategy_ids=tuple(self._ids[i] for i in g.neighbours),
                      weights=tuple(float(k) for k in g.kernel_weights), nearest=nearest)

    # -- learning ----------------------------------------------------------------------------------

    def add(self, context: Any, demo: Demonstration, labels: Sequence[str] = (),
            meta: dict[str, Any] | None = None) -> str:
        """Fit a DMP on ``demo`` and store it as a new strategy for ``context``; its id."""
        from skills.learning.dmp import CartesianDemo, CartesianDmp, DmpError

        c = self._check_context(context)
        try:
            dmp = CartesianDmp.fit(CartesianDemo(times=demo.times, positions=demo.positions,
                                                 quaternions=demo.quaternions), n_weights=self.n_weights)
        except DmpError as exc:
            raise BookError(f"demonstration: {exc}") from None
        arrays = {k: v for k, v in dmp.to_arrays().items() if k not in _DEMO_KEYS}
        strategy = Strategy.new(cell=self.cell, task=self.task, context=c, labels=list(labels), dmp=arrays,
                                demo=demo, meta=dict(meta or {}))
        return self.store.add(strategy)

    def record(self, strategy_ids: Sequence[str], success: bool) -> None:
        """Count one outcome for each strategy a generalisation was weighted from."""
        for sid in strategy_ids:
            self.store.record_outcome(sid, bool(success))
