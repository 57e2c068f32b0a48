"""P-invariants (place semiflows) and structural boundedness, in exact integer arithmetic.

A P-invariant is an integer weighting ``y`` of places with ``y . C = 0`` for the incidence
matrix ``C``: every firing keeps ``y . m`` constant. Read and inhibitor arcs and capacities do
not change ``C`` (they only restrict firing), so the invariants hold for every net petricell runs.
"""

from __future__ import annotations

from fractions import Fraction
from math import gcd

import numpy as np

from petri._analysis_compile import Compiled

#: the Farkas algorithm can blow up; past this many intermediate rows we use the basis instead
FARKAS_ROW_LIMIT = 2000


def _normalise(row: dict[int, int]) -> dict[int, int]:
    g = 0
    for v in row.values():
        g = gcd(g, v)
    if g > 1:
        row = {k: v // g for k, v in row.items()}
    # a deterministic sign: first non-zero entry positive
    if row and row[min(row)] < 0:
        row = {k: -v for k, v in row.items()}
    return row


def nullspace_basis(c: Compiled) -> list[dict[int, int]]:
    """An integer basis of ``{y : y . C = 0}`` (left null space), exact (fractions).

    Each vector is a sparse ``{place index: coefficient}`` with coprime coefficients.
    """
    P = c.num_places
    # Row-reduce C^T (one row per transition, columns = places) to reduced echelon form.
    rows = [{p: Fraction(v) for p, v in d.items() if v} for d in c.delta]
    rows = [r for r in rows if r]
    pivots: list[tuple[int, dict[int, Fraction]]] = []
    for r in rows:
        for pc, pr in pivots:
            f = r.get(pc)
            if f:
                for k, v in pr.items():
                    nv = r.get(k, 0) - f * v
                    if nv:
                        r[k] = nv
                    else:
                        r.pop(k, None)
        if not r:
            continue
        pc = min(r)
        inv = 1 / r[pc]
        r = {k: v * inv for k, v in r.items()}
        # keep the echelon reduced: eliminate the new pivot from earlier rows
        for i, (qc, qr) in enumerate(pivots):
            f = qr.get(pc)
            if f:
                for k, v in r.items():
                    nv = qr.get(k, 0) - f * v
                    if nv:
                        qr[k] = nv
                    else:
                        qr.pop(k, None)
                pivots[i] = (qc, qr)
        pivots.append((pc, r))
    pivot_cols = {pc for pc, _ in pivots}
    basis = []
    for free in range(P):
        if free in pivot_cols:
            continue
        y: dict[int, Fraction] = {free: Fraction(1)}
        for pc, pr in pivots:
            v = pr.get(free)
            if v:
                y[pc] = -v
        den = 1
        for v in y.values():
            den = den * v.denominator // gcd(den, v.denominator)
        basis.append(_normalise({k: int(v * den) for k, v in y.items()}))
    return basis


def semiflows(c: Compiled, row_limit: int = FARKAS_ROW_LIMIT) -> list[dict[int, int]] | None:
    """The minimal non-negative P-semiflows (Farkas algorithm), or None if it grows too large.

    Rows are sparse (``{transition: value}`` for the remaining incidence, ``{place: weight}``
    for the combination), so the cost follows the arcs, not places x transitions.
    """
    Row = tuple[dict[int, int], dict[int, int]]
    rows: list[Row] = []
    for p in range(c.num_places):
        rows.append(({}, {p: 1}))
    for t, d in enumerate(c.delta):
        for p, v in d.items():
            rows[p][0][t] = v
    for t in range(c.num_transitions):
        zero: list[Row] = []
        pos: list[Row] = []
        neg: list[Row] = []
        for r in rows:
            v = r[0].get(t, 0)
            (zero if v == 0 else pos if v > 0 else neg).append(r)
        if not pos and not neg:
            continue
        new: list[Row] = []
        for a in pos:
            for b in neg:
                fa, fb = -b[0][t], a[0][t]
                g = gcd(fa, fb)
                fa, fb = fa // g, fb // g
                inc = {k: fa * v for k, v in a[0].items()}
                for k, v in b[0].items():
                    nv = inc.get(k, 0) + fb * v
                    if nv:
                        inc[k] = nv
                    else:
                        inc.pop(k, None)
                ident = {k: fa * v for k, v in a[1].items()}
                for k, v in b[1].items():
                    ident[k] = ident.get(k, 0) + fb * v
                g = 0
                for v in (*inc.values(), *ident.values()):
                    g = gcd(g, v)
                if g > 1:
                    inc = {k: v // g for k, v in inc.items()}
                    ident = {k: v // g for k, v in ident.items()}
                new.append((inc, ident))
        # keep new rows whose support contains no other row's support (minimal support)
        new.sort(key=lambda r: len(r[1]))
        supports = [frozenset(r[1]) for r in zero]
        kept: list[Row] = []
        for r in new:
            sup = frozenset(r[1])
            if any(o <= sup for o in supports):
                continue
            kept.append(r)
            supports.append(sup)
        rows = zero + kept
        if len(rows) > row_limit:
            return None
    return [_normalise(dict(sorted(r[1].items()))) for r in rows]


def structural_bound_proof(c: Compiled) -> np.ndarray | None:
    """A weighting ``y`` proving the net bounded from any marking, or None.

    ``y >= 1`` on places without capacity (``y >= 0`` on places with one, which are bounded by
    it) such that no transition increases ``y . m``. Found by linear programming, then checked
    in exact arithmetic, so a returned ``y`` is a proof.
    """
    from scipy.optimize import linprog
    from scipy.sparse import csr_matrix

    P = c.num_places
    fire = [t for t in range(c.num_transitions) if c.can_ever_fire(t)]
    if P == 0:
        return np.zeros(0)
    data, ri, cj = [], [], []
    for i, t in enumerate(fire):
        for p, v in c.delta[t].items():
            data.append(float(v))
            ri.append(i)
            cj.append(p)
    a_ub = csr_matrix((data, (ri, cj)), shape=(len(fire), P)) if fire else None
    lower = [0.0 if p in c.capacity else 1.0 for p in range(P)]
    res = linprog(
        np.ones(P),
        A_ub=a_ub,
        b_ub=np.zeros(len(fire)) if fire else None,
        bounds=[(lo, None) for lo in lower],
        method="highs",
    )
    if res.status != 0:
        return None
    y = [Fraction(float(v)).limit_denominator(1 << 20) for v in res.x]
    for p in range(P):
        if y[p] < lower[p]:
            return None
    for t in fire:
        if sum(y[p] * v for p, v in c.delta[t].items()) > 0:
            return None
    return np.array([float(v) for v in y])
