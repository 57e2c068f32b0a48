"""State-space analysis: semantics, boundedness, soundness, P-invariants, `cell net analyze`."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import deque
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import petri._analysis_explore as explore_mod
from petri._analysis_compile import compile_net
from petri._analysis_explore import _Store, explore
from petri._analysis_invariants import nullspace_basis, semiflows
from petri._analysis_reference import reference_graph
from petri.analysis import p_invariants, reachability
from petri.model import Arc, ArcKind, Net, Place, Transition
from petri.pnml import load_pnml, save_pnml

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "tests" / "data" / "mcc" / "models"

Spec = dict[str, object]


def mk(places: dict[str, int | dict[str, object]], transitions: dict[str, Spec]) -> Net:
    """A net from compact specs: place -> tokens or {tokens, capacity, final};
    transition -> {in, out, inhibit, read}: lists of place ids or {place: weight}."""
    ps = {}
    for pid, spec in places.items():
        spec = {"tokens": spec} if isinstance(spec, int) else spec
        ps[pid] = Place(
            pid,
            initial=[{} for _ in range(int(spec.get("tokens", 0)))],
            capacity=spec.get("capacity"),
            final=spec.get("final"),
        )

    def arcs(value: object, kind: ArcKind) -> list[Arc]:
        items = value.items() if isinstance(value, dict) else ((p, 1) for p in value or [])
        return [Arc(p, w, kind) for p, w in items]

    ts = {
        tid: Transition(
            tid,
            inputs=arcs(spec.get("in"), ArcKind.NORMAL),
            outputs=arcs(spec.get("out"), ArcKind.NORMAL),
            inhibitors=arcs(spec.get("inhibit"), ArcKind.INHIBITOR),
            reads=arcs(spec.get("read"), ArcKind.READ),
        )
        for tid, spec in transitions.items()
    }
    return Net(id="n", places=ps, transitions=ts)


WORKFLOW = {
    "places": {"start": 1, "a": 0, "b": 0, "c": 0, "d": 0, "end": {"final": "ok"}},
    "transitions": {
        "split": {"in": ["start"], "out": ["a", "b"]},
        "left": {"in": ["a"], "out": ["c"]},
        "right": {"in": ["b"], "out": ["d"]},
        "join": {"in": ["c", "d"], "out": ["end"]},
    },
}


def test_sound_workflow_net() -> None:
    r = reachability(mk(WORKFLOW["places"], WORKFLOW["transitions"]))
    # start, {a,b}, {c,b}, {a,d}, {c,d}, end
    assert (r.num_states, r.num_edges) == (6, 6)
    assert r.bounded is True and r.sound is True
    assert r.num_deadlocks == 0 and r.deadlocks == [] and r.dead_transitions == []
    assert (r.max_tokens_in_place, r.max_tokens_per_marking) == (1, 2)


def test_unsound_workflow_net_lists_its_deadlock() -> None:
    tr = dict(WORKFLOW["transitions"], fail={"in": ["a"], "out": ["x"]})
    r = reachability(mk({**WORKFLOW["places"], "x": 0}, tr))
    assert r.sound is False
    assert r.num_states == 8
    assert r.num_deadlocks == 1 and r.deadlocks == [{"d": 1, "x": 1}]  # {b, x} still goes on
    assert r.num_unsound == 2  # {b, x} and {d, x}


def test_final_markings_end_the_net() -> None:
    r = reachability(
        mk({"s": 1, "done": {"final": "ok"}, "later": 0}, {"t": {"in": ["s"], "out": ["done"]}, "after": {"in": ["done"], "out": ["later"]}})
    )
    assert (r.num_states, r.num_edges) == (2, 1)
    assert r.dead_transitions == ["after"]
    assert r.num_deadlocks == 0  # the final marking is not a deadlock
    assert r.sound is True


def test_nets_without_final_places_have_no_soundness() -> None:
    r = reachability(mk({"p": 1, "q": 0}, {"t": {"in": ["p"], "out": ["q"]}}))
    assert r.sound is None
    assert r.deadlocks == [{"q": 1}] and r.num_deadlocks == 1
    assert r.to_json()["sound"] is None


def test_inhibitor_arc_stops_a_source_at_its_weight() -> None:
    # not structurally bounded, and the inhibited place must not count as a pumped one
    r = reachability(mk({"p": 0}, {"t": {"out": ["p"], "inhibit": {"p": 3}}}))
    assert r.bounded is True and not r.structurally_bounded
    assert (r.num_states, r.num_edges, r.max_tokens_in_place) == (4, 3, 3)


def test_inhibitor_below_weight_enables() -> None:
    net = mk({"p": 1, "q": 2, "r": 0}, {"t": {"in": ["p"], "out": ["r"], "inhibit": {"q": 3}}})
    assert reachability(net).num_states == 2
    net.places["q"].initial.append({})  # q = 3: inhibited
    assert reachability(net).dead_transitions == ["t"]


def test_read_arc_needs_but_keeps_tokens() -> None:
    net = mk({"a": 1, "b": 0, "r": 2}, {"t": {"in": ["a"], "out": ["b"], "read": {"r": 2}}})
    r = reachability(net)
    assert (r.num_states, r.num_edges) == (2, 1)
    assert r.max_tokens_by_place["r"] == 2
    net.places["r"].initial.pop()
    assert reachability(net).dead_transitions == ["t"]


def test_capacity_disables_an_overflowing_firing() -> None:
    r = reachability(mk({"p": {"capacity": 3}}, {"t": {"out": {"p": 2}}}))
    assert (r.num_states, r.max_tokens_in_place) == (2, 2)  # 0 -> 2; 4 > 3 never
    assert r.bounded is True and r.structurally_bounded


def test_capacity_counts_the_tokens_the_firing_takes() -> None:
    # p holds 3 = capacity; t takes 1 and puts 1 back: the result 3 stays within capacity
    r = reachability(mk({"p": {"tokens": 3, "capacity": 3}, "q": 0}, {"t": {"in": ["p"], "out": ["p", "q"]}}))
    assert r.bounded is False  # q grows without limit
    assert r.unbounded_places == ["q"]


def test_unbounded_net_is_detected_quickly() -> None:
    net = mk({"a": 1, "b": 0, "c": 0, "heap": 0}, {
        "t1": {"in": ["a"], "out": ["b"]},
        "t2": {"in": ["b"], "out": ["c", "heap"]},
        "t3": {"in": ["c"], "out": ["a"]},
    })
    r = reachability(net)
    assert r.bounded is False and r.unbounded_places == ["heap"]
    assert r.num_states is None and r.num_edges is None
    out = r.to_json()
    assert out["bounded"] is False and out["states"] is None


def test_unbounded_workflow_net_is_not_sound() -> None:
    net = mk({"s": 1, "end": {"final": "ok"}, "junk": 0}, {
        "spin": {"in": ["s"], "out": ["s", "junk"]},
        "stop": {"in": ["s"], "out": ["end"]},
    })
    r = reachability(net)
    assert r.bounded is False and r.sound is False


def test_package_api_loads_pnml_and_explores() -> None:
    import petri

    r = petri.reachability(petri.load(MODELS / "ResAllocation-PT-R003C002.pnml.gz"))
    assert (r.num_states, r.num_edges) == (20, 34)


def test_max_states_stops_the_search() -> None:
    net = load_pnml(MODELS / "Peterson-PT-2.pnml.gz")
    r = reachability(net, max_states=100)
    assert r.complete is False and r.num_states is None
    assert r.explored_states > 100
    assert r.bounded is True  # conservative net: proven structurally
    with pytest.raises(ValueError):
        reachability(net, max_states=0)


def test_degenerate_nets() -> None:
    r = reachability(mk({"p": 2}, {}))
    assert (r.num_states, r.num_edges, r.num_deadlocks) == (1, 0, 1)
    assert r.deadlocks == [{"p": 2}]
    r = reachability(Net(id="empty", transitions={"t": Transition("t")}))
    assert (r.num_states, r.num_edges, r.bounded) == (1, 1, True)


def test_json_has_exactly_the_documented_keys_and_caps_lists() -> None:
    places = {"p": 0, **{f"q{i}": 0 for i in range(30)}}
    transitions = {f"t{i}": {"in": [f"q{i}"], "out": ["p"]} for i in range(30)}
    out = reachability(mk(places, transitions)).to_json()
    assert list(out) == [
        "states", "edges", "deadlocks", "dead_transitions",
        "max_tokens_in_place", "max_tokens_per_marking", "bounded", "sound",
    ]
    assert out["dead_transitions"]["count"] == 30
    assert out["dead_transitions"]["items"] == [f"t{i}" for i in range(20)]
    assert out["deadlocks"] == {"count": 1, "items": [{}]}
    json.dumps(out)


def test_arc_to_unknown_place_is_a_located_error() -> None:
    from petri.errors import NetError

    net = mk({"p": 1}, {"t": {"in": ["p"]}})
    net.transitions["t"].outputs.append(Arc("ghost"))
    with pytest.raises(NetError, match="unknown place 'ghost'"):
        reachability(net)


# -- fast explorer against the reference BFS -------------------------------------------------

def reference_figures(net: Net, limit: int) -> dict[str, object] | None:
    c = compile_net(net)
    g = reference_graph(c, max_states=limit)
    if not g.complete:
        return None
    n = len(g.markings)
    out_deg = [0] * n
    fired = set()
    for s, t, _d in g.edges:
        out_deg[s] += 1
        fired.add(t)
    final = [any(m[p] for p in range(len(m)) if c.final[p]) for m in g.markings]
    preds: list[list[int]] = [[] for _ in range(n)]
    for s, _t, d in g.edges:
        preds[d].append(s)
    ok = list(final)
    queue = deque(i for i in range(n) if ok[i])
    while queue:
        for p in preds[queue.popleft()]:
            if not ok[p]:
                ok[p] = True
                queue.append(p)
    return {
        "states": n,
        "edges": len(g.edges),
        "deadlocks": sum(1 for i in range(n) if out_deg[i] == 0 and not final[i]),
        "dead": sorted(c.trans_ids[t] for t in range(c.num_transitions) if t not in fired),
        "max_place": max((max(m) for m in g.markings), default=0) if c.num_places else 0,
        "max_total": max(sum(m) for m in g.markings),
        "sound": all(ok) if c.final.any() else None,
    }


@st.composite
def random_nets(draw: st.DrawFn) -> Net:
    n_p = draw(st.integers(1, 6))
    n_t = draw(st.integers(0, 6))
    pids = [f"p{i}" for i in range(n_p)]
    places: dict[str, int | dict[str, object]] = {}
    for p in pids:
        places[p] = {
            "tokens": draw(st.integers(0, 2)),
            "capacity": draw(st.none() | st.integers(2, 4)),
            "final": draw(st.sampled_from([None] * 5 + ["ok"])),
        }
    sub = st.dictionaries(st.sampled_from(pids), st.integers(1, 2), max_size=2)
    transitions = {
        f"t{i}": {
            "in": draw(sub),
            "out": draw(sub),
            "inhibit": draw(st.dictionaries(st.sampled_from(pids), st.integers(1, 3), max_size=1)),
            "read": draw(st.dictionaries(st.sampled_from(pids), st.integers(1, 2), max_size=1)),
        }
        for i in range(n_t)
    }
    return mk(places, transitions)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_nets())
def test_fast_explorer_agrees_with_reference(net: Net) -> None:
    ref = reference_figures(net, limit=1500)
    r = reachability(net, max_states=5_000)
    if ref is None:  # large or unbounded: at least never a wrong "bounded" with counts
        assert r.bounded is not True or r.complete is False or r.num_states > 1500
        return
    assert r.bounded is True
    got = {
        "states": r.num_states,
        "edges": r.num_edges,
        "deadlocks": r.num_deadlocks,
        "dead": sorted(r.dead_transitions or []),
        "max_place": r.max_tokens_in_place,
        "max_total": r.max_tokens_per_marking,
        "sound": r.sound,
    }
    assert got == ref


@pytest.mark.parametrize("model", ["ResAllocation-PT-R003C002", "NeoElection-PT-2", "DoubleExponent-PT-001", "QuasiCertifProtocol-PT-02"])
def test_fast_explorer_agrees_with_reference_on_mcc_nets(model: str) -> None:
    net = load_pnml(MODELS / f"{model}.pnml.gz")
    ref = reference_figures(net, limit=5000)
    r = reachability(net)
    assert ref is not None
    assert (r.num_states, r.num_edges, r.num_deadlocks) == (ref["states"], ref["edges"], ref["deadlocks"])


def test_hash_collisions_restart_the_search(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fault injection: the first attempt hashes every marking by its token count alone."""
    calls = []
    real = explore_mod._Explorer._multipliers

    def weak_first(self: explore_mod._Explorer, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        calls.append(1)
        if len(calls) == 1:
            ones = np.ones(self.P, dtype=np.uint64)
            return ones, real(self, rng)[1]
        return real(self, rng)

    monkeypatch.setattr(explore_mod._Explorer, "_multipliers", weak_first)
    c = compile_net(load_pnml(MODELS / "ResAllocation-PT-R003C002.pnml.gz"))
    x = explore(c)
    assert len(calls) == 2
    assert (x.num_states, x.num_edges) == (20, 34)


def test_store_keeps_counts_across_bit_planes() -> None:
    rng = np.random.default_rng(1)
    store = _Store(13)
    parts = [rng.integers(0, 2, size=(5, 13)), rng.integers(0, 7, size=(4, 13)), rng.integers(0, 300, size=(3, 13))]
    for part in parts:
        store.append(part)
    assert store.planes == 9
    assert (store.rows(0, 12) == np.vstack(parts)).all()
    assert (store.take(np.array([11, 0])) == np.vstack(parts)[[11, 0]]).all()


# -- P-invariants ----------------------------------------------------------------------------

def _keeps(net: Net, invariants: list[dict[str, int]], steps: int = 200) -> None:
    c = compile_net(net)
    g = reference_graph(c, max_states=steps)
    for y in invariants:
        values = {sum(y.get(c.place_ids[p], 0) * m[p] for p in range(c.num_places)) for m in g.markings}
        assert len(values) == 1, y


def test_p_invariants_of_a_mutex() -> None:
    net = mk({"idle1": 1, "cs1": 0, "idle2": 1, "cs2": 0, "lock": 1}, {
        "enter1": {"in": ["idle1", "lock"], "out": ["cs1"]},
        "leave1": {"in": ["cs1"], "out": ["idle1", "lock"]},
        "enter2": {"in": ["idle2", "lock"], "out": ["cs2"]},
        "leave2": {"in": ["cs2"], "out": ["idle2", "lock"]},
    })
    inv = p_invariants(net)
    assert {"idle1": 1, "cs1": 1} in inv and {"idle2": 1, "cs2": 1} in inv
    assert {"cs1": 1, "cs2": 1, "lock": 1} in inv
    assert all(v > 0 for y in inv for v in y.values())
    _keeps(net, inv)


@settings(max_examples=80, deadline=None)
@given(random_nets())
def test_p_invariants_are_kept_by_every_firing(net: Net) -> None:
    c = compile_net(net)
    inc = c.incidence()
    basis = nullspace_basis(c)
    assert len(basis) == c.num_places - (np.linalg.matrix_rank(inc) if inc.size else 0)
    for y in [*basis, *(semiflows(c) or [])]:
        vec = np.zeros(c.num_places, dtype=np.int64)
        for p, v in y.items():
            vec[p] = v
        assert not (vec @ inc).any()
    _keeps(net, p_invariants(net))
    _keeps(net, p_invariants(net, nonnegative=False))


def test_p_invariants_of_an_mcc_net() -> None:
    net = load_pnml(MODELS / "Peterson-PT-2.pnml.gz")
    inv = p_invariants(net)
    assert inv and all(v > 0 for y in inv for v in y.values())
    _keeps(net, inv, steps=2000)


# -- the command line ------------------------------------------------------------------------

def run_cell(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "controller.cli.main", *args], capture_output=True, text=True, timeout=120, cwd=ROOT
    )


def test_cli_json_on_an_mcc_model() -> None:
    proc = run_cell("net", "analyze", str(MODELS / "Peterson-PT-2.pnml.gz"), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert (out["states"], out["edges"], out["max_tokens_in_place"], out["max_tokens_per_marking"]) == (20754, 62262, 1, 8)
    assert out["bounded"] is True and out["sound"] is None
    assert out["deadlocks"] == {"count": 0, "items": []}


def test_cli_summary_of_a_yaml_workflow_net(tmp_path: Path) -> None:
    yaml_io = pytest.importorskip("petri.yaml_io")
    tr = dict(WORKFLOW["transitions"], fail={"in": ["a"], "out": ["x"]})
    path = tmp_path / "wf.yaml"
    path.write_text(yaml_io.dump_yaml(mk({**WORKFLOW["places"], "x": 0}, tr)))
    proc = run_cell("net", "analyze", str(path))
    assert proc.returncode == 0, proc.stderr
    assert "free choices" in proc.stdout and "token data" in proc.stdout
    assert "states: 8" in proc.stdout
    assert "sound: no" in proc.stdout and "{d, x}" in proc.stdout


def cell_main(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """Run ``cell`` in this process (the entry point itself is tested by subprocess above)."""
    from controller.cli.main import main

    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_unbounded_and_max_states(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "unbounded.pnml"
    save_pnml(mk({"p": 1, "q": 0}, {"t": {"in": ["p"], "out": ["p", "q"]}}), path)
    code, out, _err = cell_main(capsys, "net", "analyze", str(path), "--json")
    assert code == 0
    assert json.loads(out)["bounded"] is False
    code, out, _err = cell_main(capsys, "net", "analyze", str(path))
    assert "bounded: no" in out and "q" in out
    code, out, err = cell_main(capsys, "net", "analyze", str(MODELS / "Peterson-PT-2.pnml.gz"), "--max-states", "50")
    assert code == 1
    assert "--max-states" in err and "stopped" in out


def test_cli_bad_files_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.pnml"
    bad.write_text('<?xml version="1.0"?>\n<pnml>\n<net id="n">\n<arc id="a" source="x" target="y"/>\n</net>\n</pnml>\n')
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("net: n\nplaces:\n  p: {tokens: [1\n")
    other = tmp_path / "net.txt"
    other.write_text("hello")
    cases = ((str(bad),), (str(tmp_path / "missing.pnml"),), (str(bad), "--max-states", "0"), (str(bad_yaml),), (str(other),))
    for args in cases:
        code, _out, err = cell_main(capsys, "net", "analyze", *args)
        assert code == 2
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("cell: error: "), err
    code, _out, err = cell_main(capsys, "net", "analyze", str(bad))
    assert f"{bad}:4:" in err
    proc = run_cell("net", "analyze", str(bad))  # and through the real entry point
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
