"""Randomisation profiles (hardware.sim.profiles): schema, selection, draws, and their effects in
real pybullet (drift and grasp slip seen in the F/T stream)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from controller.cellfile import CellError, load_cell
from controller.simproc import sim_config, with_profile
from sim.config import CellConfig, from_dict
from sim.injection import resolve
from sim.profile import KEYS, LIGHT_KEYS, SENSOR_KEYS, Profile
from sim.world import CellWorld

ROOT = Path(__file__).resolve().parent.parent
SINGLE = ROOT / "cells" / "pih_single_arm.yaml"


def _sim_cell(profile: str | None = None) -> CellConfig:
    return from_dict(sim_config(with_profile(load_cell(SINGLE), profile)))


def _with_ranges(cell: CellConfig, **ranges: tuple[float, float]) -> CellConfig:
    return dataclasses.replace(cell, sim=dataclasses.replace(cell.sim, profile=Profile("test", ranges)))


def test_shipped_cells_have_a_realistic_profile_with_every_key() -> None:
    for name in ("pih_single_arm", "pih_dual_arm"):
        cell = load_cell(ROOT / "cells" / f"{name}.yaml")
        prof = cell.spec.hardware.sim.profiles["realistic"]
        drawn = {k for k, v in prof.model_dump().items() if v is not None}
        assert drawn == KEYS.keys() | SENSOR_KEYS.keys()


def test_draws_are_reproducible_from_the_seed_and_within_their_ranges() -> None:
    cell = _sim_cell("realistic")
    prof = cell.sim.profile
    sensors = [s.name for s in cell.sensors]
    a, b, other = prof.draw(7, sensors), prof.draw(7, sensors), prof.draw(8, sensors)
    assert a == b and a != other
    for seed in range(20):
        d = prof.draw(seed, sensors)
        for key, values in d.values.items():
            lo, hi = prof.ranges[key]
            assert len(values) == KEYS[key] and all(lo <= v <= hi for v in values), key
        for s in sensors:
            for key, values in d.sensors[s].items():
                lo, hi = prof.ranges[key]
                assert len(values) == SENSOR_KEYS[key] and all(lo <= v <= hi for v in values), key


def test_nominal_is_todays_cell_and_the_profile_lands_in_the_injection() -> None:
    nominal, plain = _sim_cell("nominal"), _sim_cell(None)
    assert nominal == plain and nominal.sim.profile.ranges == {}
    e0 = resolve(nominal, nominal.sim.errors, 5, {"hole_offset_m": (0.004, 0.0)})
    assert e0.draw is None
    real = _sim_cell("realistic")
    e1 = resolve(real, real.sim.errors, 5, {"hole_offset_m": (0.004, 0.0)})
    d = e1.draw
    assert d is not None and d.profile == "realistic"
    # the fixture error is beyond the injected offset; friction, clearance, bias are the drawn ones
    fx = d.vec("fixture_offset_m", 2)
    assert e1.hole_offset_m == pytest.approx((0.004 + fx[0], fx[1]))
    assert e1.friction == d.get("friction") and e1.clearance_m == d.get("clearance_m")
    assert e1.sensor_bias["wrist"][:3] == pytest.approx(d.sensor("wrist", "ft_bias_force_n", 3))
    # the rest is recorded with the episode
    assert d.to_dict()["stiffness_scale"] == [d.get("stiffness_scale")]


def test_unknown_profile_and_bad_ranges_are_located_errors(tmp_path: Path) -> None:
    with pytest.raises(CellError, match=r"pih_single_arm\.yaml:\d+:\d+: --profile wet: no such profile .*realistic"):
        with_profile(load_cell(SINGLE), "wet")
    text = SINGLE.read_text()
    for bad, message in (("friction: [0.2, 0.5]", "friction: [0.5, 0.2]"), ("friction: [0.2, 0.5]", "wetness: [0.2, 0.5]"),
                         ("friction: [0.2, 0.5]", "friction: [0.2, .inf]")):
        path = tmp_path / "cell.yaml"
        path.write_text(text.replace(bad, message, 1))
        (tmp_path / "nets").mkdir(exist_ok=True)
        with pytest.raises(CellError) as err:
            load_cell(path)
        line = next(i for i, ln in enumerate(path.read_text().splitlines(), 1) if message in ln)
        assert f"cell.yaml:{line}:" in str(err.value) and "profiles.realistic" in str(err.value)


@pytest.fixture
def world_factory():
    made: list[CellWorld] = []

    def make(cell: CellConfig) -> CellWorld:
        w = CellWorld(cell)
        made.append(w)
        return w

    yield make
    for w in made:
        w.close()


def _fz(w: CellWorld, sensor: str, seconds: float) -> np.ndarray:
    w.ft_out.clear()
    w.run(seconds)
    return np.concatenate([s[:, 2] for name, _, s in w.ft_out if name == sensor])


def test_drift_is_observable_in_the_ft_stream(world_factory) -> None:
    base = _sim_cell()
    w = world_factory(_with_ranges(base, ft_drift_force_n_per_s=(0.5, 0.5)))
    fz = _fz(w, "fixture", 2.0)  # at rest: only the drift moves the reading
    assert fz[-200:].mean() - fz[:200].mean() == pytest.approx(0.5 * 1.8, abs=0.15)
    still = world_factory(base)
    fz0 = _fz(still, "fixture", 2.0)
    assert abs(fz0[-200:].mean() - fz0[:200].mean()) < 0.15


def _press(w: CellWorld) -> np.ndarray:
    """Land 4 mm off the hole with a 20 N guard, then hold: the wrist's Fz while held."""
    from sim.arm import Guard

    arm = w.peg_arm
    arm.move_velocity((0.0, 0.0, -0.02, 0.0, 0.0, 0.0), w.time, 1, 4.0, Guard("wrist", fmax=20.0))
    while arm.motion.status == "guarded":
        w.step()
    w.run(0.5)
    return _fz(w, "wrist", 0.3)


def test_grasp_slip_under_load_is_observable_in_the_ft_stream(world_factory) -> None:
    base = _sim_cell()
    base = base.with_errors(dataclasses.replace(base.sim.errors, hole_offset_m=(0.004, 0.0)))
    firm = world_factory(base)
    f_firm = _press(firm)
    assert firm.truth()["slip_m"] == 0.0
    slipping = world_factory(_with_ranges(base, slip_force_n=(5.0, 5.0), slip_compliance_m_per_n=(1e-4, 1e-4)))
    tip0 = slipping.peg_tip()[0]
    tcp0 = slipping.peg_arm.reported_pose()[0]
    f_slip = _press(slipping)
    slip = slipping.truth()["slip_m"]
    assert slip > 0.001
    # the peg went into the hand: the tip is nearer the TCP than before
    tip1, tcp1 = slipping.peg_tip()[0], slipping.peg_arm.reported_pose()[0]
    assert np.linalg.norm(np.subtract(tip1, tcp1)) == pytest.approx(np.linalg.norm(np.subtract(tip0, tcp0)) - slip, abs=0.0005)
    # the held press relaxed by about the arm's stiffness times the slip
    assert abs(f_firm.mean()) - abs(f_slip.mean()) > 1.0


def test_realistic_world_is_reproducible(world_factory) -> None:
    cell = _sim_cell("realistic")
    a, b = world_factory(cell), world_factory(cell)
    fa, fb = _fz(a, "wrist", 0.2), _fz(b, "wrist", 0.2)
    assert np.array_equal(fa, fb)
    snap = a.snapshot()
    assert snap.rgb.dtype == np.uint8 and a.truth()["profile"]["profile"] == "realistic"


def test_the_light_is_drawn_on_its_own_and_changes_the_image_only(world_factory) -> None:
    real = _sim_cell("realistic")
    sensors = [s.name for s in real.sensors]
    lit = real.sim.profile
    unlit = Profile("test", {k: v for k, v in lit.ranges.items() if k not in LIGHT_KEYS})
    assert set(lit.ranges) - set(unlit.ranges) == set(LIGHT_KEYS)
    for seed in range(5):
        a, b = lit.draw(seed, sensors), unlit.draw(seed, sensors)
        # the light keys come from a generator of their own: every other draw is unchanged
        assert {k: v for k, v in a.values.items() if k not in LIGHT_KEYS} == b.values and a.sensors == b.sensors
    w_lit, w_lit2 = world_factory(real), world_factory(real)
    w_unlit = world_factory(dataclasses.replace(real, sim=dataclasses.replace(real.sim, profile=unlit)))
    d = lit.draw(real.sim.seed, sensors)
    az, el = (np.radians(d.get(k)) for k in ("light_azimuth_deg", "light_elevation_deg"))
    assert w_lit.light == {"lightDirection": pytest.approx([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]),
                           "lightAmbientCoeff": d.get("light_ambient"), "lightDiffuseCoeff": d.get("light_diffuse")}
    assert w_unlit.light == {} and world_factory(_sim_cell()).light == {}
    s_lit, s_unlit = w_lit.snapshot(), w_unlit.snapshot()
    assert np.array_equal(s_lit.labels, s_unlit.labels)  # the same scene ...
    plate = s_lit.mask("plate")
    shift = np.abs(s_lit.rgb[plate].astype(float).mean() - s_unlit.rgb[plate].astype(float).mean())
    assert shift > 3.0, shift  # ... under another light (camera noise alone moves the mean < 0.5)
    assert np.array_equal(w_lit2.snapshot().rgb, s_lit.rgb)  # reproducible from the seed
    lit_seeds = {tuple(np.round(world.light["lightDirection"], 6)) for world in (w_lit,)}
    w_lit.reset(seed=real.sim.seed + 1)
    assert tuple(np.round(w_lit.light["lightDirection"], 6)) not in lit_seeds


def test_the_draws_travel_in_the_injection_message() -> None:
    from bus.codec import decode_any
    from bus.messages import Injection

    real = _sim_cell("realistic")
    e = resolve(real, real.sim.errors, 3)
    msg = Injection(**e.injection_fields())
    back = decode_any(msg.encode())
    assert back == msg and back.profile["stiffness_scale"] == (e.draw.get("stiffness_scale"),)
    assert back.profile["wrist.ft_scale_error"] == e.draw.sensor("wrist", "ft_scale_error", 6)
    nominal = _sim_cell()
    assert Injection(**resolve(nominal, nominal.sim.errors, 3).injection_fields()).profile == {}
