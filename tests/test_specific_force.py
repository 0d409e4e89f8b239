"""The specific force at O of every base motion: sine, boat, IMU logs, motions of rates only."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from isp_codegen.config import BoatSettings, SineSettings
from isp_codegen.motion import (
    BoatMotion,
    CsvMotion,
    GravityFromRates,
    SineMotion,
    body_rates_from_euler,
    with_specific_force,
)
from isp_codegen.motion.gravity import base_rotation
from isp_codegen.motion.imu_log import STANDARD_GRAVITY

G = 9.81
#: Closed forms evaluated two ways (rotation matrices against sines and cosines).
EXACT = 1e-12
#: Central second differences with step H of motions of a few tenths of a hertz:
#: truncation H^2 f'''' / 12 ~ 1e-7 of the value, rounding eps x / H^2 ~ 1e-8.
H = 1e-3
FD_RTOL = 1e-5
#: GravityFromRates: RK4 at 1 ms and cubic Hermite between knots, against the exact
#: rotation of g at 0.5 rad/s (errors (w h)^4 ~ 1e-13 of g).
INTEGRATED_RTOL = 1e-10


def test_a_level_base_at_rest_reads_minus_g_and_a_tilted_one_rotates_it():
    level = SineMotion(SineSettings(amplitude_deg=np.zeros(3)))
    np.testing.assert_allclose(level.specific_force(np.linspace(0, 5, 7), G),
                               np.tile([0.0, 0.0, -G], (7, 1)), atol=EXACT)
    sine = SineMotion()
    t = np.linspace(0, 10, 41)
    phi, theta, _ = sine.attitude(t).T
    # -R^T g for g = [0, 0, g]: the third row of R, negated (no linear acceleration).
    expected = -G * np.column_stack([-np.sin(theta), np.sin(phi) * np.cos(theta),
                                     np.cos(phi) * np.cos(theta)])
    np.testing.assert_allclose(sine.specific_force(t, G), expected, atol=EXACT * G)


def _second_difference(f, t: np.ndarray) -> np.ndarray:
    return (f(t + H) - 2 * f(t) + f(t - H)) / H ** 2


def test_the_boat_adds_the_second_derivative_of_its_heave_sway_and_surge():
    still = dataclasses.replace(BoatSettings(), heave_gain=0.0, surge_sway_gain=0.0,
                                lever_arm=np.zeros(3))
    boat = BoatMotion(dataclasses.replace(BoatSettings(), lever_arm=np.zeros(3)))
    t = np.linspace(5.0, 25.0, 50)
    rotation = base_rotation(boat.attitude(t))
    # What the specific force adds over gravity alone, back in the inertial frame.
    added = np.einsum("nij,nj->ni", rotation,
                      boat.specific_force(t, G) - BoatMotion(still).specific_force(t, G))
    acceleration = _second_difference(boat.centre_displacement, t)
    np.testing.assert_allclose(added, acceleration, rtol=0,
                               atol=FD_RTOL * np.abs(acceleration).max())
    heave = boat.centre_displacement(np.linspace(0, 600, 60001))[:, 2]
    # A hull riding the surface heaves about as much as the sea: Hs / 4 rms (0.25 m),
    # a little more near its heave resonance.
    assert 0.2 < heave.std() < 0.4


def test_a_lever_arm_adds_the_swing_of_o_about_the_centre_of_motion():
    """f(r) - f(0) = R^T d^2/dt^2 (R r): the rotation's dw x r + w x (w x r), checked
    against second differences of O's inertial position."""
    r = np.array([1.0, -0.5, -2.0])
    boat = BoatMotion(dataclasses.replace(BoatSettings(), lever_arm=r))
    centre = BoatMotion(dataclasses.replace(BoatSettings(), lever_arm=np.zeros(3)))
    t = np.linspace(5.0, 25.0, 50)
    swing = boat.specific_force(t, G) - centre.specific_force(t, G)

    def position(times):  # O from the centre of motion, in the inertial frame
        return base_rotation(boat.attitude(times)) @ r

    expected = np.einsum("nji,nj->ni", base_rotation(boat.attitude(t)),
                         _second_difference(position, t))
    np.testing.assert_allclose(swing, expected, rtol=0, atol=FD_RTOL * np.abs(expected).max())


def _log(tmp_path, header: str, rows: list[str]):
    path = tmp_path / "imu.csv"
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    return path


def test_an_imu_log_gives_its_accelerometer_in_g_or_m_per_s2(tmp_path):
    t = np.linspace(0.0, 2.0, 41)
    a = np.column_stack([0.1 * np.sin(t), 0.05 * np.cos(t), -1.0 + 0.02 * t])   # [g]
    rows = [f"{x},0.01,0.0,0.0,{ax},{ay},{az}" for x, (ax, ay, az) in zip(t, a)]
    in_g = CsvMotion(_log(tmp_path, "t,p,q,r,ax [g],ay [g],az [g]", rows))
    assert in_g.has_accelerometer
    np.testing.assert_allclose(in_g.specific_force(t, G), STANDARD_GRAVITY * a, atol=1e-12)
    rows = [f"{x},0.01,0.0,0.0,{ax},{ay},{az}" for x, (ax, ay, az) in zip(t, STANDARD_GRAVITY * a)]
    in_si = CsvMotion(_log(tmp_path, "t,p,q,r,ax_m_s2,ay_m_s2,az_m_s2", rows))
    np.testing.assert_allclose(in_si.specific_force(t, G), STANDARD_GRAVITY * a, atol=1e-12)


def test_without_an_accelerometer_gravity_turns_with_the_integrated_rates(tmp_path):
    """A log rolling at a constant 0.5 rad/s from level: g in B turns about x,
    g_B = g [0, sin(w t), cos(w t)], so f = -g_B."""
    w = 0.5
    t = np.linspace(0.0, 4.0, 81)
    motion = CsvMotion(_log(tmp_path, "t,p,q,r", [f"{x},{w},0,0" for x in t]))
    assert not motion.has_accelerometer
    times = np.linspace(0.0, 4.0, 333)
    expected = -G * np.column_stack([np.zeros_like(times), np.sin(w * times),
                                     np.cos(w * times)])
    np.testing.assert_allclose(motion.specific_force(times, G), expected, rtol=0,
                               atol=INTEGRATED_RTOL * G)


def test_a_motion_of_rates_only_is_given_gravity_through_them():
    class Rates:
        name = "rates"
        end_time = None

        def rates(self, t):
            t = np.asarray(t, float)
            angles = np.column_stack([0.1 * np.sin(t), 0.05 * np.sin(0.7 * t), 0.2 * t])
            d = np.column_stack([0.1 * np.cos(t), 0.035 * np.cos(0.7 * t), np.full_like(t, 0.2)])
            dd = np.column_stack([-0.1 * np.sin(t), -0.0245 * np.sin(0.7 * t), np.zeros_like(t)])
            return body_rates_from_euler(angles, d, dd)

    motion = with_specific_force(Rates())
    times = np.linspace(0.0, 6.0, 101)
    attitude = np.column_stack([0.1 * np.sin(times), 0.05 * np.sin(0.7 * times), 0.2 * times])
    # The same base turned by these Euler angles from level: -R^T g.
    expected = -G * base_rotation(attitude)[:, 2, :]
    np.testing.assert_allclose(motion.specific_force(times, G), expected, rtol=0,
                               atol=INTEGRATED_RTOL * G)
    sine = SineMotion()
    assert with_specific_force(sine) is sine


def test_gravity_from_rates_extends_as_far_as_asked():
    gravity = GravityFromRates(lambda t: (np.tile([0.0, 0.3, 0.0], (len(t), 1)), None), G)
    late = gravity(np.array([2.5]))[0]
    early = gravity(np.array([0.5]))[0]
    np.testing.assert_allclose(late, -G * np.array([-np.sin(0.75), 0.0, np.cos(0.75)]),
                               atol=INTEGRATED_RTOL * G)
    np.testing.assert_allclose(early, -G * np.array([-np.sin(0.15), 0.0, np.cos(0.15)]),
                               atol=INTEGRATED_RTOL * G)


def _rolling_and_pitching(t):
    """Rates of Euler angles phi = 0.4 sin(1.3 t), theta = 0.25 sin(0.9 t), psi = 0.3 t."""
    t = np.asarray(t, float)
    angles = np.column_stack([0.4 * np.sin(1.3 * t), 0.25 * np.sin(0.9 * t), 0.3 * t])
    d = np.column_stack([0.52 * np.cos(1.3 * t), 0.225 * np.cos(0.9 * t), np.full_like(t, 0.3)])
    dd = np.column_stack([-0.676 * np.sin(1.3 * t), -0.2025 * np.sin(0.9 * t), np.zeros_like(t)])
    return angles, body_rates_from_euler(angles, d, dd)


def test_gravity_asked_piece_by_piece_is_the_gravity_asked_at_once():
    """Extended in many stretches (a run's chunks) or in one, the knots and their
    derivatives are the same to the bit, and both turn g with the attitude."""
    rates = lambda t: _rolling_and_pitching(t)[1]
    whole = GravityFromRates(rates, G)
    pieces = GravityFromRates(rates, G)
    pieces.CHUNK = 777   # stretches that end between the chunks a caller asks
    times = np.linspace(0.0, 7.0, 1401)
    for end in np.linspace(0.3, 7.0, 23):
        pieces(np.array([end]))
    np.testing.assert_array_equal(pieces(times), whole(times))
    expected = -G * base_rotation(_rolling_and_pitching(times)[0])[:, 2, :]
    np.testing.assert_allclose(whole(times), expected, rtol=0, atol=INTEGRATED_RTOL * G)


def test_the_gravity_integrator_in_c_is_its_python_twin_to_the_bit():
    from isp_codegen.loop.compiled import compiler
    from isp_codegen.motion import gravity

    if compiler() is None:
        pytest.skip("no C compiler")
    count, h = 500, 1e-3
    w = np.ascontiguousarray(_rolling_and_pitching(0.5 * h * np.arange(2 * count + 1))[1][0])
    in_c, in_python = (np.zeros((count + 1, 3)) for _ in range(2))
    in_c[0] = in_python[0] = [0.3, -0.2, 9.7]
    gravity._rk4(w, count, h, in_c)
    gravity._rk4(w, count, h, in_python, use_c=False)
    assert gravity._rk4_in_c() is not None
    np.testing.assert_array_equal(in_c, in_python)
    assert np.linalg.norm(in_c[-1]) == pytest.approx(np.linalg.norm(in_c[0]), rel=1e-12)


@pytest.mark.parametrize("cells", [("ax",), ("ax", "az")])
def test_a_partial_accelerometer_is_not_one(tmp_path, cells):
    header = "t,p,q,r," + ",".join(cells)
    rows = [f"{x},0,0,0" + ",0" * len(cells) for x in np.linspace(0, 1, 5)]
    with pytest.warns(RuntimeWarning, match="not an accelerometer"):
        motion = CsvMotion(_log(tmp_path, header, rows))
    assert not motion.has_accelerometer
