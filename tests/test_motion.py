"""Base motions: body rates consistent with the attitude, the sea, and IMU logs."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import SEED

from isp_codegen import motion as mo
from isp_codegen.config import BoatSettings, Config, SineSettings
from isp_codegen.errors import UserError

#: RK4 with a 1 ms step over 20 s: global error ~ (w h)^4 T w, far below this [rad].
INTEGRATION_TOL = 1e-8
#: Central differences with h = 1e-5 s: truncation ~h^2 |d3w|, rounding ~eps |w| / h.
DERIVATIVE_RTOL = 1e-6
#: A spline through 1 kHz samples of a 1 Hz sinusoid: error ~ (2 pi f h)^4 / 384 relative.
SPLINE_TOL = 1e-9
SPLINE_DERIVATIVE_TOL = 1e-6


def _rot(axis: int, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    r = np.zeros(angle.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r[..., axis, axis] = 1
    r[..., i, i], r[..., j, j] = c, c
    r[..., i, j], r[..., j, i] = -s, s
    return r


def _inertial_R_base(angles: np.ndarray) -> np.ndarray:
    """Rz(psi) Ry(theta) Rx(phi), the ZYX convention, shape (n, 3, 3)."""
    return _rot(2, angles[:, 2]) @ _rot(1, angles[:, 1]) @ _rot(0, angles[:, 0])


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _integrate_attitude(motion, duration: float, step: float) -> tuple[np.ndarray, np.ndarray]:
    """RK4 on dR/dt = R [w]x (w: body rates in B) from the motion's attitude at 0."""
    n = int(round(duration / step))
    times = np.arange(n + 1) * step
    w_half = motion.rates(np.arange(2 * n + 1) * step / 2)[0]   # rates on the half-step grid
    r = _inertial_R_base(motion.attitude(times[:1]))[0]
    out = [r]
    for k in range(n):
        w0, wm, w1 = w_half[2 * k], w_half[2 * k + 1], w_half[2 * k + 2]
        k1 = r @ _skew(w0)
        k2 = (r + step / 2 * k1) @ _skew(wm)
        k3 = (r + step / 2 * k2) @ _skew(wm)
        k4 = (r + step * k3) @ _skew(w1)
        r = r + step / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(r)
    return times, np.array(out)


def _rotation_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle [rad] of a^T b for stacks of rotation matrices."""
    rel = np.swapaxes(a, -1, -2) @ b
    skew = np.stack([rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0],
                     rel[:, 1, 0] - rel[:, 0, 1]], axis=1)
    return np.arctan2(np.linalg.norm(skew, axis=1) / 2, (np.trace(rel, axis1=1, axis2=2) - 1) / 2)


@pytest.mark.parametrize("motion", [
    mo.SineMotion(),
    # Large angles so that rates and Euler rates differ by far more than the tolerance.
    mo.SineMotion(SineSettings(amplitude_deg=np.array([40.0, 30.0, 60.0]),
                               frequency=np.array([0.3, 0.2, 0.25]),
                               phase_deg=np.array([10.0, 70.0, -30.0]))),
    mo.BoatMotion(BoatSettings(trim_deg=np.array([2.0, -3.0, 20.0]))),
], ids=["sine-default", "sine-large", "boat"])
def test_integrating_body_rates_gives_back_the_attitude(motion):
    times, integrated = _integrate_attitude(motion, duration=20.0, step=1e-3)
    expected = _inertial_R_base(motion.attitude(times))
    assert np.max(_rotation_angle(integrated, expected)) < INTEGRATION_TOL


def test_body_rates_are_not_the_euler_rates():
    motion = mo.SineMotion(SineSettings(amplitude_deg=np.array([40.0, 30.0, 60.0])))
    t = np.linspace(0.0, 10.0, 101)
    w, _ = motion.rates(t)
    assert np.max(np.abs(w - motion.euler_rates(t))) > 1e-2


@pytest.mark.parametrize("motion", [mo.SineMotion(), mo.BoatMotion()], ids=["sine", "boat"])
def test_dw_is_the_time_derivative_of_w(motion):
    t = np.linspace(0.5, 30.0, 257)
    h = 1e-5
    w, dw = motion.rates(t)
    numeric = (motion.rates(t + h)[0] - motion.rates(t - h)[0]) / (2 * h)
    assert np.max(np.abs(numeric - dw)) < DERIVATIVE_RTOL * np.max(np.abs(dw))


def test_shapes_and_protocol():
    for motion in (mo.SineMotion(), mo.BoatMotion()):
        assert isinstance(motion, mo.Motion)
        w, dw = motion.rates(np.linspace(0, 1, 7))
        assert w.shape == dw.shape == motion.attitude(np.linspace(0, 1, 7)).shape == (7, 3)
        assert motion.end_time is None
        assert motion.describe()["name"] == motion.name


def test_sine_defaults_are_the_issue_values():
    t = np.linspace(0, 20, 20001)
    angles = mo.SineMotion().attitude(t)
    np.testing.assert_allclose(np.degrees(np.max(angles, axis=0)), [5.0, 3.0, 2.0], rtol=1e-6)


#: The closed form and the motion evaluate the same sinusoid: rounding only.
SINE_RTOL = 1e-12


def test_sine_phase_is_in_degrees_from_the_config(tmp_path):
    """[motion.sine] phase_deg shifts each axis by its phase in degrees: the attitude is
    the closed form A sin(2 pi f t + phase), and phases 360 f_i T0 make the whole motion
    (rates too) the phase-0 motion a time T0 later."""
    from isp_codegen.config import load_config

    frequency, shift = np.array([0.2, 0.15, 0.1]), 1.25        # [Hz], [s]
    phase = 360.0 * frequency * shift                          # 90, 67.5, 45 deg
    path = tmp_path / "sine.toml"
    path.write_text("[motion.sine]\namplitude_deg = [4.0, 3.0, 2.0]\n"
                    f"frequency = [{', '.join(map(str, frequency))}]\n"
                    f"phase_deg = [{', '.join(map(str, phase))}]\n")
    config = load_config(path)
    phased = mo.motion_from_spec("sine", config)
    t = np.linspace(0.0, 3.0, 31)
    closed_form = np.radians([4.0, 3.0, 2.0]) * np.sin(2 * np.pi * np.outer(t, frequency)
                                                       + np.radians(phase))
    np.testing.assert_allclose(phased.attitude(t), closed_form, rtol=SINE_RTOL, atol=1e-15)
    plain = mo.SineMotion(SineSettings(amplitude_deg=np.array([4.0, 3.0, 2.0]),
                                       frequency=frequency))
    for a, b in zip(phased.rates(t), plain.rates(t + shift)):
        np.testing.assert_allclose(a, b, rtol=SINE_RTOL, atol=1e-15)
    assert np.abs(phased.rates(t)[0] - plain.rates(t)[0]).max() > 1e-3   # the phase matters


@pytest.mark.parametrize("motion", [mo.SineMotion(), mo.BoatMotion()], ids=["sine", "boat"])
def test_a_scalar_time_is_one_row(motion):
    """rates(0.5) and attitude(0.5) are the rows of rates([0.5]) (shape (1, 3))."""
    for scalar, row in zip(motion.rates(0.5), motion.rates(np.array([0.5]))):
        assert scalar.shape == (1, 3)
        np.testing.assert_array_equal(scalar, row)
    assert motion.attitude(0.5).shape == (1, 3)
    grid = motion.rates(np.array([[0.5, 1.0]]))[0]      # any shape is flattened
    np.testing.assert_array_equal(grid, motion.rates(np.array([0.5, 1.0]))[0])


def test_pierson_moskowitz_holds_the_variance_of_hs():
    # Closed form: the two-parameter spectrum integrates to m0 = Hs^2 / 16.
    omega = np.linspace(0.05, 60.0, 400001)
    s = mo.wave_spectrum(omega, hs=2.0, tp=7.0, kind="pierson-moskowitz")
    area = np.sum(np.diff(omega) * (s[1:] + s[:-1]) / 2)   # trapezoid rule
    assert area == pytest.approx(2.0 ** 2 / 16, rel=1e-4)
    assert omega[np.argmax(s)] == pytest.approx(2 * np.pi / 7.0, rel=1e-3)


def test_boat_is_reproducible_from_the_seed():
    t = np.linspace(0, 30, 301)
    a = mo.BoatMotion(BoatSettings(seed=5)).attitude(t)
    np.testing.assert_array_equal(a, mo.BoatMotion(BoatSettings(seed=5)).attitude(t))
    assert not np.allclose(a, mo.BoatMotion(BoatSettings(seed=6)).attitude(t))


def test_boat_default_rolls_a_few_degrees_rms():
    t = np.arange(0.0, 1200.0, 0.05)
    rms = np.degrees(np.std(mo.BoatMotion().attitude(t), axis=0))
    assert 2.0 < rms[0] < 6.0           # roll
    assert 1.0 < rms[1] < rms[0]        # pitch
    assert 0.2 < rms[2] < rms[1]        # yaw


def test_boat_trim_is_the_mean_attitude_and_calm_sea_is_still():
    settings = BoatSettings(hs=0.0, trim_deg=np.array([1.0, -2.0, 30.0]))
    motion = mo.BoatMotion(settings)
    t = np.linspace(0, 10, 11)
    np.testing.assert_allclose(np.degrees(motion.attitude(t)), np.tile([1.0, -2.0, 30.0], (11, 1)))
    w, dw = motion.rates(t)
    assert np.all(w == 0) and np.all(dw == 0)


def test_boat_uniform_grid_shortcut_matches_the_direct_sum():
    motion = mo.BoatMotion()
    grid = 3.0 + np.arange(10000) * 5e-5
    scattered = grid + np.linspace(0, 1e-9, grid.size) ** 2 * 1e6  # off the grid by up to 1 us
    for t in (grid, scattered):
        direct = (np.exp(np.outer(t, 1j * motion._omega)) @ motion._coef).real
        np.testing.assert_allclose(motion.attitude(t), direct, atol=1e-14)
        if t is grid:   # the evenly spaced times took the shortcut, a table of exp(j w k h)
            assert motion._table_key == pytest.approx(5e-5, rel=1e-9)


# --- csv -------------------------------------------------------------------------------

def _write_log(path: Path, header: str, rows: list[str]) -> Path:
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def _smooth_log(tmp_path: Path, header: str = "t,p,q,r", scale: float = 1.0,
                t0: float = 0.0) -> Path:
    t = np.arange(0.0, 2.0 + 1e-9, 1e-3)
    rows = [f"{t0 + ti:.17g},{scale * np.sin(2 * np.pi * ti):.17g},"
            f"{scale * 0.5 * np.cos(2 * np.pi * ti):.17g},{scale * 0.1 * ti:.17g}" for ti in t]
    return _write_log(tmp_path / "imu.csv", header, rows)


def _expected(t):
    w = np.column_stack([np.sin(2 * np.pi * t), 0.5 * np.cos(2 * np.pi * t), 0.1 * t])
    dw = np.column_stack([2 * np.pi * np.cos(2 * np.pi * t), -np.pi * np.sin(2 * np.pi * t),
                          0.1 + 0 * t])
    return w, dw


def test_csv_spline_resamples_and_differentiates(tmp_path):
    motion = mo.motion_from_spec(f"csv:{_smooth_log(tmp_path)}", Config())
    assert isinstance(motion, mo.CsvMotion) and motion.end_time == pytest.approx(2.0)
    t = np.linspace(0.2, 1.8, 777)   # away from the natural ends, where the spline bends to d2=0
    w, dw = motion.rates(t)
    w_ref, dw_ref = _expected(t)
    assert np.max(np.abs(w - w_ref)) < SPLINE_TOL
    assert np.max(np.abs(dw - dw_ref)) < SPLINE_DERIVATIVE_TOL
    assert motion.attitude(t) is None


def test_csv_degrees_per_second_and_time_offset(tmp_path):
    path = _smooth_log(tmp_path, header="time [s], p [deg/s], q_deg_s, r (dps), ax",
                       scale=180 / np.pi, t0=100.0)
    # The extra column "ax" holds nothing: rows have four cells, it is ignored (an
    # accelerometer needs ay and az too; a lone ax is not one, and a warning says so).
    with pytest.warns(RuntimeWarning, match="not an accelerometer"):
        motion = mo.CsvMotion(path)
    t = np.linspace(0.2, 1.8, 55)
    assert np.max(np.abs(motion.rates(t)[0] - _expected(t)[0])) < SPLINE_TOL
    assert motion.t0 == 100.0


def test_csv_columns_in_any_order_with_comments(tmp_path):
    rows = [f"{3 * k},{2 * k},{k},{0.1 * k}" for k in range(6)]
    path = tmp_path / "imu.csv"
    path.write_text("# logged on deck\n\nR, Q, P, T\n" + "\n".join(rows) + "\n")
    motion = mo.CsvMotion(path)
    assert motion.end_time == pytest.approx(0.5)
    w, _ = motion.rates(np.array([0.1, 0.4]))
    np.testing.assert_allclose(w, [[1.0, 2.0, 3.0], [4.0, 8.0, 12.0]], atol=1e-12)


def test_spline_hits_the_knots_exactly():
    x = np.array([0.0, 0.3, 0.5, 1.4, 2.0])
    y = np.array([[1.0], [-2.0], [0.5], [4.0], [3.0]])
    spline = mo.NaturalCubicSpline(x, y)
    np.testing.assert_allclose(spline(x), y, atol=1e-14)
    # A straight line is reproduced with its slope, ends included.
    line = mo.NaturalCubicSpline(x, 2 * x[:, None] - 1)
    np.testing.assert_allclose(line(np.array([0.0, 0.7, 2.0]), derivative=1), 2.0, atol=1e-13)


@pytest.mark.parametrize("header, rows, words", [
    ("t,p,q,r", ["0,0,0,0", "0.1,nan,0,0", "0.2,0,0,0", "0.3,0,0,0"], ["line 3", "'p'", "finite"]),
    ("t,p,q,r", ["0,0,0,0", "0.1,0,0,0", "0.2,0,x,0", "0.3,0,0,0"], ["line 4", "'q'", "not a number"]),
    ("t,p,q", ["0,0,0", "0.1,0,0", "0.2,0,0", "0.3,0,0"], ["line 1", "missing column r"]),
    ("time,x,y,z", ["0,0,0,0"], ["missing columns p, q, r"]),
    ("t,p,q,r", ["0,0,0,0", "0.2,0,0,0", "0.1,0,0,0", "0.3,0,0,0"], ["line 4", "backwards"]),
    ("t,p,q,r", ["0,0,0,0", "0.1,0,0,0", "0.1,0,0,0", "0.3,0,0,0"], ["line 4", "repeats"]),
    ("t,p,q,r", ["0,0,0,0", "0.1,0,0,0", "0.2,0,0,0"], ["too short", "3 samples"]),
    ("t,p [rpm],q,r", ["0,0,0,0"], ["column 2", "unknown unit"]),
    ("t,p,q,r", ["0,0,0,0", "0.1,0,0", "0.2,0,0,0", "0.3,0,0,0"], ["line 3", "no value"]),
    ("t,p,p,r", ["0,0,0,0"], ["twice"]),
])
def test_bad_logs_name_the_file_line_and_problem(tmp_path, header, rows, words):
    path = _write_log(tmp_path / "bad.csv", header, rows)
    with pytest.raises(UserError) as info:
        mo.CsvMotion(path)
    message = str(info.value)
    assert str(path) in message and "\n" not in message
    for word in words:
        assert word in message


def test_empty_and_missing_logs(tmp_path):
    (tmp_path / "empty.csv").write_text("# nothing\n\n")
    with pytest.raises(UserError, match="empty log"):
        mo.CsvMotion(tmp_path / "empty.csv")
    with pytest.raises(UserError, match="no such file"):
        mo.motion_from_spec(f"csv:{tmp_path / 'absent.csv'}")


def test_a_log_shorter_than_the_duration_is_refused(tmp_path):
    motion = mo.CsvMotion(_smooth_log(tmp_path))
    mo.require_duration(motion, 2.0)
    with pytest.raises(UserError, match="shorter than the requested duration"):
        mo.require_duration(motion, 2.5)


@pytest.mark.parametrize("spec", ["wave", "csv:", "Sine", ""])
def test_unknown_motion_spec(spec):
    with pytest.raises(UserError, match="unknown motion"):
        mo.motion_from_spec(spec)


def test_rates_memo_returns_the_same_rates_and_evaluates_once():
    from isp_codegen.motion import RatesMemo, motion_from_spec

    calls = []
    base = motion_from_spec("sine")

    class Counting:
        name, end_time = base.name, base.end_time

        def rates(self, t):
            calls.append(len(t))
            return base.rates(t)

    memo = RatesMemo(Counting())
    t = np.linspace(0.0, 1.0, 101)
    first, again = memo.rates(t), memo.rates(t.copy())
    assert calls == [101]
    np.testing.assert_array_equal(first[0], base.rates(t)[0])
    assert again[0] is first[0] and memo.name == base.name
    tiny = RatesMemo(Counting(), limit_bytes=10)   # over the limit: nothing kept
    tiny.rates(t), tiny.rates(t)
    assert calls == [101, 101, 101]


#: One wave, sampled from its own closed form: rounding only.
ONE_WAVE_RTOL = 1e-9


def test_one_wave_through_the_hull_responses():
    """With one harmonic and no spreading, each axis is one sinusoid whose complex
    amplitude is excitation x slope x the second-order response wn^2 / (wn^2 - w^2 +
    2 j zeta wn w), excitation [-j sin b, j cos b, yaw_gain sin 2b] for the heading b (roll
    and pitch follow the slope, a quarter period from the elevation). The
    ratios of the axes' amplitudes (in magnitude and phase) need no slope or phase."""
    settings = BoatSettings(harmonics=1, spreading=False, heading_deg=30.0, yaw_gain=1.5,
                            natural_period=np.array([3.0, 2.5, 8.0]),
                            damping=np.array([0.15, 0.4, 0.7]))
    motion = mo.BoatMotion(settings)
    omega = float(motion._omega[0])            # the one wave frequency drawn [rad/s]
    t = np.array([0.0, 0.7])
    angle, rate = motion.attitude(t), motion.euler_rates(t)
    # angle = Re(C e^{j w t}), rate = Re(j w C e^{j w t}): C e^{j w t} = angle - j rate / w.
    c = (angle - 1j * rate / omega) * np.exp(-1j * omega * t)[:, None]
    np.testing.assert_allclose(c[0], c[1], rtol=ONE_WAVE_RTOL)   # one sinusoid per axis
    wn = 2 * np.pi / settings.natural_period
    response = wn ** 2 / (wn ** 2 - omega ** 2 + 2j * settings.damping * wn * omega)
    b = np.radians(30.0)
    expected = np.array([-1j * np.sin(b), 1j * np.cos(b), 1.5 * np.sin(2 * b)]) * response
    np.testing.assert_allclose(c[0] / c[0][1], expected / expected[1], rtol=ONE_WAVE_RTOL)
    # One wave of height Hs: amplitude Hs / (2 sqrt 2) (variance Hs^2 / 16), slope
    # effective_slope * k a with the deep-water k = w^2 / g.
    slope = settings.effective_slope * settings.hs / (2 * np.sqrt(2)) * omega ** 2 / mo.GRAVITY
    np.testing.assert_allclose(np.abs(c[0]), slope * np.abs(expected), rtol=ONE_WAVE_RTOL)


def test_csv_time_in_milliseconds(tmp_path):
    t = np.arange(0.0, 2.0 + 1e-9, 1e-2)
    rows = [f"{1000 * ti:.6f},{np.sin(ti):.17g},0,0" for ti in t]
    path = _write_log(tmp_path / "ms.csv", "time [ms],p,q,r", rows)
    motion = mo.CsvMotion(path)
    assert motion.end_time == pytest.approx(2.0)
    np.testing.assert_allclose(motion.rates(np.array([0.5, 1.5]))[0][:, 0], np.sin([0.5, 1.5]),
                               atol=1e-7)


#: Slopes of the spline just left and right of a knot, 1e-9 s apart: the difference is
#: the second derivative times 2e-9 (~1e-8 here), and a kink would be of order 1.
KNOT_SLOPE_ATOL = 1e-6


def test_spline_slope_is_continuous_at_the_knots_of_an_uneven_log(tmp_path):
    """A cubic spline is C2: on knots spaced unevenly its slope (the logged rates' time
    derivative dw) has no jump at any knot."""
    rng = np.random.default_rng(SEED)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.005, 0.02, 150))])
    rows = [f"{ti:.17g},{np.sin(3 * ti):.17g},{ti ** 2:.17g},{np.cos(ti):.17g}" for ti in t]
    motion = mo.CsvMotion(_write_log(tmp_path / "uneven.csv", "t,p,q,r", rows))
    knots = t[1:-1]
    left = motion.rates(knots - 1e-9)[1]
    right = motion.rates(knots + 1e-9)[1]
    np.testing.assert_allclose(left, right, atol=KNOT_SLOPE_ATOL)
    np.testing.assert_allclose(motion.rates(t)[0][:, 0], np.sin(3 * t), atol=1e-12)


#: Directions come from a linear interpolation of the inverse CDF on a 2001-point grid
#: over [-pi/2, pi/2]: its error is ~2.5e-6 rad for probabilities in [0.001, 0.999].
DIRECTION_ATOL = 1e-5   # [rad]


def test_wave_directions_are_the_inverse_of_the_cos_squared_cdf():
    """Spreading draws directions from D(theta) = 2/pi cos^2(theta) on [-pi/2, pi/2],
    whose CDF is (theta + pi/2) / pi + sin(2 theta) / (2 pi): each uniform draw u maps to
    the theta where the CDF is u (found here by bisection)."""
    from isp_codegen.motion.boat import _cos2_directions

    u = np.linspace(0.001, 0.999, 999)

    class Draws:   # a generator whose uniform draws are u
        def uniform(self, low, high, n):
            assert (low, high, n) == (0.0, 1.0, u.size)
            return u

    def cdf(theta):
        return (theta + np.pi / 2) / np.pi + np.sin(2 * theta) / (2 * np.pi)

    low, high = np.full(u.size, -np.pi / 2), np.full(u.size, np.pi / 2)
    for _ in range(60):
        mid = (low + high) / 2
        below = cdf(mid) < u
        low, high = np.where(below, mid, low), np.where(below, high, mid)
    np.testing.assert_allclose(_cos2_directions(Draws(), u.size), (low + high) / 2, rtol=0,
                               atol=DIRECTION_ATOL)


# --- the third derivatives the knots carry, and the boat's translation -----------------

#: Central differences of dw with h = 1e-5 s: truncation ~h^2 |d4w| / 6, rounding
#: ~eps |dw| / h, both far below this share of |ddw|.
JERK_RTOL = 1e-6
#: Second central differences of the displacement with h = 1e-3 s: truncation
#: ~h^2 w_max^2 / 12 ~ 1e-5 relative for waves up to 10 rad/s; rounding ~eps |x| / h^2.
ACCELERATION_RTOL = 1e-4

_LARGE_SINE = mo.SineMotion(SineSettings(amplitude_deg=np.array([40.0, 30.0, 60.0]),
                                         frequency=np.array([0.3, 0.2, 0.25]),
                                         phase_deg=np.array([10.0, 70.0, -30.0])))


@pytest.mark.parametrize("motion", [
    _LARGE_SINE,   # large angles, every axis moving: every term of the jerk matters
    mo.BoatMotion(BoatSettings(trim_deg=np.array([2.0, -3.0, 20.0]))),
], ids=["sine-large", "boat"])
def test_ddw_is_the_time_derivative_of_dw(motion):
    """The knots carry ddw for the quintic interpolant: a wrong term of the jerk (or of the
    angles' third derivative) bends the motion between knots, which nothing else sees."""
    t = np.linspace(0.5, 30.0, 257)
    h = 1e-5
    w, dw, ddw = motion.rates_with_jerk(t)
    # The same w and dw as rates() gives, to rounding (the boat sums them in another order).
    np.testing.assert_allclose(np.hstack([w, dw]), np.hstack(motion.rates(t)), rtol=0, atol=1e-13)
    numeric = (motion.rates(t + h)[1] - motion.rates(t - h)[1]) / (2 * h)
    assert np.max(np.abs(numeric - ddw)) < JERK_RTOL * np.max(np.abs(ddw))


def test_the_boats_acceleration_is_the_second_derivative_of_its_displacement():
    """Heave, sway and surge load an imbalanced gimbal through their acceleration: it must be
    d^2/dt^2 of the displacement the boat reports, on all three axes."""
    motion = mo.BoatMotion(BoatSettings(trim_deg=np.array([2.0, -3.0, 20.0])))
    t = np.linspace(1.0, 40.0, 301)
    h = 1e-3
    x = [motion.centre_displacement(t + k * h) for k in (-1, 0, 1)]
    numeric = (x[0] - 2 * x[1] + x[2]) / h ** 2
    acceleration = motion._linear_acceleration(t)
    assert acceleration.shape == (t.size, 3)
    scale = np.max(np.abs(acceleration), axis=0)
    assert np.all(scale > 0)   # every axis translates in the default sea
    assert np.all(np.max(np.abs(numeric - acceleration), axis=0) < ACCELERATION_RTOL * scale)


@pytest.mark.parametrize("n_knots", [3, 4, 9])
def test_the_natural_spline_is_scipys_on_uneven_knots(n_knots):
    """An independent natural cubic spline (SciPy's) through the same uneven samples; three
    knots leave one interior second derivative, the smallest system the solver sees."""
    from scipy.interpolate import CubicSpline
    rng = np.random.default_rng(SEED)
    x = np.cumsum(rng.uniform(0.5, 2.0, n_knots))
    y = rng.normal(size=(n_knots, 2))
    ours = mo.NaturalCubicSpline(x, y)
    theirs = CubicSpline(x, y, bc_type="natural")
    t = np.linspace(x[0], x[-1], 97)
    for derivative in (0, 1, 2):
        np.testing.assert_allclose(ours(t, derivative=derivative), theirs(t, derivative),
                                   rtol=1e-12, atol=1e-12)


def test_a_log_chunks_knots_bracket_the_chunk(tmp_path):
    """The knots of a chunk must start at the log's last sample at or before its start and end
    at the first at or after its end, or the chunk's first steps extrapolate."""
    motion = mo.motion_from_spec(f"csv:{_smooth_log(tmp_path)}", Config())   # 1 kHz samples
    knots = motion.knot_times(0.5004, 0.7996)
    assert knots[0] == pytest.approx(0.500, abs=1e-12)
    assert knots[-1] == pytest.approx(0.800, abs=1e-12)
    np.testing.assert_allclose(np.diff(knots), 1e-3, rtol=1e-9)
    on_sample = motion.knot_times(0.5, 0.8)
    assert on_sample[0] == pytest.approx(0.5, abs=1e-12)
    assert on_sample[-1] == pytest.approx(0.8, abs=1e-12)

#: The boat's angles and heave re-summed here from their definitions: the same sums of
#: sinusoids in another order, rounding only (angles ~0.1 rad, 40 terms).
BOAT_RESUM_ATOL = 1e-12

#: Every [motion.boat] key away from its default and the axes unlike each other, so that
#: a key ignored, a constant changed or two axes' values exchanged moves the motion.
_BOAT_TOML = """[motion.boat]
hs = 1.5
tp = 6.0
spectrum = "{spectrum}"
peak_enhancement = 2.0
heading_deg = 60.0
spreading = {spreading}
natural_period = [2.7, 3.3, 6.0]
damping = [0.2, 0.35, 0.5]
effective_slope = 0.6
yaw_gain = 1.7
trim_deg = [1.0, -2.0, 3.0]
harmonics = 40
seed = 7
heave_period = 2.0
heave_damping = 0.25
heave_gain = 0.8
surge_sway_gain = 0.9
"""


def _jonswap(omega, hs, tp, gamma):
    """Bretschneider times gamma^exp(-(w - wp)^2 / (2 s^2 wp^2)), s = 0.07 | 0.09 [m^2 s]."""
    wp = 2 * np.pi / tp
    pm = 5 / 16 * hs ** 2 * wp ** 4 * omega ** -5.0 * np.exp(-5 / 4 * (wp / omega) ** 4)
    s = np.where(omega > wp, 0.09, 0.07)
    return pm * gamma ** np.exp(-((omega - wp) / (s * wp)) ** 2 / 2)


@pytest.mark.parametrize("spectrum, spreading", [("jonswap", "true"),
                                                 ("pierson-moskowitz", "false")])
def test_boat_motion_is_its_sea_re_summed_from_every_config_key(spectrum, spreading, tmp_path):
    """The boat motion of a config with every [motion.boat] key changed is the sum its
    docstring defines, re-summed here component by component: draws (frequency in each
    band, phase, cos^2 direction) from the seed, amplitudes from the spectrum scaled to the
    variance (Hs/4)^2, slope effective_slope k a, excitation [-j sin b, j cos b,
    yaw_gain sin 2b],
    each axis's second-order response, the trim; heave through its own response, surge and
    sway a quarter period ahead. Catches a key the motion ignores (peak_enhancement,
    heave_period, heave_damping had no effect test), a wrong spectrum constant, and
    per-axis periods or damping ratios taken in another axis order."""
    from isp_codegen.config import load_config
    from isp_codegen.motion.boat import _cos2_directions

    path = tmp_path / "boat.toml"
    path.write_text(_BOAT_TOML.format(spectrum=spectrum, spreading=spreading))
    motion = mo.motion_from_spec("boat", load_config(path))
    n, hs, tp = 40, 1.5, 6.0
    rng = np.random.default_rng(7)
    wp = 2 * np.pi / tp
    edges = np.linspace(0.4 * wp, 4.0 * wp, n + 1)
    omega = edges[:-1] + np.diff(edges) * rng.uniform(0.0, 1.0, n)
    phase = rng.uniform(0.0, 2 * np.pi, n)
    direction = _cos2_directions(rng, n) if spreading == "true" else np.zeros(n)
    density = _jonswap(omega, hs, tp, 2.0 if spectrum == "jonswap" else 1.0)
    a = np.sqrt(2 * density * np.diff(edges))
    a *= (hs / 4) / np.sqrt(np.sum(a ** 2) / 2)
    beta = np.radians(60.0) + direction
    t = np.linspace(0.0, 20.0, 57)
    arg = np.outer(t, omega) + phase                       # (times, components)
    expected = np.empty((t.size, 3))
    for i, (period, zeta, gain) in enumerate(zip([2.7, 3.3, 6.0], [0.2, 0.35, 0.5],
                                                  [-1j * np.sin(beta), 1j * np.cos(beta),
                                                   1.7 * np.sin(2 * beta)])):
        wn = 2 * np.pi / period
        h = gain * wn ** 2 / (wn ** 2 - omega ** 2 + 2j * zeta * wn * omega)
        slope = 0.6 * a * omega ** 2 / 9.80665
        expected[:, i] = np.radians([1.0, -2.0, 3.0][i]) + np.sum(
            slope * np.abs(h) * np.cos(arg + np.angle(h)), axis=1)
    np.testing.assert_allclose(motion.attitude(t), expected, rtol=0, atol=BOAT_RESUM_ATOL)
    wz = 2 * np.pi / 2.0
    hz = 0.8 * wz ** 2 / (wz ** 2 - omega ** 2 + 2j * 0.25 * wz * omega)
    heave = -np.sum(a * np.abs(hz) * np.cos(arg + np.angle(hz)), axis=1)   # z down
    orbital = 0.9 * a * np.sin(arg)                          # Re(-j a e^{j arg})
    displacement = motion.centre_displacement(t)
    np.testing.assert_allclose(displacement[:, 2], heave, rtol=0, atol=BOAT_RESUM_ATOL)
    np.testing.assert_allclose(displacement[:, 0], -np.sum(np.cos(beta) * orbital, axis=1),
                               rtol=0, atol=BOAT_RESUM_ATOL)
    np.testing.assert_allclose(displacement[:, 1], -np.sum(np.sin(beta) * orbital, axis=1),
                               rtol=0, atol=BOAT_RESUM_ATOL)


def test_jonswap_with_unit_peak_enhancement_is_pierson_moskowitz():
    """JONSWAP is Pierson-Moskowitz times gamma^r: at gamma = 1 the two seas are one, and
    at the standard 3.3 the peak stands higher. Catches peak_enhancement read but not
    passed to the spectrum, and the spectrum key ignored."""
    t = np.linspace(0.0, 30.0, 61)
    pm = mo.BoatMotion(BoatSettings(spectrum="pierson-moskowitz")).attitude(t)
    unit = mo.BoatMotion(BoatSettings(spectrum="jonswap", peak_enhancement=1.0)).attitude(t)
    np.testing.assert_allclose(unit, pm, rtol=0, atol=BOAT_RESUM_ATOL)
    peaked = mo.BoatMotion(BoatSettings(spectrum="jonswap", peak_enhancement=3.3)).attitude(t)
    assert np.abs(peaked - pm).max() > 1e3 * BOAT_RESUM_ATOL
    omega = np.linspace(0.5, 3.0, 7)
    np.testing.assert_allclose(mo.wave_spectrum(omega, 1.0, 5.0, "jonswap", 2.5),
                               _jonswap(omega, 1.0, 5.0, 2.5), rtol=1e-12)


#: The issue's bound on a small slope-following hull's deck-parallel specific force: with
#: the tilt in quadrature an independent estimate gives about 0.14 m/s^2 rms; with the old
#: in-phase tilt it read 0.98 and 0.68 [m/s^2].
SLOPE_FOLLOWER_RMS = 0.3  # [m/s^2]


def test_a_small_slope_following_hull_reads_almost_no_deck_parallel_specific_force():
    """At the free surface a - g is normal to the surface. A hull that follows the slope
    (effective_slope 1, 0.3 s roll and pitch periods, no lever arm) rides with its deck
    along the surface, so the specific force along its deck, x and y of B, is second order
    in the slope: under 0.3 m/s^2 rms, while g sin(tilt) of the same tilt would be
    several times that."""
    settings = BoatSettings(effective_slope=1.0, natural_period=np.array([0.3, 0.3, 8.0]),
                            lever_arm=np.zeros(3))
    motion = mo.BoatMotion(settings)
    t = np.linspace(0.0, 600.0, 60001)
    force = motion.specific_force(t, mo.GRAVITY)
    deck = np.sqrt(np.mean(force[:, :2] ** 2, axis=0))
    assert np.all(deck < SLOPE_FOLLOWER_RMS), deck
    tilt = np.sqrt(np.mean(motion.attitude(t)[:, :2] ** 2, axis=0))
    assert np.all(mo.GRAVITY * tilt > 3 * deck)   # the tilt alone would read far more
