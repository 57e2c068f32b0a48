"""Generalisation of exception strategies by locally weighted regression (seed 001, eqs. 13-17).

Given the stored strategies' contexts ``c_i`` and Cartesian DMPs (with the demonstrations they
were fitted on), a query context ``c`` and the kernel radius ``h`` (the cell file's), it computes

- the tricube weights ``K_i = (1 - (|c - c_i| / h)^3)^3`` for ``|c - c_i| / h <= 1``, else 0
  (eq. 14; Euclidean distance in context space);
- ``tau0``, the goal position, by the K-weighted means of the strategies' (eqs. 15, 16);
- the goal orientation as the normalised K-weighted mean of the goal quaternions (eq. 17),
  each first put into the hemisphere of the heaviest strategy's (q and -q are one orientation,
  and an unaligned mean of the two is meaningless);
- the forcing-term weights ``W_p, W_o`` minimising eq. 13:
  ``sum_i K_i || X_i W^T - [P_i, Q_i] ||^2``, whose rows are each demonstration's own
  ``tau0_i^2 p'' + a_z tau0_i p' - a_z b_z (g_p - p)`` and
  ``tau0_i^2 w' + a_z tau0_i w - 2 a_z b_z log(g_o * conj(q))`` with the generalised
  ``g_p, g_o`` of eqs. 16-17, as the paper writes them. Solved by the normal equations
  ``(sum K_i X_i^T X_i) W^T = sum K_i X_i^T [P_i, Q_i]`` (pseudo-inverse if singular).

**No strategy close enough** (the answer is ``None``): no stored context lies strictly within
``h`` of the query (every K_i is 0), or the summed weight is below ``min_total_weight``
(default 1e-9, which only guards the arithmetic; raise it to demand closer neighbours: with one
neighbour, ``sum K >= w`` means ``|c - c_i| <= h (1 - w^(1/3))^(1/3)``).

:class:`StrategyTable` does the per-strategy work once (each demonstration's Gram matrix and
the parts of its targets that do not depend on the query); :meth:`StrategyTable.generalise`
is then numpy over the strategies within ``h``. :func:`generalise` builds a table and asks it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from skills.learning import quaternion as quat
from skills.learning.dmp import CartesianDmp, DmpError

__all__ = ["Generalised", "LwrError", "StrategyTable", "TablePart", "generalise", "tricube"]

MIN_TOTAL_WEIGHT = 1e-9


class LwrError(ValueError):
    """Contexts, strategies, query or radius that cannot be used; the message names which."""


def tricube(distances: np.ndarray, h: float) -> np.ndarray:
    """Eq. 14: ``(1 - (d/h)^3)^3`` for ``d/h <= 1``, 0 beyond."""
    u = np.asarray(distances, dtype=float) / h
    return np.where(u <= 1.0, (1.0 - np.minimum(u, 1.0) ** 3) ** 3, 0.0)


@dataclass(frozen=True, eq=False)
class Generalised:
    """A strategy generalised to a query: eq. 12's ``{W_p, W_o, tau0, g_p, g_o}`` and how it
    was weighted. ``neighbours`` are the indices (into the table) with ``K > 0``,
    ``kernel_weights`` their K (same order), ``total_weight`` their sum. ``start_*`` are the
    K-weighted mean start poses (not in the paper: a default for :meth:`dmp`; an executing skill
    starts from the arm's pose).
    """

    weights_position: np.ndarray
    weights_orientation: np.ndarray
    tau0: float
    goal_position: np.ndarray
    goal_orientation: np.ndarray
    start_position: np.ndarray
    start_orientation: np.ndarray
    neighbours: np.ndarray
    kernel_weights: np.ndarray
    total_weight: float
    alpha_z: float
    beta_z: float

    def dmp(self, start_position: np.ndarray | None = None,
            start_orientation: np.ndarray | None = None) -> CartesianDmp:
        """The generalised strategy as a :class:`CartesianDmp` (no demo), from the given start."""
        return CartesianDmp(
            weights_position=self.weights_position, weights_orientation=self.weights_orientation,
            tau0=self.tau0,
            start_position=self.start_position if start_position is None else start_position,
            start_orientation=self.start_orientation if start_orientation is None else start_orientation,
            goal_position=self.goal_position, goal_orientation=self.goal_orientation,
            alpha_z=self.alpha_z, beta_z=self.beta_z,
        )


def _left_product(q: np.ndarray) -> np.ndarray:
    # the matrix M with M @ r == mul(q, r) for w-first quaternions
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def _weighted_unit_mean(q: np.ndarray, k: np.ndarray) -> np.ndarray:
    # eq. 17 after sign alignment to the heaviest quaternion
    ref = q[int(np.argmax(k))]
    signs = np.where(q @ ref < 0.0, -1.0, 1.0)
    mean = (k * signs) @ q / k.sum()
    return mean / np.linalg.norm(mean)


@dataclass(frozen=True, eq=False)
class TablePart:
    """One strategy's share of a :class:`StrategyTable`: its DMP's scalars and the regression
    terms of eq. 13 that do not depend on a query (:meth:`of`). A table is the stack of its
    parts, so a caller that keeps them (the strategy book) rebuilds a table after one more
    strategy without recomputing the others'."""

    n_weights: int
    alpha_z: float
    beta_z: float
    tau0: float
    goal_position: np.ndarray
    goal_orientation: np.ndarray
    start_position: np.ndarray
    start_orientation: np.ndarray
    gram: np.ndarray   # X^T X
    xp: np.ndarray     # X^T (tau^2 p'' + az tau p' + az bz p)
    xo: np.ndarray     # X^T (tau^2 w' + az tau w)
    x1: np.ndarray     # X^T 1 (the goal position's part of the targets)
    x: np.ndarray      # X, the basis rows of the demonstration
    q: np.ndarray      # its quaternions

    @classmethod
    def of(cls, dmp: CartesianDmp) -> TablePart:
        """The part of a fitted DMP with its demonstration (:class:`LwrError` without one)."""
        if not isinstance(dmp, CartesianDmp):
            raise LwrError(f"a CartesianDmp, not {type(dmp).__name__}")
        if dmp.demo is None:
            raise LwrError("carries no demonstration (eq. 13 regresses on it)")
        terms = dmp.regression_terms()
        x = terms.x
        return cls(dmp.n_weights, dmp.alpha_z, dmp.beta_z, float(dmp.tau0), np.asarray(dmp.goal_position),
                   np.asarray(dmp.goal_orientation), np.asarray(dmp.start_position), np.asarray(dmp.start_orientation),
                   x.T @ x, x.T @ terms.fp, x.T @ terms.fo, x.sum(axis=0), x, terms.q)


class StrategyTable:
    """The stored strategies prepared for lookup: contexts (M, d) and one fitted
    :class:`CartesianDmp` (with its demo) per row; all with one ``n_weights``, ``alpha_z``, ``beta_z``.
    :meth:`from_parts` builds one from kept :class:`TablePart` s.
    """

    def __init__(self, contexts: np.ndarray, strategies: Sequence[CartesianDmp]) -> None:
        strategies = list(strategies)
        parts = []
        for i, s in enumerate(strategies):
            try:
                parts.append(TablePart.of(s))
            except LwrError as exc:
                raise LwrError(f"strategies[{i}]: {exc}") from None
        self._assemble(contexts, parts)

    @classmethod
    def from_parts(cls, contexts: np.ndarray, parts: Sequence[TablePart]) -> StrategyTable:
        """The table of these parts (one per row of ``contexts``), nothing recomputed."""
        table = cls.__new__(cls)
        table._assemble(contexts, list(parts))
        return table

    def _assemble(self, contexts: np.ndarray, parts: list[TablePart]) -> None:
        try:
            c = np.array(contexts, dtype=float)
        except (TypeError, ValueError) as exc:
            raise LwrError(f"contexts: not an array of numbers ({exc})") from None
        if c.ndim != 2:
            raise LwrError(f"contexts: shape {c.shape}, expected (strategies, context dimension)")
        if not np.all(np.isfinite(c)):
            raise LwrError(f"contexts: NaN or infinite value in row {int(np.argwhere(~np.isfinite(c))[0, 0])}")
        if len(parts) != len(c):
            raise LwrError(f"strategies: {len(parts)} for {len(c)} contexts")
        first = parts[0] if parts else None
        for i, s in enumerate(parts):
            assert first is not None
            if (s.n_weights, s.alpha_z, s.beta_z) != (first.n_weights, first.alpha_z, first.beta_z):
                raise LwrError(
                    f"strategies[{i}]: n_weights/alpha_z/beta_z {s.n_weights}/{s.alpha_z:g}/{s.beta_z:g}"
                    f" differ from strategies[0]'s {first.n_weights}/{first.alpha_z:g}/{first.beta_z:g}")
        self.contexts = c
        self.n_weights = first.n_weights if first else 0
        self.alpha_z = first.alpha_z if first else 0.0
        self.beta_z = first.beta_z if first else 0.0
        n = self.n_weights
        m = len(parts)
        self.tau0 = np.array([s.tau0 for s in parts]).reshape(m)
        self.goal_position = np.array([s.goal_position for s in parts]).reshape(m, 3)
        self.goal_orientation = np.array([s.goal_orientation for s in parts]).reshape(m, 4)
        self.start_position = np.array([s.start_position for s in parts]).reshape(m, 3)
        self.start_orientation = np.array([s.start_orientation for s in parts]).reshape(m, 4)
        self.gram = np.array([s.gram for s in parts]).reshape(m, n, n)
        self.xp = np.array([s.xp for s in parts]).reshape(m, n, 3)
        self.xo = np.array([s.xo for s in parts]).reshape(m, n, 3)
        self.x1 = np.array([s.x1 for s in parts]).reshape(m, n)
        # the goal orientation's part of the targets, log(g_o * conj(q_ik)), is not linear in
        # g_o: the rows of every demo are kept (concatenated) and used for the neighbours only
        self._x = np.concatenate([s.x for s in parts]) if parts else np.empty((0, n))
        self._q = np.concatenate([s.q for s in parts]) if parts else np.empty((0, 4))
        self._qc = quat.conj(self._q)
        lengths = [len(s.x) for s in parts]
        cuts = np.cumsum(lengths)[:-1]
        self._xs = np.split(self._x, cuts)     # views, one per strategy
        self._qcs = np.split(self._qc, cuts)
        self._lengths = np.array(lengths, dtype=np.int64)

    def __len__(self) -> int:
        return len(self.contexts)

    def kernel_weights(self, query: np.ndarray, h: float) -> np.ndarray:
        """Eq. 14 for every stored strategy (M,)."""
        q, h = self._check_query(query, h)
        return tricube(np.linalg.norm(self.contexts - q, axis=1), h)

    def _check_query(self, query: np.ndarray, h: float) -> tuple[np.ndarray, float]:
        try:
            q = np.array(query, dtype=float)
            h = float(h)
        except (TypeError, ValueError) as exc:
            raise LwrError(f"query: not numbers ({exc})") from None
        if q.shape != (self.contexts.shape[1],):
            raise LwrError(f"query: shape {q.shape}, the stored contexts have dimension {self.contexts.shape[1]}")
        if not np.all(np.isfinite(q)):
            raise LwrError("query: NaN or infinite value")
        if not (math.isfinite(h) and h > 0.0):
            raise LwrError(f"h: {h!r} must be a positive finite radius")
        return q, h

    def generalise(self, query: np.ndarray, h: float,
                   min_total_weight: float = MIN_TOTAL_WEIGHT) -> Generalised | None:
        """Eqs. 13-17 at ``query`` with radius ``h``; ``None`` when no strategy is close enough."""
        k_all = self.kernel_weights(query, h)
        idx = np.flatnonzero(k_all > 0.0)
        if len(idx) == 0:
            return None
        k = k_all[idx]
        total = float(k.sum())
        if total < min_total_weight:
            return None
        a, b = self.alpha_z, self.beta_z
        tau0 = float(k @ self.tau0[idx] / total)                       # eq. 15
        gp = k @ self.goal_position[idx] / total                       # eq. 16
        go = _weighted_unit_mean(self.goal_orientation[idx], k)        # eq. 17
        sp = k @ self.start_position[idx] / total
        so = _weighted_unit_mean(self.start_orientation[idx], k)
        # eq. 13, normal equations; position targets are linear in g_p
        lhs = np.tensordot(k, self.gram[idx], 1)
        rhs_p = np.tensordot(k, self.xp[idx], 1) - a * b * np.outer(k @ self.x1[idx], gp)
        # 2 log(g_o * conj(q)) row by row: g_o * conj(q) is conj(q) times g_o's left-product matrix
        if 2 * len(idx) < len(self):
            x = np.concatenate([self._xs[i] for i in idx])
            qc = np.concatenate([self._qcs[i] for i in idx])
            k_rows = np.repeat(k, self._lengths[idx])
        else:  # most strategies are neighbours: the whole arrays, zero weight elsewhere, no copy
            x, qc, k_rows = self._x, self._qc, np.repeat(k_all, self._lengths)
        log_goal = quat.rotvec(qc @ _left_product(go).T)
        rhs_o = np.tensordot(k, self.xo[idx], 1) - a * b * (x.T @ (k_rows[:, None] * log_goal))
        rhs = np.hstack((rhs_p, rhs_o))
        try:
            w = np.linalg.solve(lhs, rhs)
        except np.linalg.LinAlgError:  # singular (kernels no demonstration reaches): least norm
            w = np.linalg.pinv(lhs) @ rhs
        return Generalised(
            weights_position=w[:, :3].T, weights_orientation=w[:, 3:].T, tau0=tau0,
            goal_position=gp, goal_orientation=go, start_position=sp, start_orientation=so,
            neighbours=idx, kernel_weights=k, total_weight=total, alpha_z=a, beta_z=b,
        )


def generalise(contexts: np.ndarray, strategies: Sequence[CartesianDmp], query: np.ndarray, h: float,
               min_total_weight: float = MIN_TOTAL_WEIGHT) -> Generalised | None:
    """Seed 001's eqs. 13-17 over ``strategies`` (fitted DMPs, one per row of ``contexts``) at
    ``query`` with kernel radius ``h``; ``None`` when no strategy is close enough (module doc).

    Builds a :class:`StrategyTable` each call; keep a table to answer many queries.
    """
    try:
        table = StrategyTable(contexts, strategies)
    except DmpError as exc:
        raise LwrError(f"strategies: {exc}") from None
    return table.generalise(query, h, min_total_weight=min_total_weight)
