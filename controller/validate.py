"""``cell validate CELL.yaml``: everything that can be checked before a cell touches a robot.

Shape (every key known and typed, the ``hardware.sim`` and ``bus`` blocks included) comes
from :mod:`controller.cellfile`; here: Zenoh accepts the ``bus:`` block, skills exist
and accept their parameters, arms and sensors exist, the nets validate against the
controller's environment, every place's action is a skill instance whose merged parameters
are valid, every classifier loads, and every guard's classifier exists, reads sensors the cell
has, and can give the labels the guard compares with. Each problem is ``FILE:LINE:COL: ...``.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import classifiers
import petri
import skills
from classifiers.context_input import attach_recipe
from controller.cellfile import Cell, CellError, load_cell
from controller.environment import build_environment
from controller.forcelimits import over_limit
from controller.guards import GuardBank, scan
from controller.streams import StreamBank, scan_states
from skills import Readings

log = logging.getLogger("controller.validate")

#: directories a run log may never go into (nor below, but ``/`` itself only as itself)
SYSTEM_DIRS = ("/etc", "/usr", "/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32", "/proc", "/sys",
               "/dev", "/boot", "/run", "/var/lib", "/var/cache", "/var/spool", "/var/log", "/snap")


def load_models(cell: Cell) -> tuple[dict[str, Any], list[str]]:
    """Load every classifier of the cell: ``({name: model}, problems)``."""
    models: dict[str, Any] = {}
    problems: list[str] = []
    for name, c in cell.spec.classifiers.items():
        where = cell.where("classifiers", name, "type")
        # a sequence model (classifiers.SEQUENCES) is a stream the nets read with state('name')
        sequence = c.type in classifiers.SEQUENCES
        try:
            (classifiers.SEQUENCES if sequence else classifiers.CLASSIFIERS).get(c.type)
        except classifiers.ClassifierError as exc:
            problems.append(f"{where}: classifiers.{name}.type: {exc}")
            continue
        if c.model is None:
            problems.append(f"{cell.where('classifiers', name)}: classifiers.{name}: needs a trained "
                            "model directory (model: ...)")
            continue
        path = cell.resolve(c.model)
        try:
            model = classifiers.load_sequence(path) if sequence else attach_recipe(classifiers.load(path), path)
        except (classifiers.ClassifierError, OSError, ValueError) as exc:
            problems.append(f"{cell.where('classifiers', name, 'model')}: classifiers.{name}.model: {exc}")
            continue
        if getattr(model, "kind", c.type) != c.type:
            problems.append(f"{cell.where('classifiers', name, 'model')}: classifiers.{name}: the model "
                            f"in {c.model} is a {model.kind!r}, not a {c.type!r}")
            continue
        if c.hierarchy is not None:
            problem = hierarchy_problem(c.hierarchy, model)
            if problem is not None:
                problems.append(f"{cell.where('classifiers', name, 'hierarchy')}: classifiers.{name}.hierarchy: {problem}")
                continue
        models[name] = model
    return models, problems


def hierarchy_problem(tree: Any, model: Any) -> str | None:
    """Why the cell's ``hierarchy:`` of a classifier is not its model's (None: it is)."""
    from classifiers.pct import Hierarchy

    try:
        cell_h = Hierarchy.from_tree(tree) if isinstance(tree, dict) else Hierarchy.from_tree({str(n): None for n in tree})
    except (ValueError, TypeError) as exc:
        return f"not a class hierarchy: {exc}"
    model_h = getattr(model, "class_hierarchy", None)
    if model_h is None:
        return "the model is not hierarchical (a pct model is)"
    ours, theirs = set(cell_h.nodes), set(model_h.nodes)
    if ours == theirs:
        return None
    missing, extra = sorted(ours - theirs), sorted(theirs - ours)
    parts = ([f"the model lacks {', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''}"] if missing else []) + \
            ([f"the model also has {', '.join(extra[:4])}{' ...' if len(extra) > 4 else ''}"] if extra else [])
    return "; ".join(parts)


def check_cell(path: str | Path) -> list[str]:
    """Every problem of the cell file at ``path`` (empty: valid)."""
    try:
        cell = load_cell(path)
    except CellError as exc:
        return exc.problems
    return check_loaded(cell)[1]


def check_loaded(cell: Cell) -> tuple[dict[str, Any], list[str]]:
    """Semantic checks of a loaded cell; returns the loaded models too."""
    spec = cell.spec
    problems: list[str] = _check_bus(cell)
    arms = set(spec.arm_names())
    sensors = spec.sensor_names()
    for i, s in enumerate(spec.hardware.ft_sensors):
        if s.mount not in arms and s.mount != "fixture":
            problems.append(f"{cell.where('hardware', 'ft_sensors', i, 'mount')}: sensor {s.name}: mount {s.mount!r} "
                            f"is neither an arm ({', '.join(sorted(arms))}) nor 'fixture'")
    for name, sk in spec.skills.items():
        if sk.arm is not None and sk.arm not in arms:
            problems.append(f"{cell.where('skills', name, 'arm')}: skills.{name}.arm: no arm {sk.arm!r} "
                            f"(arms: {', '.join(sorted(arms))})")
        try:
            skills.check_params(sk.type, sk.params)
        except skills.SkillError as exc:
            if exc.incomplete:
                continue  # the places that run it supply the rest (checked below)
            key = ("skills", name, "type") if "unknown skill" in str(exc) else ("skills", name, "params", *exc.key)
            problems.append(f"{cell.where(*key)}: skills.{name}: {exc}")

    problems += _check_runs_dir(cell)
    problems += _check_learning(cell)
    for name, sk in spec.skills.items():
        problems += _check_forces(
            cell, name, sk.params,
            lambda key, name=name, sk=sk: cell.where("skills", name, *(("params", key) if key in sk.params else ())),
            f"skills.{name}")

    models, model_problems = load_models(cell)
    problems += model_problems

    net_path = cell.resolve(spec.nets.main)
    env = build_environment(spec)
    net_problems = petri.validate(net_path, env, roots=cell.roots)
    problems += [str(p) for p in net_problems]
    if net_problems:
        return models, problems
    net = petri.load(net_path, roots=cell.roots)
    problems += _check_actions(cell, net)
    if spec.nets.learning is not None:  # the net `cell run --learning` runs: checked the same way
        learning_path = cell.resolve(spec.nets.learning)
        learning_problems = [str(p) for p in petri.validate(learning_path, env, roots=cell.roots)]
        problems += learning_problems
        if not learning_problems:
            problems += _check_actions(cell, petri.load(learning_path, roots=cell.roots))
    streams = {n: m for n, m in models.items() if isinstance(m, classifiers.SequenceModel)}
    try:
        stream_bank = StreamBank(streams, inputs={n: c.inputs for n, c in spec.classifiers.items()})
        problems += [f"{cell.where('classifiers')}: {p}" for p in stream_bank.check(scan_states(net), sensors)]
    except ValueError as exc:
        problems.append(f"{cell.where('classifiers')}: {exc}")
    bank = GuardBank({n: m for n, m in models.items() if n not in streams}, Readings(sensors),
                     inputs={n: c.inputs for n, c in spec.classifiers.items()}, bindings=spec.bindings)
    calls = scan(net)
    known_t = {t for n in net_tree(net) for t in n.transitions}
    for tid, classifier in spec.bindings.items():
        if tid not in known_t:
            problems.append(f"{cell.where('bindings', tid, key=True)}: bindings.{tid}: the nets have no "
                            "transition of that name")
        elif classifier not in spec.classifiers:
            problems.append(f"{cell.where('bindings', tid)}: bindings.{tid}: no classifier {classifier!r}")
    loaded = [c for c in calls if bank.bound(c.transition, c.classifier) in models]
    missing = [c for c in calls if bank.bound(c.transition, c.classifier) not in spec.classifiers]
    for c in missing:
        problems.append(f"{net_path}: transition {c.transition}: {c.where} calls classifier "
                        f"{c.classifier!r}, which the cell file does not define")
    problems += [f"{cell.where('classifiers')}: {p}" for p in bank.check(loaded, sensors)]
    return models, problems


def _check_bus(cell: Cell) -> list[str]:
    """Zenoh takes the ``bus:`` block (its ``zenoh:`` keys are Zenoh's to judge: unknown keys,
    bad values), as the driver and as any other process of the cell."""
    from bus.errors import BusConfigError
    from bus.session import session_config
    from controller.security.policy import insecure_listen

    problems = []
    why = insecure_listen(cell.spec.bus.settings())
    if why:  # cell run refuses it unless --allow-insecure-listen (docs/security.md §3)
        logging.getLogger("controller.validate").warning("%s: %s", cell.where("bus"), why)
    for listen_by_default in (True, False):
        try:
            # as the driver and as the controller: identities of bus.security's keys, if any
            session_config(cell.spec.bus.settings(), listen_by_default=listen_by_default,
                           identity="driver" if listen_by_default else "controller")
        except BusConfigError as exc:
            # "bus.zenoh.a/b: message": the nearest written key of that path
            head, _, message = str(exc).partition(": ")
            path = head.split(".", 2)[:2] if head.startswith("bus.zenoh.") else head.split(".")
            problems.append(f"{cell.where(*path)}: {exc}" if message else f"{cell.where('bus')}: {exc}")
            break
    return problems


def net_tree(net: petri.Net) -> list[petri.Net]:
    """``net`` and every subnet under it, each once."""
    out, stack, seen = [], [net], set()
    while stack:
        n = stack.pop()
        if id(n) in seen:
            continue
        seen.add(id(n))
        out.append(n)
        stack += list(n.subnets.values())
    return out


def _check_actions(cell: Cell, net: petri.Net) -> list[str]:
    """Every place's action is a skill instance, and the merged literal parameters are valid."""
    problems = []
    for n in net_tree(net):
        for place in n.places.values():
            action = place.action
            if action is None:
                continue
            inst = cell.spec.skills.get(action.name)
            if inst is None:
                continue  # petri's validation already reports an unknown action
            literal = {k: v for k, v in action.params.items() if not (isinstance(v, str) and v.startswith("="))}
            exprs = {k for k in action.params if k not in literal}
            params = {**inst.params, **literal}
            if literal:
                at = str(action.pos or place.pos)
                problems += _check_forces(cell, action.name, literal, lambda _key, at=at: at,
                                          f"place {place.id}: action {action.name}", defaults=False)
            try:
                params_model = skills.get(inst.type).Params
                if exprs:
                    # values computed from tokens are checked when the place runs; here the
                    # keys they set must at least exist
                    unknown = sorted(exprs - set(params_model.model_fields))
                    if unknown:
                        raise skills.SkillError(f"{inst.type}: {unknown[0]}: unknown parameter")
                    continue
                skills.check_params(inst.type, params)
            except skills.SkillError as exc:
                where = action.pos or place.pos
                problems.append(f"{where}: place {place.id}: action {action.name}: {exc}")
    return problems


def _check_forces(cell: Cell, name: str, params: dict[str, Any], locate: Callable[[str], str], what: str,
                  defaults: bool = True) -> list[str]:
    """Every force and torque parameter of skill instance ``name`` (those written, and with
    ``defaults`` its skill's defaults) within the safety limits its arm's sensors trip at
    (:mod:`controller.forcelimits`), unless the instance says ``allow_over_limit: REASON``
    (then a logged warning)."""
    inst = cell.spec.skills.get(name)
    problems = []
    for over in over_limit(cell.spec, name, params, defaults=defaults, what=what):
        if inst is not None and inst.allow_over_limit:
            log.warning("%s: %s; allowed by skills.%s.allow_over_limit: %s", cell.where("skills", name,
                        "allow_over_limit"), over.text, name, inst.allow_over_limit)
            continue
        problems.append(f"{locate(over.key)}: {over.text}; lower it, raise safety limits, or set "
                        f"skills.{name}.allow_over_limit: REASON")
    return problems


#: the skills that need the cell file's learning: block (skills/learning/loop.py)
LEARNING_SKILLS = frozenset({"recall_strategy", "demonstration", "strategy_outcome"})


def learning_store(cell: Cell) -> Path | None:
    """The strategy store the cell's ``learning.store`` names (None: no learning block)."""
    return cell.resolve(cell.spec.learning.store) if cell.spec.learning is not None else None


def _check_learning(cell: Cell) -> list[str]:
    """The learning block's store lies inside the cell's directories (it is written to) and
    is a file or can be made one; skills of the loop need the block."""
    spec = cell.spec
    if spec.learning is None:
        return [f"{cell.where('skills', name, 'type')}: skills.{name}: a {sk.type} skill needs the cell "
                "file's learning: block (the strategy store)" for name, sk in spec.skills.items()
                if sk.type in LEARNING_SKILLS]
    known = spec.sensor_names()
    unknown = [s for s in spec.learning.sensors or () if s not in known]
    if unknown:
        return [f"{cell.where('learning', 'sensors')}: learning.sensors: no F/T sensor {unknown[0]!r} "
                f"(sensors: {', '.join(known)})"]
    where = f"{cell.where('learning', 'store')}: learning.store"
    path = learning_store(cell)
    assert path is not None
    if not any(path == r or r in path.parents for r in cell.roots):
        return [f"{where}: {spec.learning.store!r} is outside the cell's directories (its own and paths.roots)"]
    if path.exists() and not path.is_file():
        return [f"{where}: {path} exists and is not a file"]
    if path.exists():  # a store made by someone else, or a file that is no store: said here, not mid-run
        from skills.learning.store import SqliteStore, StoreError

        try:
            SqliteStore(path, create=False).close()
        except StoreError as exc:
            return [f"{where}: {exc}"]
    probe = path.parent
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if not probe.is_dir():
        return [f"{where}: {probe} is not a directory"]
    return []


def _check_runs_dir(cell: Cell) -> list[str]:
    """``run.runs_dir`` (relative to the current directory): see :func:`runs_dir_problem`."""
    problem = runs_dir_problem(cell.spec.run.runs_dir)
    return [f"{cell.where('run', 'runs_dir')}: run.runs_dir: {problem}"] if problem else []


def runs_dir_problem(text: str | Path) -> str | None:
    """Why ``text`` cannot hold run logs (``None``: it can): it must be, or be makeable as, a
    writable directory, and be no system directory (:data:`SYSTEM_DIRS`, or ``/``). For a
    directory given another way too (``cell run --runs``)."""
    path = Path(os.path.abspath(Path(text).expanduser()))
    try:
        real = path.resolve()
    except (OSError, RuntimeError) as exc:  # RuntimeError: a symlink loop
        return f"{str(text)!r} cannot be resolved: {exc}"
    for p in {path, real}:
        s = p.as_posix()
        if s == "/" or any(s == d or s.startswith(d + "/") for d in SYSTEM_DIRS):
            return f"{str(text)!r} is a system directory ({s}); run logs go elsewhere"
    probe = real
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        return f"{str(text)!r}: {probe} is not a directory"
    if not os.access(probe, os.W_OK | os.X_OK):
        return f"{str(text)!r}: {probe} is not writable"
    return None
