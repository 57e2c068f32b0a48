"""Each skill against the real simulator, run by the real controller through a one-line net.

A chain net runs the given skill instances one after another (each on the previous one's
``skill.done``); the test reads every skill's result from the cycle.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

import skills
from chains import pause_when, run_chain
from controller.controller import Controller

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def session(module_session: object) -> object:
    """One session for the module (conftest's ``module_session``): the tests reuse it."""
    return module_session


def chain(tmp_path: Path, steps: list[tuple[str, str, dict]], session, offset=(0.0, 0.0),
          during: Callable[[Controller], None] | None = None) -> list[dict]:
    """Run ``steps`` (instance name, skill type, params) in order (tests/chains.py); return
    the skill results."""
    result = run_chain(tmp_path, session, steps, offset, during)
    # every chain here runs each skill to skill.done (the net's end place): anything else,
    # a failed skill or a timeout, is a failure of the skill under test
    assert result.outcome == "success", result
    return result.skills


APPROACH = ("approach", "move_max", {"speed_mps": 0.02, "f_max": 8.0, "hold_n": 10.0})


def test_every_builtin_skill_is_registered_with_a_schema() -> None:
    assert set(skills.names()) >= {"move_to", "move_max", "move_min", "orient", "lateral_search", "insert",
                                   "center", "spiral_search", "retract", "gripper", "wait_stable"}
    schema = skills.schema()
    assert schema["move_max"]["properties"]["f_max"]["default"] == 10.0


def test_a_skill_registers_and_is_created_by_name() -> None:
    class PushParams(skills.SkillParams):
        force_n: float = 5.0

    @skills.register
    class Push(skills.Skill):
        """Press until the wrist reads force_n."""

        kind = "push_test"
        Params = PushParams

        def on_start(self, ctx):
            pass

        def on_update(self, ctx):
            return None

    try:
        push = skills.create("push_test", name="p", arm="panda", params={"force_n": 2.0})
        assert isinstance(push, Push) and push.params.force_n == 2.0 and push.arm_name == "panda"
        assert skills.schema()["push_test"]["description"] == "Press until the wrist reads force_n."
        with pytest.raises(skills.SkillError, match="push_test: force_m: Extra inputs"):
            skills.create("push_test", "p", "panda", {"force_m": 2.0})
        with pytest.raises(skills.SkillError, match="unknown skill type 'push_tset' \\(did you mean 'push_test'\\?"):
            skills.get("push_tset")

        class Other(Push):
            kind = "push_test"

        with pytest.raises(skills.SkillError, match="skill name 'push_test' is already taken"):
            skills.register(Other)
    finally:
        skills.SKILLS.unregister("push_test")
    assert "push_test" not in skills.names()


def test_skill_base_classes_cannot_be_instantiated() -> None:
    from skills import contact, motion

    for base in (contact._Guarded, contact._Streaming, motion._PoseMotion):
        with pytest.raises(TypeError, match="abstract"):
            base("x", "panda", {})


def test_move_to_and_retract_reach_their_goals(session, tmp_path: Path) -> None:
    out = chain(tmp_path, [("up", "move_to", {"offset": [0.0, 0.0, 0.02]}),
                           ("side", "move_to", {"offset": [0.01, 0.0, 0.0], "tolerance_m": 0.001}),
                           ("back", "retract", {"distance_m": 0.01})], session)
    assert [s["event"] for s in out] == ["done", "done", "done"]
    z0 = out[0]["data"]["pose"][2]
    assert out[1]["data"]["pose"][0] == pytest.approx(0.01, abs=0.0015)
    assert out[2]["data"]["pose"][2] == pytest.approx(z0 + 0.01, abs=0.002)


def test_move_max_then_wait_stable_then_move_min(session, tmp_path: Path) -> None:
    out = chain(tmp_path, [APPROACH, ("settle", "wait_stable", {"min_s": 0.3}),
                           ("release", "move_min", {"direction": "+z", "f_min": 2.0, "speed_mps": 0.005})],
                session, offset=(0.004, 0.0))
    approach, settle, release = out
    assert approach["data"]["contact"] and approach["data"]["force"] > 7.0
    assert settle["data"]["stable"] and len(settle["data"]["ft"]) == 12
    assert abs(settle["data"]["wrench"]["wrist"][2] + 10.0) < 2.5  # pressing 10 N, tool z down
    assert release["event"] == "done" and release["data"]["contact"]  # |f| fell below 2 N
    assert release["data"]["travelled_m"] < 0.01


def test_move_max_paused_while_pressing_presses_on_after_resume(session, tmp_path: Path) -> None:
    """A pause between the contact and the settled press: on resume the skill presses again
    (re-issuing the guarded move made it wait for the press it replaced: a cycle timeout)."""
    def pause_while_pressing(ctl: Controller) -> None:
        pause_when(ctl, lambda: any(getattr(a.skill, "_pressing", None) is not None for a in ctl.runtime.host.active),
                   "the approach pressing after its contact")

    (approach,) = chain(tmp_path, [APPROACH], session, offset=(0.004, 0.0), during=pause_while_pressing)
    assert approach["data"]["contact"] and approach["data"]["force"] > 7.0


def test_spiral_search_finds_a_nearby_hole_and_insert_goes_in(session, tmp_path: Path) -> None:
    out = chain(tmp_path, [APPROACH, ("spiral", "spiral_search", {"pitch_m": 0.001, "max_radius_m": 0.004}),
                           ("insert", "insert", {"depth_m": 0.0185})], session, offset=(0.0025, 0.0))
    _approach, spiral, insert = out
    assert spiral["data"]["found"], spiral
    assert insert["data"]["inserted"], insert


def test_lateral_search_misses_in_the_wrong_direction_and_returns(session, tmp_path: Path) -> None:
    out = chain(tmp_path, [APPROACH, ("search", "lateral_search", {"toward_deg": 180.0, "max_distance_m": 0.004})],
                session, offset=(0.004, 0.0))
    search = out[1]
    assert search["event"] == "done" and not search["data"]["found"]
    start_x = out[0]["data"]["pose"][0]
    assert search["data"]["searched_to"][0] < start_x - 0.002  # it went the way it was told
    assert search["data"]["returned"] and search["data"]["pose"][0] == pytest.approx(start_x, abs=0.001)


def test_lateral_search_going_on_after_the_drop_ends_at_the_path_end(session, tmp_path: Path) -> None:
    # after_drop_m reaches past the path: the search ends at the path's end, found, with the
    # peg dropped into the hole (before the fix it kept streaming until the cycle timed out)
    out = chain(tmp_path, [APPROACH, ("search", "lateral_search",
                                      {"toward_deg": 0.0, "max_distance_m": 0.005, "drop_m": 0.001, "after_drop_m": 0.004})],
                session, offset=(0.004, 0.0))
    search = out[1]
    assert search["event"] == "done" and search["data"]["found"] and search["data"]["dropped"], search["data"]
    assert search["data"]["searched_m"] == pytest.approx(0.005, abs=1e-4)
    assert search["data"]["drop_m"] > 0.002  # went on into the hole, past the 1.5 mm chamfer


def test_orient_tilts_and_aligns(session, tmp_path: Path) -> None:
    out = chain(tmp_path, [("up", "move_to", {"offset": [0.0, 0.0, 0.01]}),
                           ("tilt", "orient", {"toward_deg": 90.0, "tilt_deg": 5.0}),
                           ("align", "orient", {"tilt_deg": 0.0})], session)
    assert out[1]["data"]["tilt_deg"] == pytest.approx(5.0, abs=1.0)
    assert out[2]["data"]["tilt_deg"] < 0.5


def test_center_step_moves_the_chosen_way(session, tmp_path: Path) -> None:
    out = chain(tmp_path, [("up", "move_to", {"offset": [0.0, 0.0, 0.01]}),
                           ("step", "center", {"move": "-y", "step_m": 0.002, "lift_m": 0.0})], session)
    y0, y1 = out[0]["data"]["pose"][1], out[1]["data"]["pose"][1]
    assert out[1]["event"] == "done" and out[1]["data"]["move"] == "-y"
    assert y1 - y0 == pytest.approx(-0.002, abs=0.0007)


def test_center_step_paused_mid_step_ends_at_the_same_goal(session, tmp_path: Path) -> None:
    """Resumed mid-step, the step goes on to its goal (a new step from the paused pose, as a
    restart made, would overshoot it)."""
    def pause_mid_step(ctl: Controller) -> None:
        pause_when(ctl, lambda: any(a.skill.kind == "center" and getattr(a.skill, "_cmd", None) is not None
                                    and abs(ctl.runtime.links["arm"].pose[1] - a.skill._goal[1]) < 0.0025
                                    for a in ctl.runtime.host.active),
                   "the centering step 1.5 mm under way")

    out = chain(tmp_path, [("up", "move_to", {"offset": [0.0, 0.0, 0.01]}),
                           ("step", "center", {"move": "-y", "step_m": 0.004, "lift_m": 0.0, "speed_mps": 0.01})],
                session, during=pause_mid_step)
    y0, y1 = out[0]["data"]["pose"][1], out[1]["data"]["pose"][1]
    assert out[1]["event"] == "done" and y1 - y0 == pytest.approx(-0.004, abs=0.0007)


def test_center_step_unloads_by_force_before_it_steps(session, tmp_path: Path) -> None:
    # pressing 10 N on the plate, the step first backs off until |f| <= 2 N, then moves
    out = chain(tmp_path, [APPROACH,
                           ("step", "center", {"move": "+x", "step_m": 0.001, "lift_m": 0.0003, "unload_n": 2.0,
                                               "speed_mps": 0.01, "stiffness": [2000, 2000, 2000, 150, 150, 150]})],
                session, offset=(0.008, 0.0))
    approach, step = out
    assert approach["data"]["force"] > 7.0
    assert step["event"] == "done" and step["data"]["move"] == "+x", step
    assert abs(step["data"]["wrench"]["wrist"][2]) < 3.0  # unloaded
    assert step["data"]["pose"][0] - approach["data"]["pose"][0] == pytest.approx(0.001, abs=0.0005)


def test_gripper_opens(session, tmp_path: Path) -> None:
    out = chain(tmp_path, [("open", "gripper", {"action": "open"})], session)
    assert out[0]["event"] == "done" and out[0]["data"]["gripper"] == "open"


def test_bad_parameters_fail_the_skill_with_the_key(session, tmp_path: Path) -> None:
    with pytest.raises(skills.SkillError, match="speed_mps"):
        skills.create("move_to", "x", "arm", {"offset": [0, 0, 0.01], "speed_mps": -1})
