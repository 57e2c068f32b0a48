"""Fast reachability exploration: breadth-first, one frontier chunk at a time, in numpy.

Markings are packed into 64-bit words (a bit field per place, as wide as the place needs), so
a successor is ``words[src] + delta_words[t]``: a few integer additions per edge however many
places the net has. Field widths start at what the initial marking needs and are widened (all
stored states re-packed) as soon as an enabled firing would overflow one, so packing is exact.

Per chunk of the frontier (a contiguous range of state ids, as BFS numbers states in order):
candidate (state, transition) pairs come from a pivot input place per transition that must be
marked; each candidate's enabling intervals are checked at once with one gather; successors
are keyed (the word itself for one-word nets, else a 64-bit mix of the words), looked up in a
sorted array of known keys and de-duplicated with ``np.unique``. Keys are verified against the
stored words, so a hash collision can never merge two markings: if one occurs the exploration
restarts with another seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from petri._analysis_compile import UNBOUNDED, Compiled

_U64 = np.uint64
_C1 = _U64(0xFF51AFD7ED558CCD)
_C2 = _U64(0xC4CEB9FE1A85EC53)
_S33 = _U64(33)
_MASK64 = (1 << 64) - 1
_MAX_BITS = 62
#: target work (gathered values) per chunk: bounds memory and keeps numpy calls long
_CHUNK_WORK = 1 << 21
DEADLOCKS_KEPT = 20


class _Collision(Exception):
    """Two different markings got the same 64-bit key (astronomically rare): retry."""


class Unbounded(Exception):
    """Raised internally when a new marking strictly covers one of its ancestors."""


def _fmix(x: np.ndarray) -> np.ndarray:
    x = x ^ (x >> _S33)
    x *= _C1
    x ^= x >> _S33
    x *= _C2
    x ^= x >> _S33
    return x


def _ragged(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Concatenation of ``arange(s, s + c)`` for every pair (vectorised)."""
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    ex = np.cumsum(counts) - counts
    return np.arange(total, dtype=np.int64) + np.repeat(starts - ex, counts)


class _Layout:
    """Where each place's bit field sits in the packed words."""

    def __init__(self, bits: np.ndarray) -> None:
        self.bits = bits.astype(np.int64)
        word = np.zeros(len(bits), dtype=np.int64)
        shift = np.zeros(len(bits), dtype=np.int64)
        w = used = 0
        for p, b in enumerate(self.bits):
            if used + b > 64:
                w, used = w + 1, 0
            word[p], shift[p] = w, used
            used += int(b)
        self.num_words = w + 1
        self.word = word
        self.shift = shift.astype(np.uint64)
        self.shift_int = shift
        self.mask = ((np.ones(len(bits), dtype=np.uint64) << self.bits.astype(np.uint64)) - _U64(1))
        self.fieldmax = (np.int64(1) << self.bits) - 1
        self.starts = np.flatnonzero(np.r_[True, word[1:] != word[:-1]])

    def encode(self, rows: np.ndarray) -> np.ndarray:
        v = rows.astype(np.uint64) << self.shift
        return np.add.reduceat(v, self.starts, axis=1)

    def decode(self, words: np.ndarray) -> np.ndarray:
        return ((words[:, self.word] >> self.shift) & self.mask).astype(np.int64)

    def encode_delta(self, delta: list[dict[int, int]]) -> np.ndarray:
        out = [[0] * self.num_words for _ in delta]
        for t, d in enumerate(delta):
            row = out[t]
            for p, v in d.items():
                w = self.word[p]
                row[w] = (row[w] + (v << int(self.shift_int[p]))) & _MASK64
        return np.array(out, dtype=np.uint64).reshape(len(delta), self.num_words)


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
        rng = np.random.default_rng(0x5EED + seed)
        self.seed = _U64(int(rng.integers(1, 1 << 62)) | 1)
        self._build_enabling()
        self._build_positive_deltas()

    # -- static structures --------------------------------------------------------------
    def _build_enabling(self) -> None:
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
        pivots: dict[int, list[int]] = {}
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
                # the place fewest transitions wait on is the most selective pivot
                pivot = min(needs, key=lambda p: (consumers[p], -c.lo[t][p], p))
                pivots.setdefault(pivot, []).append(t)
            else:
                free.append(t)
        self.cond_ptr = np.array(cond_ptr, dtype=np.int64)
        self.ncond = np.diff(self.cond_ptr)
        self.cond_p = np.array(cond_p, dtype=np.int64)
        self.cond_lo = np.array(cond_lo, dtype=np.int64)
        self.cond_hi = np.array(cond_hi, dtype=np.int64)
        cols = sorted(pivots)
        self.piv_cols = np.array(cols, dtype=np.int64)
        self.piv_cnt = np.array([len(pivots[p]) for p in cols], dtype=np.int64)
        self.piv_ptr = np.r_[0, np.cumsum(self.piv_cnt)].astype(np.int64)[:-1] if cols else np.zeros(0, np.int64)
        self.piv_t = np.array([t for p in cols for t in pivots[p]], dtype=np.int64)
        self.free = np.array(free, dtype=np.int64)

    def _build_positive_deltas(self) -> None:
        ptr, ps, vs = [0], [], []
        dmax = np.zeros(self.P, dtype=np.int64)
        for d in self.c.delta:
            for p, v in d.items():
                if v > 0:
                    ps.append(p)
                    vs.append(v)
                    dmax[p] = max(dmax[p], v)
            ptr.append(len(ps))
        self.pd_ptr = np.array(ptr, dtype=np.int64)
        self.pd_cnt = np.diff(self.pd_ptr)
        self.pd_p = np.array(ps, dtype=np.int64)
        self.pd_v = np.array(vs, dtype=np.int64)
        self.dmax = dmax

    # -- keys -------------------------------------------------------------------------------
    def _keys(self, words: np.ndarray) -> np.ndarray:
        if words.shape[1] == 1:
            return words[:, 0].copy()
        h = _fmix(words[:, 0] ^ self.seed)
        for j in range(1, words.shape[1]):
            h = _fmix(h ^ words[:, j])
        return h

    # -- enabling ---------------------------------------------------------------------------
    def _enabled(self, rows: np.ndarray, active: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(row, transition) pairs enabled in ``rows`` (rows not ``active`` are skipped)."""
        sub = rows[:, self.piv_cols]
        if active is not None:
            sub = sub * active[:, None]
        ii, jj = np.nonzero(sub)
        cnt = self.piv_cnt[jj]
        ci = np.repeat(ii.astype(np.int64), cnt)
        ct = self.piv_t[_ragged(self.piv_ptr[jj], cnt)]
        if len(self.free):
            live = np.arange(rows.shape[0]) if active is None else np.flatnonzero(active)
            ci = np.concatenate([ci, np.repeat(live, len(self.free))])
            ct = np.concatenate([ct, np.tile(self.free, len(live))])
        n = self.ncond[ct]
        idx = _ragged(self.cond_ptr[ct], n)
        val = rows[np.repeat(ci, n), self.cond_p[idx]]
        bad = (val < self.cond_lo[idx]) | (val > self.cond_hi[idx])
        if bad.any():
            pair = np.repeat(np.arange(len(ct)), n)
            ok = np.bincount(pair[bad], minlength=len(ct)) == 0
            ci, ct = ci[ok], ct[ok]
        return ci, ct

    def _overflow(self, rows: np.ndarray, ci: np.ndarray, ct: np.ndarray, layout: _Layout) -> dict[int, int]:
        """Places some enabled firing would push past its bit field: place -> value needed."""
        risky = rows.max(axis=0) + self.dmax > layout.fieldmax
        if not risky.any():
            return {}
        n = self.pd_cnt[ct]
        idx = _ragged(self.pd_ptr[ct], n)
        p = self.pd_p[idx]
        sel = risky[p]
        if not sel.any():
            return {}
        p = p[sel]
        val = rows[np.repeat(ci, n)[sel], p] + self.pd_v[idx[sel]]
        over = val > layout.fieldmax[p]
        if not over.any():
            return {}
        need = np.zeros(self.P, dtype=np.int64)
        np.maximum.at(need, p[over], val[over])
        return {int(q): int(need[q]) for q in np.flatnonzero(need)}

    # -- main loop --------------------------------------------------------------------------
    def run(self, max_states: int | None, need_graph: bool, check_cover: bool) -> Explored:
        bits = np.array([max(1, int(v).bit_length()) for v in self.m0], dtype=np.int64)
        layout = _Layout(bits)
        words0 = layout.encode(self.m0[None, :])
        cap = 1024
        all_words = np.zeros((cap, layout.num_words), dtype=np.uint64)
        all_words[0] = words0[0]
        parent = np.full(cap, -1, dtype=np.int64) if check_cover else None
        n = 1
        seen_k = self._keys(words0)
        seen_id = np.zeros(1, dtype=np.int64)
        wd = layout.encode_delta(self.c.delta)
        max_in_place = np.zeros(self.P, dtype=np.int64)
        max_total = 0
        num_edges = 0
        num_dead = 0
        dead_rows: list[np.ndarray] = []
        fired = np.zeros(self.T, dtype=bool)
        srcs: list[np.ndarray] = []
        dsts: list[np.ndarray] = []
        finals: list[np.ndarray] = []
        complete = True
        work_per_state = 8.0 * max(1, len(self.cond_p) // max(self.T, 1) + 1)
        s = 0
        while s < n:
            # states are numbered in BFS order, so any id range continues the search
            k = int(min(n - s, max(1, _CHUNK_WORK / max(work_per_state, self.P))))
            e = s + k
            words = all_words[s:e]
            rows = layout.decode(words)
            active = None
            if len(self.final_cols):
                is_final = rows[:, self.final_cols].any(axis=1)
                active = ~is_final
            ci, ct = self._enabled(rows, active)
            need = self._overflow(rows, ci, ct, layout)
            if need:
                for p, v in need.items():
                    bits[p] = max(2 * bits[p], v.bit_length())
                if bits.max() > _MAX_BITS:
                    raise OverflowError("a place exceeds 2**62 tokens")
                old = layout
                layout = _Layout(bits)
                all_words = self._repack(all_words[:n], old, layout, cap)
                wd = layout.encode_delta(self.c.delta)
                seen_k, seen_id = self._index(all_words[:n])
                continue  # redo this chunk with the wider fields
            work_per_state = 0.7 * work_per_state + 0.3 * (
                (len(ct) * (4 + layout.num_words) + self.P) / k
            )
            max_in_place = np.maximum(max_in_place, rows.max(axis=0))
            max_total = max(max_total, int(rows.sum(axis=1).max()))
            deg = np.bincount(ci, minlength=k)
            dead = deg == 0 if active is None else (deg == 0) & active
            nd = int(dead.sum())
            if nd:
                if len(dead_rows) < DEADLOCKS_KEPT:
                    dead_rows.extend(rows[np.flatnonzero(dead)[: DEADLOCKS_KEPT - len(dead_rows)]])
                num_dead += nd
            fired[ct] = True
            num_edges += len(ct)
            if need_graph:
                finals.append(~active if active is not None else np.zeros(k, dtype=bool))
            sw = words[ci] + wd[ct]
            keys = self._keys(sw)
            pos = np.searchsorted(seen_k, keys)
            np.minimum(pos, len(seen_k) - 1, out=pos)
            hit = seen_k[pos] == keys
            hit_ids = seen_id[pos[hit]]
            multi = layout.num_words > 1
            if multi and not (all_words[hit_ids] == sw[hit]).all():
                raise _Collision
            miss = ~hit
            new_keys = keys[miss]
            uk, first, inv = np.unique(new_keys, return_index=True, return_inverse=True)
            new_sw = sw[miss]
            if multi and not (new_sw == new_sw[first][inv]).all():
                raise _Collision
            m = len(uk)
            if m:
                if n + m > cap:
                    cap = max(2 * cap, n + m)
                    grown = np.zeros((cap, layout.num_words), dtype=np.uint64)
                    grown[:n] = all_words[:n]
                    all_words = grown
                    if parent is not None:
                        parent = np.concatenate([parent, np.full(cap - len(parent), -1, np.int64)])
                all_words[n : n + m] = new_sw[first]
                ids = np.arange(n, n + m, dtype=np.int64)
                ins = np.searchsorted(seen_k, uk)
                seen_k = np.insert(seen_k, ins, uk)
                seen_id = np.insert(seen_id, ins, ids)
                if parent is not None:
                    parent[n : n + m] = s + ci[miss][first]
                    witness = self._covers(all_words, parent, layout, ids)
                    if witness:
                        return self._result(
                            n + m, num_edges, False, max_in_place, max_total, num_dead, dead_rows,
                            fired, witness,
                        )
            if need_graph:
                dst = np.empty(len(ct), dtype=np.int64)
                dst[hit] = hit_ids
                dst[miss] = n + inv.reshape(-1)
                srcs.append(s + ci)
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

    def _repack(self, words: np.ndarray, old: _Layout, new: _Layout, cap: int) -> np.ndarray:
        out = np.zeros((max(cap, len(words)), new.num_words), dtype=np.uint64)
        step = max(1, (1 << 20) // self.P)
        for a in range(0, len(words), step):
            part = words[a : a + step]
            out[a : a + len(part)] = new.encode(old.decode(part))
        return out

    def _index(self, words: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        keys = self._keys(words)
        order = np.argsort(keys, kind="stable")
        keys = keys[order]
        if len(keys) > 1 and (keys[1:] == keys[:-1]).any():
            raise _Collision
        return keys, order.astype(np.int64)

    def _covers(self, all_words: np.ndarray, parent: np.ndarray, layout: _Layout, ids: np.ndarray) -> list[int]:
        """Places that grow, if a new marking strictly covers one of its BFS ancestors."""
        rows = layout.decode(all_words[ids])
        anc = parent[ids]
        live = anc >= 0
        while live.any():
            r = rows[live]
            a = anc[live]
            ar = layout.decode(all_words[a])
            ge = (r >= ar).all(axis=1)
            gt = (r > ar).any(axis=1)
            hit = np.flatnonzero(ge & gt)
            if len(hit):
                i = hit[0]
                return [int(p) for p in np.flatnonzero(r[i] > ar[i]) if p < self.c.num_places]
            rows = r
            anc = parent[a]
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
