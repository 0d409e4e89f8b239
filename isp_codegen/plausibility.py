"""The bounds of a real gimbal's bodies, which every reader of bodies checks.

A value outside them is no gimbal any stabilizer flies: it is a typo (``6e-4`` written
``6e4``), a unit slip (grams for kilograms, millimetres for metres) or a test of the
tool, and a run on it gives figures that mean nothing (a centre of mass 1e6 m from O
makes torques of 1e6 N m; an inertia of 1e-300 kg m^2 makes poles beyond any step).
Each bound is generous by orders of magnitude against the bodies it brackets.
"""
from __future__ import annotations

#: Smallest principal moment of inertia [kg m^2]: 0.1 g at 1 mm (a camera gimbal's
#: bodies have 1e-6 to 1e-1; the paper's smallest is 2.5e-4).
MIN_MOMENT = 1e-10
#: Largest principal moment of inertia [kg m^2]: 100 t at 3 m (a ship's gun turret).
MAX_MOMENT = 1e6
#: Heaviest body [kg].
MAX_MASS = 1e5
#: Farthest a body's centre of mass may be from the centre O [m] (a gimbal's bodies are
#: within centimetres of it, a turret's within a metre).
MAX_COM_DISTANCE = 10.0
#: Strongest gravity [m/s^2]: 40 times the Earth's (Jupiter's is 2.5 times).
MAX_GRAVITY = 400.0


def moment_problem(moment: float) -> str | None:
    """Why a principal moment [kg m^2] is no real body's, or None."""
    if moment < MIN_MOMENT:
        return (f"principal moment {moment:.3g} kg m^2 is below any real body's "
                f"({MIN_MOMENT:g} kg m^2: 0.1 g at 1 mm); a unit slip?")
    if moment > MAX_MOMENT:
        return (f"principal moment {moment:.3g} kg m^2 is above any gimbal's "
                f"({MAX_MOMENT:g} kg m^2: 100 t at 3 m); a unit slip?")
    return None
