"""Net files: :func:`load` reads one by its extension, :func:`validate` reports every problem.

They sit together, above the readers (:mod:`petri.yaml_io`, :mod:`petri.pnml`) and the
semantic checks (:mod:`petri.validate`), so that none of those needs to import the others or
the package root.
"""

from __future__ import annotations

from pathlib import Path

from petri.env import Environment
from petri.errors import NetError
from petri.model import Net
from petri.validate import check_net, unique_sorted
from petri.yaml_io import load_yaml, read_yaml_file

YAML_SUFFIXES = (".yaml", ".yml")
PNML_SUFFIXES = (".pnml", ".pnml.gz")


def load(path: str | Path, roots: tuple[Path, ...] | None = None, explicit: bool = False) -> Net:
    """Read a net file, by extension: ``.yaml``/``.yml`` (petricell's format) or
    ``.pnml``/``.pnml.gz`` (ISO/IEC 15909-2 P/T nets). Raises :class:`NetError`.

    Every read is bounded (:mod:`petri.limits`); subnet files must lie inside ``roots``
    (default: the net file's directory); ``explicit`` says the user named ``path`` on the
    command line, so it may be other than a regular file (a FIFO, ``/dev/stdin``)."""
    name = str(path).lower()
    if name.endswith(YAML_SUFFIXES):
        return load_yaml(path, roots=roots, explicit=explicit)
    if name.endswith(PNML_SUFFIXES):
        from petri.pnml import load_pnml  # the PNML reader is loaded on first use

        return load_pnml(path, explicit=explicit)
    raise NetError("unknown net file type: expected .yaml, .yml, .pnml or .pnml.gz", file=str(path))


def validate(
    source: str | Path | Net,
    env: Environment | None = None,
    roots: tuple[Path, ...] | None = None,
    explicit: bool = False,
) -> list[NetError]:
    """Every problem with the net at ``source`` (a path or a :class:`Net`), sorted by
    position; an empty list means it is valid.

    A YAML file's format problems are all collected (the reader goes on after the first);
    any other file contributes the one error its reader raises. The meaning is then checked
    with :func:`~petri.validate.check_net`, against ``env`` when given. ``roots`` and
    ``explicit`` are :func:`load`'s.
    """
    if isinstance(source, Net):
        return check_net(source, env)
    path = Path(source)
    problems: list[NetError] = []
    net: Net | None = None
    if path.name.lower().endswith(YAML_SUFFIXES):
        net, problems = read_yaml_file(path, roots=roots, explicit=explicit)
    else:
        try:
            net = load(path, roots=roots, explicit=explicit)
        except NetError as exc:
            problems = list(exc.problems)
    if net is not None:
        problems.extend(check_net(net, env))
    return unique_sorted(problems)
