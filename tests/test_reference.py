"""The line of sight's starting point: level on the horizon along the base's heading."""
from __future__ import annotations

import numpy as np

from isp_codegen.gimbal.reference import initial_reference, leveling_angles, reference_trajectory
from isp_codegen.loop.simulate import simulate
from isp_codegen.motion import BoatMotion
from isp_codegen.results.metrics import line_of_sight


def _rot(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def test_leveling_angles_put_the_line_of_sight_on_the_horizon(rng):
    for _ in range(100):
        roll, pitch, yaw = rng.uniform(-0.3, 0.3, 3)
        inertial_R_base = _rot(2, yaw) @ _rot(1, pitch) @ _rot(0, roll)   # ZYX
        q = leveling_angles(np.array([roll, pitch, yaw]))
        los = inertial_R_base @ line_of_sight(q)[0]
        assert abs(los[2]) < 1e-12                        # on the horizon
        heading = np.arctan2(los[1], los[0])
        assert abs(heading - yaw) < 1e-12                 # along the base's heading


def test_a_log_of_rates_starts_from_zero():
    class RatesOnly:
        def attitude(self, t):
            return None
    np.testing.assert_array_equal(initial_reference(RatesOnly()), np.zeros(3))


#: The simulator integrates q_ref inside its compiled closed-loop RK4 step, the reference
#: integrator on its own: the same stages in a different evaluation order, rounding only
#: over a few thousand steps of angles below a radian [rad].
SAME_SCHEME_ATOL = 1e-12


def test_the_simulator_flies_the_reference_the_integrator_gives():
    """One ODE, one RK4: q_ref inside the closed loop equals reference_trajectory's on the
    same step and motion samples, whatever the plant does."""
    motion = BoatMotion()
    step, duration = 1e-4, 0.3
    result = simulate("pid", motion, duration, step=step, log_every=1)
    t, q_ref = reference_trajectory(motion, duration, step=step, q0=initial_reference(motion))
    np.testing.assert_allclose(t, result.t, rtol=0, atol=1e-12)
    assert np.ptp(q_ref, axis=0).max() > 1e-3  # the base moves: the test compares something
    np.testing.assert_allclose(result.q_ref, q_ref, rtol=0, atol=SAME_SCHEME_ATOL)
