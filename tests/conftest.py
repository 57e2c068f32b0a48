"""Shared test fixtures. Tests never depend on the working directory: paths come from here."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository root."""
    return ROOT


@pytest.fixture(autouse=True)
def _isolated_cwd(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Run each test from a scratch directory, so nothing relies on the working directory."""
    monkeypatch.chdir(tmp_path)


@pytest.fixture(scope="module")
def endpoint(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """The endpoint of a simulated single-arm cell (``python -m sim``), one per test module.

    Modules that need another driver define their own ``endpoint``."""
    from bus.testing import free_port
    from controller.simproc import SimProcess

    ep = f"tcp/127.0.0.1:{free_port()}"
    log = tmp_path_factory.mktemp("sim") / "sim.log"
    sim = SimProcess(ROOT / "cells" / "pih_single_arm.yaml", cell_id="pih_single_arm", endpoint=ep,
                     log_path=log).start()
    try:
        yield ep
    finally:
        sim.stop()


def _session_to(endpoint: str) -> Iterator[object]:
    from bus.session import open_session

    s = open_session({"endpoint": endpoint})
    try:
        yield s
    finally:
        s.close()


@pytest.fixture
def session(endpoint: str) -> Iterator[object]:
    """A Zenoh session connected to ``endpoint``, closed after the test."""
    yield from _session_to(endpoint)


@pytest.fixture(scope="module")
def module_session(endpoint: str) -> Iterator[object]:
    """One session to ``endpoint`` for a whole module (its tests reuse it)."""
    yield from _session_to(endpoint)


@pytest.fixture(scope="session")
def primitive_campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny real task-primitive campaign (experiments.primitive_campaign) against the sim:
    demonstrator 0 with 2 sequences, demonstrator 1 with 1 (planned 5 s each: one insertion and
    one place and pick-up are always planned, so ~20 s of sim each). Shared by the campaign's and
    seed 003's tests, which take it as read-only."""
    from bus.testing import free_port
    from experiments import primitive_campaign as pc

    out = tmp_path_factory.mktemp("primitives") / "data"
    for demonstrators, sequences in ((1, 2), (2, 1)):
        pc.collect(ROOT / "cells" / "pih_single_arm.yaml", out, demonstrators=demonstrators, sequences=sequences,
                   seed=0, duration_s=5.0, endpoint=lambda: f"tcp/127.0.0.1:{free_port()}")
    return out
