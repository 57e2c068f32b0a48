"""Issue 16's experiments: learning exception strategies in the single-arm cell (seeds 001, 000).

Each runs the cell's learning net (``cell run --learning``: seed 001's straight insertion,
failures to ``nets/exception_learning.yaml``) against the simulator, with its own strategy
store, through :mod:`controller.runner` only:

``seed001``
    seed 001 section VI: the peg grasped off along y; four grasps are demonstrated (the
    simulated operator), then trials at offsets uniform over their range with no operator: the
    success rate of the generalised strategies (paper: 82% of 50). Seed 001's grasps were 3 mm
    apart around the correct one (+-1.5, +-4.5 mm) and all four failed; here the compliant
    insertion slides a peg up to about 1.7 mm off over the chamfer, so +-1.5 mm never fails
    (measured: those two cycles inserted straight, leaving one demonstration per side and the
    trials between 1.8 and 2.7 mm off failed). The four demonstrated grasps are therefore the
    failing ones 3 mm apart on each side, +-2 and +-5 mm, and the trials uniform over +-5 mm.
    The hole's chamfer is set to ``chamfer_m`` in memory (0.5 mm, seed 001's Cranfield hole:
    with the shipped 1.5 mm one a peg 2 mm off slides in too).
``seed000``
    seed 000 section 4.3: the hole 6 mm off in -x is demonstrated, repeated (the stored
    strategy solves it), 4 mm off in +x demonstrated, then 5 mm in -x solved by LWR over
    the stored strategies with no operator: solved or not, per step. With a context forest
    (``--context-model``: seed 000's, trained without the 5 mm cases) each failure is named and
    the strategies of its direction are the candidates (``nets/pih_learn_context.yaml``).
``autonomy``
    episodes with the hole off in a random direction at a random radius (3-5 mm): per
    episode, whether the failure was solved without a demonstration and how many
    demonstrations were stored so far; the fraction of failures solved without one after
    the first 20 demonstrations.

    python -m experiments.learning seed001 --trials 50 --out data/learning/seed001.json
    python -m experiments.learning autonomy --episodes 200 --out data/learning/autonomy.json

Every experiment keeps its store in ``--work`` (made fresh: an old store would make it
another experiment). The JSON written is :func:`public_results`' part for ``docs/results.json``.
"""

from __future__ import annotations

import argparse
import copy
import json
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CELL = ROOT / "cells" / "pih_single_arm.yaml"
PAPER = {"seed001_success_rate": 0.82, "seed001_trials": 50}


class LearningExperimentError(RuntimeError):
    """An experiment that cannot run (a bad cell, a run that ended early); one line."""


# -- the cell, configured in memory ---------------------------------------------------------------


#: the learning net that also names each failure's context (seed 000 section 4.3)
CONTEXT_NET = "nets/pih_learn_context.yaml"


def with_context(cell: Any, model: Path) -> Any:
    """``cell`` whose learning net names each failure with the ``pct`` forest in ``model``
    (:data:`CONTEXT_NET`: an ``observe`` skill and a ``failure_context`` classifier added)."""
    from controller.runner import with_instances

    model = Path(model).resolve()
    return with_instances(
        cell, skills={"observe": {"type": "observe", "params": {"camera": cell.spec.hardware.camera.name}}},
        classifiers={"failure_context": {"type": "pct", "model": str(model)}},
        learning_net=CONTEXT_NET, roots=[model.parent])


def configure(cell_path: str | Path, store: Path, *, errors: dict[str, Any], demonstrator: str = "sim",
              chamfer_m: float | None = None, profile: str | None = None, context_model: Path | None = None) -> Any:
    """The cell running its learning net with ``errors`` (``run.errors``), its store at
    ``store``, the demonstrator set and, if given, the hole's chamfer and the context forest
    that names each failure (:func:`with_context`); the file is untouched."""
    from controller.runner import RunError, load, with_learning, with_profile

    try:
        base = with_profile(load(cell_path), profile)
        cell = with_learning(base if context_model is None else with_context(base, context_model))
    except RunError as exc:
        raise LearningExperimentError(str(exc)) from None
    spec = cell.spec
    if spec.hardware.sim is None:
        raise LearningExperimentError(f"{cell_path}: not a simulated cell: the experiments need its ground truth")
    assert spec.learning is not None  # with_learning checked
    update: dict[str, Any] = {
        "learning": spec.learning.model_copy(update={"store": str(store.resolve()), "demonstrator": demonstrator}),
        "run": spec.run.model_copy(update={"errors": type(spec.run.errors).model_validate(errors)}),
        # the store is the experiment's, outside the cell's directories
        "paths": spec.paths.model_copy(update={"roots": [*spec.paths.roots, str(store.resolve().parent)]}),
    }
    if chamfer_m is not None:
        sim = spec.hardware.sim
        hole = sim.hole.model_copy(update={"chamfer": float(chamfer_m)})
        update["hardware"] = spec.hardware.model_copy(update={"sim": sim.model_copy(update={"hole": hole})})
    out = copy.copy(cell)
    out.spec = spec.model_copy(update=update)
    return out


def run_cycles(cell: Any, cycles: int, seed: int, runs: Path,
               progress: Callable[[Any], None] | None = None) -> list[Any]:
    """Run ``cycles`` cycles of ``cell`` (seeds from ``seed``) on a free loopback port (never the
    cell's own: another run may be using it); their results."""
    from bus.testing import free_port
    from controller.runner import RunError, run_completed

    try:
        return run_completed(cell, cycles=cycles, seed=seed, each=progress, runs_root=runs, record=False,
                             endpoint=f"tcp/127.0.0.1:{free_port()}").results
    except RunError as exc:
        raise LearningExperimentError(str(exc)) from None


def episode(result: Any) -> dict[str, Any]:
    """What the loop did in one cycle: failed at all, found a strategy, was taught, succeeded."""
    from controller.runner import cycle_learning

    c = cycle_learning(result)
    inj = result.injection
    return {"cycle": result.cycle, "success": bool(result.success), "failed": bool(c["reached"]),
            "found": bool(c["found"]), "demonstrated": c["demonstrated"],
            "hole_offset_mm": [round(1000 * v, 3) for v in inj.get("hole_offset_m") or (0.0, 0.0)],
            "grasp_offset_mm": [round(1000 * v, 3) for v in inj.get("grasp_offset_m") or (0.0, 0.0, 0.0)],
            "steps": result.steps}


def _fresh(work: Path) -> Path:
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    return work / "strategies.sqlite"


# -- seed 001, section VI -----------------------------------------------------------------------------


def seed001(cell_path: str | Path, work: Path, *, demo_offsets_m: Sequence[float] = (-0.005, -0.002, 0.002, 0.005),
            trials: int = 50, seed: int = 0, chamfer_m: float | None = 0.0005, profile: str | None = None,
            progress: Callable[[Any], None] | None = None) -> dict[str, Any]:
    """Four grasps demonstrated, then ``trials`` at uniform offsets over their range, no operator."""
    store = _fresh(work)
    lo, hi = min(demo_offsets_m), max(demo_offsets_m)
    t0 = time.monotonic()
    taught = run_cycles(configure(cell_path, store, errors={"pattern": "grasp_line", "axis": "y",
                                                            "values_m": list(demo_offsets_m)},
                                  chamfer_m=chamfer_m, profile=profile),
                        len(demo_offsets_m), seed, work / "runs", progress)
    tried = run_cycles(configure(cell_path, store, errors={"pattern": "grasp_line", "axis": "y", "range_m": [lo, hi]},
                                 demonstrator="none", chamfer_m=chamfer_m, profile=profile),
                       trials, seed + 1000, work / "runs", progress)
    eps = [episode(r) for r in tried]
    return {"success_rate": round(sum(e["success"] for e in eps) / len(eps), 4), "trials": len(eps),
            "demonstrations": sum(episode(r)["demonstrated"] for r in taught),
            "demonstrated_offsets_mm": [1000 * v for v in demo_offsets_m],
            "failed_first": sum(e["failed"] for e in eps), "generalised": sum(e["found"] for e in eps),
            "chamfer_mm": None if chamfer_m is None else 1000 * chamfer_m, "profile": profile or "nominal",
            "wall_s": round(time.monotonic() - t0, 1), "episodes": eps,
            "paper": {"success_rate": PAPER["seed001_success_rate"], "trials": PAPER["seed001_trials"]}}


# -- seed 000, section 4.3 -----------------------------------------------------------------------------

#: (what, hole offset (m), operator present): seed 000 section 4.3's steps
SEED000_STEPS = (("x/-/6 demonstrated", (-0.006, 0.0), True), ("x/-/6 repeated", (-0.006, 0.0), False),
                 ("x/+/4 demonstrated", (0.004, 0.0), True), ("x/-/5 by LWR", (-0.005, 0.0), False))


def seed000(cell_path: str | Path, work: Path, *, seed: int = 0, profile: str | None = None,
            context_model: Path | None = None, progress: Callable[[Any], None] | None = None) -> dict[str, Any]:
    """Seed 000 section 4.3's sequence; each step its own cycle on the one store. With
    ``context_model`` (a ``pct`` forest with its recipe, as the paper's trained without the 5 mm
    cases) each failure is named by it and strategies are looked up by their direction
    (``x``, ``x-``) before the context vector; without, by the context vector alone."""
    store = _fresh(work)
    steps = []
    for i, (what, offset, operator) in enumerate(SEED000_STEPS):
        cell = configure(cell_path, store, errors={"pattern": "fixed", "offset_m": list(offset)},
                         demonstrator="sim" if operator else "none", profile=profile, context_model=context_model)
        (r,) = run_cycles(cell, 1, seed + i, work / "runs", progress)
        e = episode(r)
        step = {"step": what, "solved": e["success"], "demonstrated": bool(e["demonstrated"]),
                "from_store": e["found"] and not e["demonstrated"], "hole_offset_mm": e["hole_offset_mm"]}
        if context_model is not None:
            step["context"] = next((s["data"].get("labels") for s in r.skills if s["kind"] == "recall_strategy"), None)
        steps.append(step)
    return {"steps": steps, "solved": [s["solved"] for s in steps], "profile": profile or "nominal",
            "context_model": None if context_model is None else str(context_model)}


# -- the autonomy curve -----------------------------------------------------------------------------


def autonomy(cell_path: str | Path, work: Path, *, episodes: int = 200, seed: int = 0, radius_m: float = 0.004,
             jitter_m: float = 0.001, after: int = 20, profile: str | None = None,
             progress: Callable[[Any], None] | None = None) -> dict[str, Any]:
    """``episodes`` cycles with random hole errors on one store; the curve and the fraction of
    failures solved without a demonstration once ``after`` demonstrations were stored."""
    store = _fresh(work)
    cell = configure(cell_path, store, errors={"pattern": "random", "radius_m": radius_m, "jitter_m": jitter_m},
                     profile=profile)
    t0 = time.monotonic()
    eps = [episode(r) for r in run_cycles(cell, episodes, seed, work / "runs", progress)]
    curve, demos = [], 0
    later = []
    for e in eps:
        before = demos
        demos += e["demonstrated"]
        solo = e["failed"] and e["success"] and not e["demonstrated"]
        curve.append({"episode": e["cycle"], "failed": e["failed"], "solved_without_demonstration": solo,
                      "success": e["success"], "demonstrations": demos})
        if e["failed"] and before >= after:
            later.append(solo)
    return {"curve": curve, "episodes": len(eps), "demonstrations": demos,
            f"after_{after}_demonstrations": round(sum(later) / len(later), 4) if later else None,
            "failures_after": len(later), "success_rate": round(sum(e["success"] for e in eps) / len(eps), 4),
            "errors": {"pattern": "random", "radius_mm": 1000 * radius_m, "jitter_mm": 1000 * jitter_m},
            "profile": profile or "nominal", "wall_s": round(time.monotonic() - t0, 1)}


# -- docs/results.json and docs/results.md -------------------------------------------------------------


def public_results(figures: dict[str, Any]) -> dict[str, Any]:
    """The keys issue 16 asks ``docs/results.json`` to carry, from the experiments' figures
    (``{"seed001": ..., "seed000": ..., "autonomy": ...}``, any subset)."""
    out: dict[str, Any] = {}
    if "seed001" in figures:
        f = figures["seed001"]
        out["seed001"] = {"success_rate": f["success_rate"], "trials": f["trials"], "demonstrations": f["demonstrations"],
                          "profile": f["profile"], "paper": f["paper"]}
    for key, f in figures.items():  # the same under other profiles: seed001_<profile>
        if key.startswith("seed001_"):
            out.setdefault("seed001", {})[f["profile"]] = {"success_rate": f["success_rate"], "trials": f["trials"],
                                                           "demonstrations": f["demonstrations"]}
    if "seed000" in figures:
        out["seed000_sec43"] = {"solved": figures["seed000"]["solved"],
                                "steps": [s["step"] for s in figures["seed000"]["steps"]],
                                "directions": [s.get("context") for s in figures["seed000"]["steps"]]}
    if "autonomy" in figures:
        a = figures["autonomy"]
        out["autonomy"] = {"curve": [{"solved_without_demonstration": c["solved_without_demonstration"],
                                      "demonstrations": c["demonstrations"], "failed": c["failed"]} for c in a["curve"]],
                           "after_20_demonstrations": a.get("after_20_demonstrations"), "episodes": a["episodes"]}
    return out


def section(figures: dict[str, Any]) -> str:
    """The markdown of the experiments, each figure beside the paper's."""
    lines = ["## Learning exception strategies (issue 16; seeds 001 and 000)", "",
             "The single-arm cell's learning net (`cell run --learning`: seed 001's straight insertion, "
             "failures to `cells/nets/exception_learning.yaml`), each experiment on a store of its own "
             "(`experiments/learning.py`).", ""]
    for key in sorted(k for k in figures if k == "seed001" or k.startswith("seed001_")):
        f = figures[key]
        lines += [f"Seed 001 section VI ({f['profile']}): the peg grasped off along y; the grasps at "
                  f"{', '.join(f'{v:+.1f}' for v in f['demonstrated_offsets_mm'])} mm failed and were demonstrated "
                  f"({f['demonstrations']} demonstrations; hole chamfer {f['chamfer_mm']} mm), then {f['trials']} "
                  "trials at uniform offsets in that range with no operator. Seed 001's four grasps were 3 mm apart "
                  "around the correct one; here a peg up to about 1.7 mm off slides in over the chamfer, so the "
                  "four are the failing grasps 3 mm apart on each side (`experiments/learning.py`).", "",
                  "| | this sim | seed 001 |", "| --- | --- | --- |",
                  f"| success rate | {100 * f['success_rate']:.0f}% of {f['trials']} | {100 * f['paper']['success_rate']:.0f}% of "
                  f"{f['paper']['trials']} |",
                  f"| trials that failed first and were generalised | {f['generalised']} of {f['failed_first']} | |", ""]
    if "seed000" in figures:
        named = figures["seed000"].get("context_model") is not None
        lines += ["Seed 000 section 4.3: each step one cycle on one store. "
                  + ("Each failure is named by the `pct` forest of the seed 000 campaign trained without its 5 mm "
                     "cases, as the paper's was (`nets/pih_learn_context.yaml`); strategies are looked up among "
                     "those of the named direction (level 2), then by the context vector."
                     if named else "Strategies are looked up by the context vector alone (no context forest)."),
                  "", "| step | solved | how | direction named |", "| --- | --- | --- | --- |"]
        for s in figures["seed000"]["steps"]:
            how = "demonstrated" if s["demonstrated"] else "from the store" if s["from_store"] else "-"
            ctx = "/".join(s.get("context") or []) or "-"
            lines.append(f"| {s['step']} | {'yes' if s['solved'] else 'no'} | {how} | {ctx} |")
        lines.append("")
    if "autonomy" in figures:
        a = figures["autonomy"]
        after = a.get("after_20_demonstrations")
        lines += [f"Autonomy over {a['episodes']} episodes, the hole {a['errors']['radius_mm']:.0f} +- "
                  f"{a['errors']['jitter_mm']:.0f} mm off in a random direction ({a['profile']}): "
                  f"{a['demonstrations']} demonstrations in all; after the first 20, "
                  + (f"{100 * after:.0f}% of {a['failures_after']} failures were solved without one (goal 90%)."
                     if after is not None else "no failures followed."), "",
                  "| episodes | failures | solved without a demonstration | demonstrations so far |",
                  "| --- | --- | --- | --- |"]
        curve = a["curve"]
        for start in range(0, len(curve), max(1, len(curve) // 10)):
            chunk = curve[start:start + max(1, len(curve) // 10)]
            lines.append(f"| {chunk[0]['episode']}-{chunk[-1]['episode']} | {sum(c['failed'] for c in chunk)} | "
                         f"{sum(c['solved_without_demonstration'] for c in chunk)} | {chunk[-1]['demonstrations']} |")
        lines.append("")
    return "\n".join(lines)


# -- the command line ---------------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.learning", description=__doc__.split("\n\n")[0])
    p.add_argument("experiment", choices=("seed001", "seed000", "autonomy"))
    p.add_argument("--cell", type=Path, default=DEFAULT_CELL)
    p.add_argument("--work", type=Path, default=Path("data/learning/work"), help="the store and the runs (made fresh)")
    p.add_argument("--out", type=Path, help="write the figures (JSON) here too")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--profile", default=None)
    p.add_argument("--context-model", type=Path, default=None,
                   help="seed000: a pct forest with its recipe (experiments.seed000 --save-model) that names each failure")
    p.add_argument("--trials", type=int, default=50)
    p.add_argument("--episodes", type=int, default=200)
    args = p.parse_args(argv)
    if args.trials < 1 or args.episodes < 1 or args.seed < 0:
        print("experiments.learning: --trials and --episodes must be >= 1, --seed >= 0", file=sys.stderr)
        return 2

    def show(r: Any) -> None:
        e = episode(r)
        print(f"cycle {e['cycle']}: {'success' if e['success'] else 'failed'}"
              f"{' (demonstrated)' if e['demonstrated'] else ' (from the store)' if e['found'] else ''}",
              file=sys.stderr, flush=True)

    work = args.work / args.experiment
    try:
        if args.experiment == "seed001":
            figures = seed001(args.cell, work, trials=args.trials, seed=args.seed, profile=args.profile, progress=show)
        elif args.experiment == "seed000":
            figures = seed000(args.cell, work, seed=args.seed, profile=args.profile, progress=show,
                              context_model=args.context_model)
        else:
            figures = autonomy(args.cell, work, episodes=args.episodes, seed=args.seed, profile=args.profile,
                               progress=show)
    except LearningExperimentError as exc:
        print(f"experiments.learning: {exc}", file=sys.stderr)
        return 2
    text = json.dumps(figures, indent=1)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
