"""petri.registry.Registry: registration, lookup, creation, lazy built-ins and entry points.

The plugins here are real modules and real ``.dist-info`` directories written to a temporary
site directory on ``sys.path``, found by ``importlib.metadata`` as an installed package would be.
"""

from __future__ import annotations

import importlib
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest

from petri.registry import DuplicateNameError, Registry, RegistryError, UnknownNameError

GROUP = "petricell_test.shapes"

BASE = '''
class Shape:
    """A test member base."""
    kind = ""
    def __init__(self, size=1.0, *, colour="red"):
        self.size = size
        self.colour = colour
'''

HEAVY = '''
"""Stands for a module that is expensive to import (torch): the test checks when it is."""
from shapes_base import Shape


class Heavy(Shape):
    """Costly to import."""
    kind = "heavy"


class Misnamed(Shape):
    kind = "something_else"
'''

PLUGIN = '''
from shapes_base import Shape


class Hexagon(Shape):
    """Six sides."""


class Octagon(Shape):
    """Eight sides."""


class NotAShape:
    pass

'''


def dist(site: Path, name: str, entry_points: str) -> None:
    """Write the ``.dist-info`` of an installed distribution ``name`` with ``entry_points``."""
    info = site / f"{name.replace('-', '_')}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{GROUP}]\n{textwrap.dedent(entry_points)}")


@pytest.fixture
def site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A site directory on ``sys.path`` holding the base, a heavy module and a plugin package."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "shapes_base.py").write_text(textwrap.dedent(BASE))
    (site / "shapes_heavy.py").write_text(textwrap.dedent(HEAVY))
    (site / "shapes_plugin.py").write_text(textwrap.dedent(PLUGIN))
    monkeypatch.syspath_prepend(str(site))
    yield site
    for mod in ("shapes_base", "shapes_heavy", "shapes_plugin"):
        sys.modules.pop(mod, None)


@pytest.fixture
def base(site: Path) -> type:
    return importlib.import_module("shapes_base").Shape


@pytest.fixture
def reg(base: type) -> Registry:
    return Registry("shape", base, group=GROUP, builtins={"heavy": "shapes_heavy:Heavy"})


def test_register_as_decorator_and_as_call(reg: Registry, base: type) -> None:
    @reg.register
    class Circle(base):
        kind = "circle"

    @reg.register("square")
    class Square(base):
        pass

    class Triangle(base):
        pass

    assert reg.register("triangle", Triangle) is Triangle
    assert (Square.kind, Triangle.kind) == ("square", "triangle")
    assert reg.get("circle") is Circle
    assert reg.names() == ["circle", "heavy", "square", "triangle"]
    assert "circle" in reg and "nothing" not in reg
    assert reg.register(Circle) is Circle  # again: a no-op
    reg.unregister("circle")
    assert "circle" not in reg.names()


def test_register_refuses_what_is_not_a_member(reg: Registry, base: type) -> None:
    with pytest.raises(RegistryError, match="is not a Shape subclass"):
        reg.register("x", object)
    with pytest.raises(RegistryError, match="is not a Shape subclass"):
        reg.register("x", 42)

    class Nameless(base):
        pass

    with pytest.raises(RegistryError, match="declares no kind"):
        reg.register(Nameless)

    class Named(base):
        kind = "named"

    with pytest.raises(RegistryError, match="declares kind 'named'"):
        reg.register("other", Named)


def test_a_subclass_takes_its_own_name(reg: Registry, base: type) -> None:
    @reg.register
    class Circle(base):
        kind = "circle"

    class Ring(Circle):  # inherits kind "circle" but is not that member
        pass

    with pytest.raises(RegistryError, match="declares no kind"):
        reg.register(Ring)
    reg.register("ring", Ring)
    assert (Ring.kind, Circle.kind) == ("ring", "circle")


def test_duplicate_name_is_a_clear_error(reg: Registry, base: type) -> None:
    @reg.register
    class Circle(base):
        kind = "circle"

    class Other(base):
        kind = "circle"

    with pytest.raises(DuplicateNameError, match=r"shape name 'circle' is already taken \(by registered class"):
        reg.register(Other)
    with pytest.raises(DuplicateNameError, match=r"'heavy' is already taken \(by built-in shapes_heavy:Heavy\)"):
        reg.register("heavy", type("Light", (base,), {}))
    assert reg.get("circle") is Circle


def test_unknown_name_suggests_the_closest(reg: Registry, base: type) -> None:
    reg.register("circle", type("Circle", (base,), {}))
    with pytest.raises(UnknownNameError, match=r"unknown shape type 'circel' \(did you mean 'circle'\? known: circle, heavy\)"):
        reg.get("circel")
    with pytest.raises(UnknownNameError, match=r"unknown shape type 'zzz' \(known: circle, heavy\)$"):
        reg.create("zzz")
    with pytest.raises(KeyError):  # also a KeyError, for code that looks names up like a dict's
        reg.get("zzz")


def test_create_passes_parameters_and_refuses_unknown_ones(reg: Registry, base: type) -> None:
    reg.register("circle", type("Circle", (base,), {}))
    c = reg.create("circle", 2.0, colour="blue")
    assert (type(c).__name__, c.size, c.colour) == ("Circle", 2.0, "blue")
    with pytest.raises(RegistryError, match=r"circle: unknown parameter\(s\) \['color'\] \(did you mean 'colour'\?\); "
                                            r"parameters are \['size', 'colour'\]"):
        reg.create("circle", color="blue")


def test_builtins_are_imported_on_first_use_only(reg: Registry) -> None:
    assert "heavy" in reg.names()
    assert "heavy" in reg
    assert "shapes_heavy" not in sys.modules
    obj = reg.create("heavy", size=3)
    assert "shapes_heavy" in sys.modules
    assert type(obj).__name__ == "Heavy" and obj.kind == "heavy" and obj.size == 3


def test_a_broken_builtin_is_a_clear_error(base: type) -> None:
    reg = Registry("shape", base, builtins={"gone": "shapes_heavy:Gone", "nomod": "no_such_module_x:Y",
                                            "misnamed": "shapes_heavy:Misnamed"})
    with pytest.raises(RegistryError, match=r"shape 'gone' \(built-in shapes_heavy:Gone\) failed to load"):
        reg.get("gone")
    with pytest.raises(RegistryError, match=r"'nomod' \(built-in no_such_module_x:Y\) failed to load"):
        reg.get("nomod")
    with pytest.raises(RegistryError, match="class Misnamed declares kind 'something_else'"):
        reg.get("misnamed")


def test_entry_points_are_found_and_loaded_lazily(reg: Registry, site: Path) -> None:
    assert reg.names() == ["heavy"]  # reads the entry points: none yet
    dist(site, "shapes-extra", "hexagon = shapes_plugin:Hexagon\n")
    assert "hexagon" not in reg.names()  # installed after the registry looked
    reg.refresh()
    assert reg.names() == ["heavy", "hexagon"]
    assert "shapes_plugin" not in sys.modules
    hexagon = reg.create("hexagon", size=6)
    assert type(hexagon).__name__ == "Hexagon" and hexagon.kind == "hexagon"
    assert reg.schema()["hexagon"] == {"description": "Six sides."}


def test_refresh_forgets_removed_entry_points(reg: Registry, site: Path) -> None:
    dist(site, "shapes-extra", "hexagon = shapes_plugin:Hexagon\n")
    reg.refresh()
    assert reg.get("hexagon").__name__ == "Hexagon"
    for info in site.glob("*.dist-info"):
        for f in info.iterdir():
            f.unlink()
        info.rmdir()
    reg.refresh()
    assert reg.names() == ["heavy"]
    with pytest.raises(UnknownNameError):
        reg.get("hexagon")


def test_bad_entry_points_are_clear_errors(reg: Registry, site: Path) -> None:
    dist(site, "shapes-bad", """\
        missing = shapes_plugin:DoesNotExist
        stranger = shapes_plugin:NotAShape
        heavy = shapes_plugin:Octagon
        octagon = shapes_plugin:Octagon
    """)
    dist(site, "shapes-rival", "octagon = shapes_plugin:Hexagon\n")
    reg.refresh()
    with pytest.raises(RegistryError, match=r"shape 'missing' \(entry point shapes_plugin:DoesNotExist\) failed to load"):
        reg.get("missing")
    with pytest.raises(RegistryError, match="is not a Shape subclass"):
        reg.get("stranger")
    with pytest.raises(DuplicateNameError, match=r"'heavy' is built in \(shapes_heavy:Heavy\) and also claimed by "
                                                 r"entry point shapes_plugin:Octagon of distribution shapes-bad"):
        reg.get("heavy")
    with pytest.raises(DuplicateNameError, match=r"'octagon' is claimed by 2 entry points"):
        reg.get("octagon")


def test_registering_a_name_an_entry_point_holds_is_refused(reg: Registry, site: Path, base: type) -> None:
    dist(site, "shapes-extra", "hexagon = shapes_plugin:Hexagon\n")
    reg.refresh()
    with pytest.raises(DuplicateNameError, match=r"'hexagon' is already taken \(by entry point shapes_plugin:Hexagon"):
        reg.register("hexagon", type("Mine", (base,), {}))


def test_package_error_types(base: type) -> None:
    class AppError(Exception):
        pass

    class AppUnknown(AppError, KeyError):
        pass

    reg = Registry("widget", base, error=AppError, unknown=AppUnknown, duplicate=AppError)
    with pytest.raises(AppUnknown, match="unknown widget type 'x'"):
        reg.get("x")
    with pytest.raises(AppError, match="not a Shape subclass"):
        reg.register("x", object)
    reg.register("w", type("W", (base,), {}))
    with pytest.raises(AppError, match="already taken"):
        reg.register("w", type("W2", (base,), {}))


def test_skills_and_classifiers_are_registries() -> None:
    import classifiers
    import skills

    for reg, group in ((skills.SKILLS, "petricell.skills"), (classifiers.CLASSIFIERS, "petricell.classifiers")):
        assert isinstance(reg, Registry) and reg.group == group
        assert {"get", "names", "create", "register", "schema", "refresh"} <= set(dir(reg))
