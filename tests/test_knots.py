"""The base motion where the loop runs: knots and their quintic Hermite interpolant."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from isp_codegen.config import BoatSettings, SineSettings
from isp_codegen.loop.simulate import simulate
from isp_codegen.motion import BoatMotion, CsvMotion, SineMotion
from isp_codegen.motion.knots import (
    MOTION_RTOL,
    grid_knots,
    interpolate,
    knot_spacing,
    motion_knots,
)

STEP = 1e-4  # [s]
#: The quintic through a cubic spline piece's values and two derivatives is that
#: cubic; what is left is the rounding of the two polynomial forms.
SPLINE_EXACT_RTOL = 1e-12
#: Central differences of dw with DIFF_H [s]: truncation DIFF_H^2/6 |w''''| and
#: rounding eps |dw| / DIFF_H, both near 1e-8 of the peak for these motions.
DIFF_H = 1e-4
DIFF_RTOL = 1e-6


def _boat(**changes) -> BoatMotion:
    return BoatMotion(dataclasses.replace(BoatSettings(), **changes))


MOTIONS = {
    "sine": SineMotion(),
    # Large, fast angles: the kinematic products put real content at multiples
    # of the bandwidth.
    "sine-large": SineMotion(SineSettings(amplitude_deg=np.array([30.0, 25.0, 40.0]),
                                          frequency=np.array([2.0, 1.3, 0.7]),
                                          phase_deg=np.array([10.0, 70.0, 200.0]))),
    "boat": _boat(),
    "boat-seed-7": _boat(seed=7),
    "boat-pm-rough": _boat(spectrum="pierson-moskowitz", hs=3.0, tp=3.0, seed=3),
    "boat-beam-1000": _boat(heading_deg=90.0, harmonics=1000, seed=11),
    "boat-fast-hull": _boat(natural_period=np.array([1.0, 0.8, 2.0]), seed=5),
    # O far from the centre of motion: the swing dw x r + w x (w x r) dominates f's x and y.
    "boat-long-lever": _boat(lever_arm=np.array([4.0, -1.5, -6.0]), hs=2.0, seed=9),
}


@pytest.mark.parametrize("name", sorted(MOTIONS))
def test_interpolated_motion_is_within_the_accepted_error(name, rng):
    motion = MOTIONS[name]
    n_steps = int(round(20.0 / STEP))
    knots = motion_knots(motion, 0, n_steps, STEP)
    assert knot_spacing(motion, STEP) is not None
    # Random instants, plus the middles of the knot intervals where the error peaks.
    t = np.sort(np.concatenate([rng.uniform(0.0, 20.0, 20000),
                                0.5 * (knots.t[1:] + knots.t[:-1])]))
    t = t[(t >= 0) & (t <= 20.0)]
    exact = np.hstack(motion.rates(t))
    got = interpolate(knots, t)
    for cols, what in ((slice(0, 3), "w"), (slice(3, 6), "dw")):
        peak = np.max(np.abs(exact[:, cols]))
        error = np.max(np.abs(got[:, cols] - exact[:, cols])) / peak
        assert error < MOTION_RTOL, f"{name}: {what} off by {error:.2e} of its peak"


def test_the_default_boat_needs_only_a_hundred_knots_a_second():
    spacing = knot_spacing(MOTIONS["boat"], STEP)
    assert 1 / spacing < 150  # [Hz]; the loop runs at 10 kHz


@pytest.mark.parametrize("name", ["sine-large", "boat", "boat-pm-rough"])
def test_ddw_is_the_time_derivative_of_dw(name, rng):
    motion = MOTIONS[name]
    t = rng.uniform(0.5, 30.0, 200)
    _, dw, ddw = motion.rates_with_jerk(t)
    numeric = (motion.rates(t + DIFF_H)[1] - motion.rates(t - DIFF_H)[1]) / (2 * DIFF_H)
    assert np.max(np.abs(ddw - numeric)) < DIFF_RTOL * np.max(np.abs(ddw))
    np.testing.assert_array_equal(dw, motion.rates(t)[1])


def test_the_interpolant_is_consistent_w_dw_continuous(rng):
    knots = motion_knots(MOTIONS["boat-pm-rough"], 0, 20000, STEP)
    t = rng.uniform(0.1, 1.9, 100)
    d = 1e-6
    w_plus, w_minus = interpolate(knots, t + d)[:, :3], interpolate(knots, t - d)[:, :3]
    dw = interpolate(knots, t)[:, 3:6]
    # dw is the derivative of the very polynomial w: only the difference's error is left.
    assert np.max(np.abs((w_plus - w_minus) / (2 * d) - dw)) < 1e-7 * np.max(np.abs(dw))
    at_knots = interpolate(knots, knots.t[1:-1])[:, :6]
    np.testing.assert_allclose(at_knots, knots.values[1:-1, :6], rtol=0, atol=1e-15)


def _log(tmp_path, rng):
    t = np.cumsum(rng.uniform(0.005, 0.015, 400))  # uneven sampling, like a real logger
    t -= t[0]
    rates = np.column_stack([0.2 * np.sin(2.1 * t), 0.1 * np.cos(1.3 * t + 0.4),
                             0.05 * np.sin(0.7 * t) + rng.normal(0, 1e-3, t.size)])
    path = tmp_path / "imu.csv"
    np.savetxt(path, np.column_stack([t, rates]), delimiter=",", header="t,p,q,r",
               comments="")
    return CsvMotion(path)


def test_an_imu_log_is_interpolated_exactly_between_its_own_samples(tmp_path, rng):
    motion = _log(tmp_path, rng)
    assert knot_spacing(motion, STEP) is None
    n = int(motion.end_time / STEP)
    knots = motion_knots(motion, 0, n, STEP)
    assert knots.t.size == motion.samples   # its samples, no others
    t = rng.uniform(0, n * STEP, 5000)
    exact = np.hstack(motion.rates(t))
    got = interpolate(knots, t)[:, :6]
    assert np.max(np.abs(got - exact)) < SPLINE_EXACT_RTOL * np.max(np.abs(exact))


def test_a_chunk_of_an_imu_log_gets_the_samples_around_it(tmp_path, rng):
    motion = _log(tmp_path, rng)
    knots = motion_knots(motion, 10000, 5000, STEP)
    assert knots.t[0] <= 1.0 < knots.t[1] and knots.t[-2] < 1.5 <= knots.t[-1]


class _RatesOnly:
    """A user's motion with rates only: no bandwidth, no derivatives beyond dw."""

    name = "rates-only"
    end_time = None

    def rates(self, t):
        t = np.asarray(t, dtype=float)
        w = np.column_stack([0.1 * np.sin(3 * t), 0.05 * np.cos(2 * t), 0.02 * t])
        dw = np.column_stack([0.3 * np.cos(3 * t), -0.1 * np.sin(2 * t), 0.02 + 0 * t])
        return w, dw

    def attitude(self, t):
        return None

    def describe(self):
        return {"name": self.name}


def test_a_motion_of_rates_only_is_flown_at_its_exact_values():
    motion = _RatesOnly()
    assert knot_spacing(motion, STEP) is None
    result = simulate("pid", motion, 0.05, log_every=7)
    w, dw = motion.rates(np.arange(result.t.size) * 7 * STEP)  # the driver's t = k h
    np.testing.assert_array_equal(result.w, w)
    np.testing.assert_array_equal(result.dw, dw)


def test_a_grid_of_half_steps_is_reproduced_at_the_half_steps():
    motion = _RatesOnly()
    times = (3 + 0.5 * np.arange(11)) * STEP
    grid = np.hstack(motion.rates(times))
    knots = grid_knots(grid, 3, STEP)
    np.testing.assert_array_equal(interpolate(knots, times)[:, :6], grid)


@pytest.mark.parametrize("name", ["sine", "boat"])
def test_the_logged_motion_is_the_motion(name):
    motion = MOTIONS[name]
    result = simulate("afsmc", motion, 0.5)
    w, dw = motion.rates(result.t)
    assert np.max(np.abs(result.w - w)) < MOTION_RTOL * np.max(np.abs(w))
    assert np.max(np.abs(result.dw - dw)) < MOTION_RTOL * np.max(np.abs(dw))


def test_how_a_run_is_cut_into_chunks_does_not_change_it(monkeypatch):
    import isp_codegen.loop.simulate as sim

    whole = simulate("afsmc", MOTIONS["boat"], 0.4)
    monkeypatch.setattr(sim, "CHUNK_STEPS", 700)   # 0.07 s chunks, not a multiple of knots
    cut = simulate("afsmc", MOTIONS["boat"], 0.4)
    # Knots lie on one grid; only the sea's phase rotor, restarted per chunk, rounds apart.
    np.testing.assert_allclose(cut.q, whole.q, rtol=0, atol=1e-13)
    np.testing.assert_allclose(cut.tau, whole.tau, rtol=1e-9, atol=1e-12)


#: The gravity the specific-force tests ask of a motion [m/s^2].
GRAVITY = 9.81


@pytest.mark.parametrize("name", sorted(MOTIONS))
def test_the_specific_force_is_interpolated_within_the_accepted_error(name, rng):
    """A loop that uses f gets it on the rates' own even grid: v and its two derivatives
    at the knots, the lever arm's swing added from the interpolated w and dw; f is
    within MOTION_RTOL of its peak of the motion's own specific force anywhere."""
    motion = MOTIONS[name]
    spacing = knot_spacing(motion, STEP, GRAVITY)
    assert spacing is not None and spacing == knot_spacing(motion, STEP)
    n_steps = int(round(20.0 / STEP))
    knots = motion_knots(motion, 0, n_steps, STEP, GRAVITY)
    t = np.sort(np.concatenate([rng.uniform(0.0, 20.0, 20000),
                                0.5 * (knots.t[1:] + knots.t[:-1])]))
    t = t[(t >= 0) & (t <= 20.0)]
    exact = motion.specific_force(t, GRAVITY)
    got = interpolate(knots, t)
    error = np.max(np.abs(got[:, 6:9] - exact)) / np.max(np.abs(exact))
    assert error < MOTION_RTOL, f"{name}: f off by {error:.2e} of its peak"
    # The rates are those of the knots without f, to the bit.
    np.testing.assert_array_equal(got[:, :6], interpolate(motion_knots(motion, 0, n_steps, STEP), t)[:, :6])


@pytest.mark.parametrize("name", ["sine", "boat", "boat-long-lever"])
def test_the_knots_carry_the_time_derivatives_of_the_specific_force(name):
    """dv and ddv at the knots against central differences of v (DIFF_H; the truncation
    and rounding of the second difference, eps |v| / DIFF_H^2, stay near 1e-7 of the peak)."""
    motion = MOTIONS[name]
    t = np.linspace(1.0, 9.0, 17)
    v = lambda tt: motion.knot_values(tt, GRAVITY)[:, 9:12]
    at = motion.knot_values(t, GRAVITY)
    first = (v(t + DIFF_H) - v(t - DIFF_H)) / (2 * DIFF_H)
    second = (v(t + DIFF_H) - 2 * v(t) + v(t - DIFF_H)) / DIFF_H ** 2
    np.testing.assert_allclose(at[:, 12:15], first, rtol=0, atol=DIFF_RTOL * np.max(np.abs(first)))
    np.testing.assert_allclose(at[:, 15:18], second, rtol=0,
                               atol=10 * DIFF_RTOL * np.max(np.abs(second)))
    # v is the specific force at the centre of motion: f less the lever arm's swing.
    w, dw = motion.rates(t)
    r = motion.lever_arm if motion.lever_arm is not None else np.zeros(3)
    swing = np.cross(dw, r) + np.cross(w, np.cross(w, r))
    np.testing.assert_allclose(at[:, 9:12] + swing, motion.specific_force(t, GRAVITY),
                               rtol=0, atol=1e-12 * GRAVITY)


class _ForceOnly:
    """A motion that gives its specific force only at the instants asked (no knot_values)."""

    def __init__(self, motion):
        self.motion = motion
        self.name, self.end_time = motion.name, motion.end_time

    def rates(self, t):
        return self.motion.rates(t)

    def attitude(self, t):
        return self.motion.attitude(t)

    def specific_force(self, t, gravity):
        return self.motion.specific_force(t, gravity)

    def describe(self):
        return self.motion.describe()


def test_a_motion_of_its_specific_force_only_is_flown_at_every_half_step_exactly():
    """Without knot_values the knots are every half step carrying f: the driver's
    interpolant gives the motion's own w, dw and f at each, to the bit."""
    motion = _ForceOnly(MOTIONS["boat"])
    assert knot_spacing(motion, STEP, GRAVITY) is None
    first, n = 30, 400
    knots = motion_knots(motion, first, n, STEP, GRAVITY)
    times = (first + 0.5 * np.arange(2 * n + 1)) * STEP
    np.testing.assert_array_equal(knots.t, times)
    w, dw = motion.rates(times)
    np.testing.assert_array_equal(interpolate(knots, times),
                                  np.hstack([w, dw, motion.specific_force(times, GRAVITY)]))


def test_knots_without_gravity_carry_no_specific_force():
    knots = motion_knots(MOTIONS["boat"], 0, 1000, STEP)
    assert np.all(knots.values[:, 9:] == 0)
    assert np.all(interpolate(knots, np.linspace(0.0, 0.1, 50))[:, 6:9] == 0)


def test_a_grid_with_the_specific_force_keeps_it():
    motion = MOTIONS["sine"]
    times = (3 + 0.5 * np.arange(11)) * STEP
    grid = np.hstack([*motion.rates(times), motion.specific_force(times, GRAVITY)])
    np.testing.assert_array_equal(interpolate(grid_knots(grid, 3, STEP), times), grid)


@pytest.mark.parametrize("name", ["boat", "sine"])
def test_an_imbalanced_gimbal_flies_the_motions_own_specific_force(name):
    """The driver interpolates f from the knots: the logged f is the motion's at t = k h
    within MOTION_RTOL, and the compiled loop (in C) matches CasADi's (in NumPy)."""
    from isp_codegen.gimbal.gimbal_model import gimbal_model

    model = gimbal_model("paper-imbalanced")
    motion = MOTIONS[name]
    fast = simulate("pid", motion, 0.05, gimbal=model, backend="compiled", log_every=10)
    slow = simulate("pid", motion, 0.05, gimbal=model, backend="casadi", log_every=10)
    assert fast.specific_force is not None
    expected = motion.specific_force(np.arange(fast.t.size) * 10 * STEP, model.gravity)
    np.testing.assert_allclose(fast.specific_force, expected, rtol=0,
                               atol=MOTION_RTOL * np.max(np.abs(expected)))
    np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.tau, slow.tau, rtol=0, atol=1e-9)
    assert fast.metadata["motion_in_the_loop"]["knots"] == "even grid"


#: A run whose motion is interpolated between knots against the same run on the
#: motion's exact values at every half step, relative to each figure's peak: the
#: motion differs by under MOTION_RTOL of its peak, and the stable loops pass that on
#: (as the golden runs' GOLDEN_RTOL, 1e-8, allows for a whole machine's rounding).
INTERPOLATED_RUN_RTOL = 1e-8


@pytest.mark.parametrize("gimbal,name", [("paper-imbalanced", "boat"), ("paper-imbalanced", "sine"),
                                         ("pan-tilt", "boat"), ("pan-tilt", "boat-long-lever")])
def test_a_run_on_interpolated_specific_force_is_the_run_on_the_exact_one(gimbal, name):
    from isp_codegen.gimbal.gimbal_model import gimbal_model

    model = gimbal_model(gimbal)
    motion = MOTIONS[name]
    knotted = simulate("afsmc", motion, 1.0, gimbal=model, log_every=20)
    exact = simulate("afsmc", _ForceOnly(motion), 1.0, gimbal=model, log_every=20)
    assert exact.metadata["motion_in_the_loop"]["knots"] == "every half step (exact)"
    for what in ("q", "dq", "tau", "specific_force"):
        a, b = getattr(knotted, what), getattr(exact, what)
        worst = np.max(np.abs(a - b)) / np.max(np.abs(b))
        assert worst < INTERPOLATED_RUN_RTOL, f"{gimbal}, {name}: {what} off by {worst:.2e}"
