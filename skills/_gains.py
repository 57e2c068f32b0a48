"""Default impedance gains shared by the motion skills."""

from __future__ import annotations

from pydantic import Field

#: translational N/m x3, rotational Nm/rad x3: stiff enough to track, soft enough in contact
STIFFNESS = (2000.0, 2000.0, 2000.0, 150.0, 150.0, 150.0)
#: about critical damping for a ~2 kg effective mass
DAMPING = (120.0, 120.0, 120.0, 8.0, 8.0, 8.0)
#: compliant in the insertion plane so the chamfer can centre the peg
COMPLIANT = (400.0, 400.0, 2000.0, 40.0, 40.0, 150.0)

Gains = tuple[float, float, float, float, float, float]


def gains_field(default: Gains | None = None) -> object:
    """A pydantic field for 6 non-negative gains (None: the skill's default)."""
    return Field(default=default)
