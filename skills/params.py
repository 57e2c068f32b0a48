"""Parameter pieces shared by the motion skills: default gains, directions, the task frame."""

from __future__ import annotations

from typing import Literal

from skills import geometry
from skills.base import SkillParams

#: translational N/m x3, rotational Nm/rad x3: stiff enough to track, soft enough in contact
STIFFNESS = (2000.0, 2000.0, 2000.0, 150.0, 150.0, 150.0)
#: about critical damping for a ~2 kg effective mass
DAMPING = (120.0, 120.0, 120.0, 8.0, 8.0, 8.0)

Gains = tuple[float, float, float, float, float, float]
#: a world direction: an axis name or three numbers
Direction = Literal["+x", "-x", "+y", "-y", "+z", "-z"] | tuple[float, float, float]
Primitive = Literal["pick_up", "place", "free_air", "insertion", "extraction", "unknown"]


class FrameParams(SkillParams):
    """Where the insertion axis and the error plane lie (see :mod:`skills.geometry`)."""

    approach: Direction = "-z"
    plane_x: Direction = "+x"

    def frame(self) -> geometry.TaskFrame:
        return geometry.TaskFrame.of(self.approach, self.plane_x)

    def compliant(self) -> Gains:
        """Gains soft across the approach axis and stiff along it, so that a chamfer can centre
        the peg while the insertion force stays controlled."""
        a = abs(self.frame().approach)
        lin = 400.0 + 1600.0 * a
        rot = 40.0 + 110.0 * a
        return (*map(float, lin), *map(float, rot))  # type: ignore[return-value]

    def sliding(self) -> Gains:
        """Gains stiff across the approach axis (so the peg follows a search path instead of
        sticking: friction needs f_press * mu / k of lead) and softer along it (so the press
        force stays gentle)."""
        a = abs(self.frame().approach)
        lin = 2000.0 - 1200.0 * a
        return (*map(float, lin), 150.0, 150.0, 150.0)  # type: ignore[return-value]
