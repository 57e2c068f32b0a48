"""Fast reachability exploration: breadth-first, one frontier chunk at a time, in numpy.

States get ids in BFS order, so the frontier is always an id range: the search takes the next
chunk of ids, and for all of its markings at once:

* the chunk's markings stay bit-packed: marked places are read from the packed bytes (a
  popcount table expands them), and the counts a check needs are gathered from the bit planes;
* candidate (state, transition) pairs come from a pivot input place per transition that must
  be marked, or, when markings mark few places, from a pair of input places that must both be
  marked; one gather checks every candidate's enabling intervals (inputs, reads, inhibitors,
  capacities);
* successors are identified by two independent 64-bit *linear* hashes of the marking
  (``h(m) = sum m[p] * r[p] mod 2**64`` with random odd ``r``), so ``h(m') = h(m) + h(delta_t)``:
  one addition per edge, however many places the net has. The first hash is looked up in a
  sorted array of known states, the second must then agree; for two different markings both
  agree with probability below 2**-100, and a disagreement restarts with new multipliers;
* only markings not seen before are unpacked and materialised; they are stored as bit planes
  (one bit per place and plane; one plane while the net is 1-safe, a plane more each time the
  largest count doubles).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from petri._analysis_compile import UNBOUNDED, Compiled

_U64 = np.uint64
_MASK64 = (1 << 64) - 1
#: target work (gathered values) per chunk: bounds memory and keeps numpy calls long
_CHUNK_WORK = 1 << 21
DEADLOCKS_KEPT = 20
#: the unboundedness check starts past this many states, and looks this far up the BFS tree
#: (a pumping loop longer than that is found only by --max-states; the check is sound, and
#: complete only up to that depth)
_COVER_AFTER = 1_000
_COVER_DEPTH = 256


class _Collision(Exception):
    """Two different markings got the same 128-bit key (astronomically rare): retry."""


def _ragged(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Concatenation of ``arange(s, s + c)`` for every pair (vectorised)."""
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    ex = np.cumsum(counts) - counts
    return np.arange(total, dtype=np.int64) + np.repeat(starts - ex, counts)


#: per byte value: number of set bits, and where its list of set-bit positions starts in _BITS
_POP = np.array([bin(v).count("1") for v in range(256)], dtype=np.int64)
_BITS_PTR = np.cumsum(_POP) - _POP
_BITS = np.array([b for v in range(256) for b in range(8) if v >> b & 1], dtype=np.int64)


def _uint_for(bits: int) -> type:
    return np.uint8 if bits <= 8 else np.uint16 if bits <= 16 else np.uint32 if bits <= 32 else np.uint64


class _Index:
    """Transitions grouped by an integer key (a pivot place, or a pair of places), CSR-style."""

    def __init__(self, groups: dict[int, list[int]]) -> None:
        keys = sorted(groups)
        self.keys = np.array(keys, dtype=np.int64)
        self.cols = self.keys  # for single-place indexes: the pivot columns
        self.cnt = np.array([len(groups[k]) for k in keys], dtype=np.int64)
        self.ptr = (np.cumsum(self.cnt) - self.cnt).astype(np.int64)
        self.t = np.array([t for k in keys for t in groups[k]], dtype=np.int64)


class _Store:
    """All explored markings by id, as bit planes: plane j holds bit j of every count, packed.

    A 1-safe net needs one plane (a bit per place); a plane is added the first time a count
    needs it, so memory is about ``places * log2(max count) / 8`` bytes per marking.
    """

    def __init__(self, num_places: int) -> None:
        self.P = num_places
        self.n = 0
        self.data = np.zeros((1024, 1, (num_places + 7) // 8), dtype=np.uint8)

    @property
    def planes(self) -> int:
        return self.data.shape[1]

    def rows(self, a: int, b: int) -> np.ndarray:
        """Markings ``a..b-1`` as a (b - a) x P array."""
        return self._unpack(self.data[a:b])

    def take(self, ids: np.ndarray) -> np.ndarray:
        """Markings of ``ids`` as a len(ids) x P array."""
        return self._unpack(self.data[ids])

    def unpack(self, d: np.ndarray) -> np.ndarray:
        """Rows of packed planes (as sliced from ``data``) as a len(d) x P array."""
        return self._unpack(d)

    def _unpack(self, d: np.ndarray) -> np.ndarray:
        k = d.shape[1]
        out = np.unpackbits(d[:, 0], axis=1, count=self.P, bitorder="little")
        if k == 1:
            return out
        dtype = _uint_for(k)
        out = out.astype(dtype)
        for j in range(1, k):
            plane = np.unpackbits(d[:, j], axis=1, count=self.P, bitorder="little").astype(dtype)
            out |= plane << dtype(j)
        return out

    def append(self, rows: np.ndarray) -> None:
        """Store new markings (any integer dtype, counts >= 0)."""
        need = max(1, int(rows.max(initial=0)).bit_length())
        m = len(rows)
        if need > self.planes or self.n + m > len(self.data):
            size = max(2 * len(self.data), self.n + m) if self.n + m > len(self.data) else len(self.data)
            grown = np.zeros((size, max(need, self.planes), self.data.shape[2]), dtype=np.uint8)
            grown[: self.n, : self.planes] = self.data[: self.n]
            self.data = grown
        k = self.planes
        if k == 1:
            self.data[self.n : self.n + m, 0] = np.packbits(rows.astype(np.uint8), axis=1, bitorder="little")
        else:
            dtype = _uint_for(k)
            u = rows.astype(dtype)
            one = dtype(1)
            for j in range(k):
                bit = ((u >> dtype(j)) & one).astype(np.uint8)
                self.data[self.n : self.n + m, j] = np.packbits(bit, axis=1, bitorder="little")
        self.n += m


@dataclass
class Explored:
    """What one exploration found (markings as rows of place counts)."""

    num_states: int
    num_edges: int
    complete: bool  #: False when stopped at max_states or on unboundedness
    max_in_place: np.ndarray  #: largest count per place over explored states
    max_total: int
    num_deadlocks: int
    deadlocks: list[np.ndarray]  #: the first DEADLOCKS_KEPT deadlocks, as rows
    fired: np.ndarray  #: bool per transition: enabled in some explored state
    unbounded_places: list[int] = field(default_factory=list)  #: non-empty: proven unbounded
    #: only with ``need_graph``: edge sources, targets, and which states are final
    src: np.ndarray | None = None
    dst: np.ndarray | None = None
    final_states: np.ndarray | None = None


class _Explorer:
    def __init__(self, c: Compiled, seed: int) -> None:
        self.c = c
        self.P = max(c.num_places, 1)  # a net with no places gets one always-empty place
        self.T = c.num_transitions
        self.m0 = np.zeros(self.P, dtype=np.int64)
        self.m0[: c.num_places] = c.m0
        self.final_cols = np.flatnonzero(c.final)
        self.pinned = np.zeros(self.P, dtype=bool)  # places a pumping loop must not grow
        self.pinned[self.final_cols] = True
        self.hi_mask = np.zeros((max(self.T, 1), self.P), dtype=bool)
        for t, hi in enumerate(c.hi):
            self.hi_mask[t, list(hi)] = True
        self.seed_index = seed
        self._build_enabling()
        self._build_deltas()

    # -- static structures --------------------------------------------------------------
    def _build_enabling(self) -> None:
        """Enabling intervals per transition and the pivot index (see the module docstring)."""
        c = self.c
        consumers = np.zeros(self.P, dtype=np.int64)
        for t in range(self.T):
            for p, lo in c.lo[t].items():
                if lo > 0:
                    consumers[p] += 1
        cond_ptr = [0]
        cond_p: list[int] = []
        cond_lo: list[int] = []
        cond_hi: list[int] = []
        pivots: dict[int, list[int]] = {}  # pivot place -> transitions (all with inputs)
        pairs: dict[int, list[int]] = {}  # a * P + b -> transitions needing tokens on a and b
        ones: dict[int, list[int]] = {}  # pivot place -> transitions needing tokens on it only
        free: list[int] = []
        for t in range(self.T):
            if not c.can_ever_fire(t):
                cond_ptr.append(len(cond_p))
                continue
            places = sorted(c.lo[t].keys() | c.hi[t].keys())
            for p in places:
                cond_p.append(p)
                cond_lo.append(c.lo[t].get(p, 0))
                cond_hi.append(c.hi[t].get(p, UNBOUNDED))
            cond_ptr.append(len(cond_p))
            needs = [p for p, lo in c.lo[t].items() if lo > 0]
            if needs:
                # the places fewest transitions wait on are the most selective pivots
                ranked = sorted(needs, key=lambda p: (consumers[p], -c.lo[t][p], p))
                pivots.setdefault(ranked[0], []).append(t)
                if len(ranked) >= 2:
                    a, b = sorted(ranked[:2])
                    pairs.setdefault(a * self.P + b, []).append(t)
                else:
                    ones.setdefault(ranked[0], []).append(t)
            else:
                free.append(t)
        self.cond_ptr = np.array(cond_ptr, dtype=np.int64)
        self.ncond = np.diff(self.cond_ptr)
        self.cond_p = np.array(cond_p, dtype=np.int64)
        self.cond_lo = np.array(cond_lo, dtype=np.int64)
        self.cond_hi = np.array(cond_hi, dtype=np.int64)
        self.piv = _Index(pivots)
        self.one = _Index(ones)
        self.pair = _Index(pairs)
        places = sorted({k // self.P for k in pairs} | {k % self.P for k in pairs})
        self.pair_cols = np.array(places, dtype=np.int64)
        self.pair_member = np.zeros(self.P, dtype=bool)
        self.pair_member[self.pair_cols] = True
        self.piv_pos = self._positions(self.piv)
        self.one_pos = self._positions(self.one)
        self.free = np.array(free, dtype=np.int64)
        self.use_pairs = False
        self.single_rate = 0.0  # single-index checking work per state, at the last review
        self.last_work = 0  # candidates and conditions checked in the last chunk
        self.chunks = 0

    def _positions(self, index: _Index) -> np.ndarray:
        """Place -> its position among a single-place index's keys (-1: not a key)."""
        pos = np.full(self.P, -1, dtype=np.int64)
        pos[index.keys] = np.arange(len(index.keys))
        return pos

    def _build_deltas(self) -> None:
        ptr, ps, vs = [0], [], []
        for d in self.c.delta:
            for p, v in d.items():
                ps.append(p)
                vs.append(v)
            ptr.append(len(ps))
        self.d_ptr = np.array(ptr, dtype=np.int64)
        self.d_cnt = np.diff(self.d_ptr)
        self.d_p = np.array(ps, dtype=np.int64)
        self.d_v = np.array(vs, dtype=np.int64)
        self.d_max = int(np.abs(self.d_v).max(initial=0))

    # -- enabling ---------------------------------------------------------------------------
    @staticmethod
    def _marked(packed: np.ndarray, active: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(row, place) of every marked place, by row then place, read from the packed bits."""
        occ = packed[:, 0] if packed.shape[1] == 1 else np.bitwise_or.reduce(packed, axis=1)
        if active is not None:
            occ = occ * active[:, None].astype(np.uint8)
        ri, bi = np.nonzero(occ)
        v = occ[ri, bi]
        nb = _POP[v]
        return np.repeat(ri, nb), np.repeat(bi * 8, nb) + _BITS[_ragged(_BITS_PTR[v], nb)]

    @staticmethod
    def _values(packed: np.ndarray, r: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Counts of places ``p`` in packed rows ``r`` (elementwise)."""
        b = p >> 3
        sh = (p & 7).astype(np.uint8)
        one = np.uint8(1)
        v = (packed[r, 0, b] >> sh) & one
        if packed.shape[1] == 1:
            return v
        v = v.astype(np.int64)
        for j in range(1, packed.shape[1]):
            v |= ((packed[r, j, b] >> sh) & one).astype(np.int64) << j
        return v

    @staticmethod
    def _from_index(index: _Index, pos_of: np.ndarray, ii: np.ndarray, pp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Candidates from a single-place index: the transitions of every marked pivot."""
        pos = pos_of[pp]
        sel = pos >= 0
        jj = pos[sel]
        cnt = index.cnt[jj]
        return np.repeat(ii[sel].astype(np.int64), cnt), index.t[_ragged(index.ptr[jj], cnt)]

    def _from_pairs(
        self, ii: np.ndarray, pp: np.ndarray, limit: float
    ) -> tuple[np.ndarray, np.ndarray, int] | None:
        """Candidates from the pair index: transitions both of whose pivots are marked.

        None when that means enumerating more than ``limit`` pairs of marked places.
        """
        sel = self.pair_member[pp]
        ri, pl = ii[sel], pp[sel]  # by row, then place
        e = np.arange(len(ri), dtype=np.int64)
        later = np.searchsorted(ri, ri, side="right") - e - 1
        if later.sum() > limit:
            return None
        pa = np.repeat(e, later)
        pb = _ragged(e + 1, later)
        key = pl[pa] * self.P + pl[pb]
        keys = self.pair.keys
        pos = np.searchsorted(keys, key)
        np.minimum(pos, len(keys) - 1, out=pos)
        found = keys[pos] == key
        pos = pos[found]
        cnt = self.pair.cnt[pos]
        ci = np.repeat(ri[pa[found]].astype(np.int64), cnt)
        ct = self.pair.t[_ragged(self.pair.ptr[pos], cnt)]
        c1, t1 = self._from_index(self.one, self.one_pos, ii, pp)
        ct = np.concatenate([ct, t1])
        return np.concatenate([ci, c1]), ct, len(pa) + int(self.ncond[ct].sum())

    def _candidates(self, ii: np.ndarray, pp: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        # Which index generates fewer candidates depends on how many places a marking marks;
        # compare both on chunks 1, 4, 16, 64, ... and keep the better one in between.
        self.chunks += 1
        review = len(self.pair.keys) > 0 and (self.chunks & (self.chunks - 1)) == 0 and self.chunks.bit_length() % 2 == 1
        if review:
            # work: pairs enumerated plus enabling conditions the candidates need checked
            ci, ct = self._from_index(self.piv, self.piv_pos, ii, pp)
            single = int(self.ncond[ct].sum())
            self.single_rate = single / k
            got = self._from_pairs(ii, pp, 0.7 * single)
            self.use_pairs = got is not None and got[2] < 0.7 * single
            return (got[0], got[1]) if got is not None and self.use_pairs else (ci, ct)
        if self.use_pairs:
            got = self._from_pairs(ii, pp, 2 * self.single_rate * k)
            if got is not None:
                return got[0], got[1]
        return self._from_index(self.piv, self.piv_pos, ii, pp)

    def _enabled(self, packed: np.ndarray, active: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(row, transition) pairs enabled in the packed rows (rows not ``active`` skipped)."""
        k = packed.shape[0]
        ii, pp = self._marked(packed, active)
        ci, ct = self._candidates(ii, pp, k)
        if len(self.free):
            live = np.arange(k) if active is None else np.flatnonzero(active)
            ci = np.concatenate([ci, np.repeat(live, len(self.free))])
            ct = np.concatenate([ct, np.tile(self.free, len(live))])
        n = self.ncond[ct]
        idx = _ragged(self.cond_ptr[ct], n)
        self.last_work = len(idx) + len(ct)
        val = self._values(packed, np.repeat(ci, n), self.cond_p[idx])
        bad = (val < self.cond_lo[idx]) | (val > self.cond_hi[idx])
        if bad.any():
            pair = np.repeat(np.arange(len(ct)), n)
            ok = np.bincount(pair[bad], minlength=len(ct)) == 0
            ci, ct = ci[ok], ct[ok]
        return ci, ct

    # -- main loop --------------------------------------------------------------------------
    def _multipliers(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Random odd 64-bit multipliers of the two marking hashes."""
        r1 = rng.integers(0, 1 << 63, size=self.P, dtype=np.uint64) * _U64(2) + _U64(1)
        r2 = rng.integers(0, 1 << 63, size=self.P, dtype=np.uint64) * _U64(2) + _U64(1)
        return r1, r2

    def _hash_deltas(self, mult: np.ndarray) -> np.ndarray:
        """Per transition: how its firing changes the linear hash ``m . mult`` (mod 2**64)."""
        out = np.zeros(self.T, dtype=np.uint64)
        for t, d in enumerate(self.c.delta):
            acc = 0
            for p, v in d.items():
                acc += v * int(mult[p])
            out[t] = acc & _MASK64
        return out

    def _apply(self, rows: np.ndarray, ts: np.ndarray) -> np.ndarray:
        """``rows[i]`` after firing ``ts[i]`` (a copy, wide enough for the result)."""
        top = np.iinfo(rows.dtype).max + self.d_max
        out = rows.astype(np.int16 if top < 1 << 15 else np.int32 if top < 1 << 31 else np.int64)
        n = self.d_cnt[ts]
        idx = _ragged(self.d_ptr[ts], n)
        # a transition changes each place at most once, so the (row, place) pairs are distinct
        out[np.repeat(np.arange(len(ts)), n), self.d_p[idx]] += self.d_v[idx]
        return out

    def run(self, max_states: int | None, need_graph: bool, check_cover: bool) -> Explored:
        rng = np.random.default_rng(0x5EED + self.seed_index)
        # Two independent linear hashes of the marking: h(m') = h(m) + h(delta_t), one
        # addition per edge whatever the number of places. h1 orders the index, h2 checks it.
        r1, r2 = self._multipliers(rng)
        hd1, hd2 = self._hash_deltas(r1), self._hash_deltas(r2)
        m0u = self.m0.astype(np.uint64)
        cap = 1024
        h1 = np.zeros(cap, dtype=np.uint64)
        h2 = np.zeros(cap, dtype=np.uint64)
        h1[0] = (m0u * r1).sum()
        h2[0] = (m0u * r2).sum()
        store = _Store(self.P)
        store.append(self.m0[None, :])
        max_in_place = self.m0.copy()
        max_total = int(self.m0.sum())
        parent = np.full(cap, -1, dtype=np.int64) if check_cover else None
        via = np.zeros(cap, dtype=np.int64)  # the transition that discovered each state
        n = 1
        seen_k = h1[:1].copy()
        seen_id = np.zeros(1, dtype=np.int64)
        num_edges = 0
        num_dead = 0
        dead_rows: list[np.ndarray] = []
        fired = np.zeros(self.T, dtype=bool)
        srcs: list[np.ndarray] = []
        dsts: list[np.ndarray] = []
        finals: list[np.ndarray] = []
        complete = True
        pending: list[np.ndarray] = []  # new states not yet checked for covering an ancestor
        work_per_state = 8.0 * max(1, len(self.cond_p) // max(self.T, 1) + 1)
        s = 0
        while s < n:
            # states are numbered in BFS order, so any id range continues the search
            k = int(min(n - s, max(1, _CHUNK_WORK / max(work_per_state, self.P / 8))))
            e = s + k
            packed = store.data[s:e]  # the markings stay packed; only new ones are unpacked
            active = None
            if len(self.final_cols):
                nf = len(self.final_cols)
                fv = self._values(packed, np.repeat(np.arange(k), nf), np.tile(self.final_cols, k))
                active = ~fv.reshape(k, nf).any(axis=1)
            ci, ct = self._enabled(packed, active)
            work_per_state = 0.7 * work_per_state + 0.3 * ((self.last_work + len(ct) * 6 + self.P / 8) / k)
            deg = np.bincount(ci, minlength=k)
            dead = deg == 0 if active is None else (deg == 0) & active
            nd = int(dead.sum())
            if nd:
                if len(dead_rows) < DEADLOCKS_KEPT:
                    first_dead = np.flatnonzero(dead)[: DEADLOCKS_KEPT - len(dead_rows)]
                    dead_rows.extend(store.unpack(packed[first_dead]))
                num_dead += nd
            fired[ct] = True
            num_edges += len(ct)
            if need_graph:
                finals.append(~active if active is not None else np.zeros(k, dtype=bool))
            g = ci + s
            k1 = h1[g] + hd1[ct]
            k2 = h2[g] + hd2[ct]
            pos = np.searchsorted(seen_k, k1)
            np.minimum(pos, len(seen_k) - 1, out=pos)
            hit = seen_k[pos] == k1
            hit_ids = seen_id[pos[hit]]
            if not (h2[hit_ids] == k2[hit]).all():
                raise _Collision
            miss = np.flatnonzero(~hit)
            uk, first, inv = np.unique(k1[miss], return_index=True, return_inverse=True)
            k2m = k2[miss]
            if not (k2m == k2m[first][inv]).all():
                raise _Collision
            m = len(uk)
            if m:
                if n + m > cap:
                    cap = max(2 * cap, n + m)
                    h1 = np.resize(h1, cap)
                    h2 = np.resize(h2, cap)
                    if parent is not None:
                        parent = np.concatenate([parent, np.full(cap - len(parent), -1, np.int64)])
                        via = np.resize(via, cap)
                src_new = ci[miss[first]]
                new_rows = self._apply(store.unpack(packed[src_new]), ct[miss[first]])
                np.maximum(max_in_place, new_rows.max(axis=0), out=max_in_place)
                max_total = max(max_total, int(new_rows.sum(axis=1, dtype=np.int64).max()))
                store.append(new_rows)
                h1[n : n + m] = uk
                h2[n : n + m] = k2m[first]
                ids = np.arange(n, n + m, dtype=np.int64)
                ins = np.searchsorted(seen_k, uk)
                seen_k = np.insert(seen_k, ins, uk)
                seen_id = np.insert(seen_id, ins, ids)
                if parent is not None:
                    parent[n : n + m] = s + src_new
                    via[n : n + m] = ct[miss[first]]
                    pending.append(ids)
                    # small bounded nets finish before the check would pay off; after that,
                    # batches growing with n keep the number of checks logarithmic
                    witness = []
                    if n + m > _COVER_AFTER and sum(map(len, pending)) >= max(256, n // 4):
                        batch = np.concatenate(pending)
                        pending = []
                        witness = self._covers(store, parent, via, store.take(batch), batch)
                    if witness:
                        return self._result(
                            n + m, num_edges, False, max_in_place, max_total, num_dead, dead_rows,
                            fired, witness,
                        )
            if need_graph:
                dst = np.empty(len(ct), dtype=np.int64)
                dst[hit] = hit_ids
                dst[miss] = n + inv.reshape(-1)
                srcs.append(g)
                dsts.append(dst)
            n += m
            s = e
            if max_states is not None and n > max_states:
                complete = False
                break
        out = self._result(n, num_edges, complete, max_in_place, max_total, num_dead, dead_rows, fired, [])
        if need_graph and complete:
            out.src = np.concatenate(srcs) if srcs else np.zeros(0, np.int64)
            out.dst = np.concatenate(dsts) if dsts else np.zeros(0, np.int64)
            out.final_states = np.concatenate(finals) if finals else np.zeros(0, bool)
        return out

    def _result(
        self,
        n: int,
        edges: int,
        complete: bool,
        mip: np.ndarray,
        mt: int,
        nd: int,
        dead_rows: list[np.ndarray],
        fired: np.ndarray,
        witness: list[int],
    ) -> Explored:
        P = self.c.num_places
        return Explored(
            num_states=n,
            num_edges=edges,
            complete=complete,
            max_in_place=mip[:P],
            max_total=mt,
            num_deadlocks=nd,
            deadlocks=[r[:P] for r in dead_rows],
            fired=fired,
            unbounded_places=witness,
        )

    def _covers(self, store: _Store, parent: np.ndarray, via: np.ndarray, rows: np.ndarray, ids: np.ndarray) -> list[int]:
        """Places that grow, if a new marking strictly covers one of its BFS ancestors.

        The firings from the ancestor to the new marking can then repeat forever, each time
        adding the same tokens, which proves the net unbounded: enabling is monotone in the
        marking except for upper bounds (inhibitor arcs, capacities) and final places, so
        the places those firings bound from above, and final places, must not have grown.
        """
        anc = parent[ids]
        cur = ids
        pin = np.broadcast_to(self.pinned, rows.shape).copy()
        live = anc >= 0
        for _ in range(_COVER_DEPTH):
            if not live.any():
                break
            rows, anc, cur, pin = rows[live], anc[live], cur[live], pin[live]
            pin |= self.hi_mask[via[cur]]
            ar = store.take(anc)
            ok = (rows >= ar).all(axis=1) & (rows > ar).any(axis=1)
            ok &= ~((rows != ar) & pin).any(axis=1)
            hit = np.flatnonzero(ok)
            if len(hit):
                i = hit[0]
                return [int(p) for p in np.flatnonzero(rows[i] > ar[i]) if p < self.c.num_places]
            cur = anc
            anc = parent[anc]
            live = anc >= 0
        return []


def explore(
    c: Compiled,
    max_states: int | None = None,
    need_graph: bool = False,
    check_cover: bool = False,
) -> Explored:
    """Explore the reachability graph of ``c`` breadth-first.

    ``max_states`` stops the exploration (``complete=False``) once more states are known;
    ``need_graph`` keeps every edge (for soundness); ``check_cover`` stops as soon as a new
    marking strictly covers one of its ancestors, which proves the net unbounded.
    """
    for seed in range(8):
        try:
            return _Explorer(c, seed).run(max_states, need_graph, check_cover)
        except _Collision:
            continue
    raise RuntimeError("repeated 64-bit key collisions: cannot explore this net")
