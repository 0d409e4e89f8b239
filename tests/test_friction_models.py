"""The joint friction models (``friction`` in a gimbal file): stick-slip's exact stuck
phase and located events, LuGre's bristle, against closed forms and independent
event-located integrations (SciPy's solve_ivp with events, written out here).

The bodies: a tilt joint (axis y) carrying a body of mass m whose centre of mass is d
ahead of O along its x axis, on a pan joint (axis z), on a still, level base, no
control torque (the ``none`` law). Gravity along B's z (down) puts the torque
-m g d cos(theta) about the tilt axis and none about the pan axis, and with principal
inertias the two joints do not couple: the tilt joint alone is

    I theta'' = -m g d cos(theta) - D theta' - friction,   I = I_yy + m d^2.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from isp_codegen.config import default_config
from isp_codegen.errors import UserError
from isp_codegen.gimbal.gimbal_file import gimbal_toml, parse_gimbal
from isp_codegen.gimbal.gimbal_model import gimbal_model
from isp_codegen.loop.loops import backend_for
from isp_codegen.loop.simulate import simulate

#: "Exactly stuck": a stuck joint's rate and acceleration are exact zeros, so RK4
#: leaves its angle to the bit; this bounds it over the run [rad].
STUCK_ATOL = 1e-12
#: The moving phases against the independent solution: RK4 at the default step
#: 1e-4 s on motions of 5 to 100 rad/s^2 errs by ~1e-12 relative; its event
#: location to a 1e-13 fraction of a step. 1e-6 is the judged tolerance.
MOVING_RTOL = 1e-6
#: The stopping angle [rad] and instant [s] against the independent solution.
STOP_ATOL = 1e-6
#: The located instant against the closed form [s]: the bracket is 1e-13 of the step;
#: RK4's error in the rate (~1e-12 relative, or 1e-9 at a 0.01 s step) over the
#: deceleration puts the crossing within ~1e-11 s.
INSTANT_ATOL = 1e-9
#: solve_ivp's tolerances (far below the ones above).
IVP = {"rtol": 1e-12, "atol": 1e-14, "method": "DOP853"}

G = 9.8                     # [m/s^2]
MASS, NOSE = 1.0, 0.01      # [kg], [m]: m g d = 0.098 N m
I_YY = 3e-3                 # [kg m^2] about the centre of mass
I_TILT = I_YY + MASS * NOSE ** 2


class Still:
    """A still, level base."""

    name = "still"
    end_time = None

    def rates(self, t):
        zeros = np.zeros((np.atleast_1d(t).size, 3))
        return zeros, zeros

    def describe(self):
        return {"name": self.name}


def tilt_file(tmp_path, *, friction="stick-slip", coulomb=0.15, viscous=0.0, extra="",
              mass=MASS, pan_friction="stick-slip", name="tilt"):
    text = f"""name = "{name}"
stabilize = "direction"
los_axis = "x"
gravity = {G}

[[joint]]
name = "pan"
axis = "z"
inertia = [6e-4, 4e-4, 5e-4, 0.0, 0.0, 0.0]
viscous = 2e-3
coulomb = 4e-3
friction = "{pan_friction}"

[[joint]]
name = "tilt"
axis = "y"
inertia = [2e-3, {I_YY}, 3e-3, 0.0, 0.0, 0.0]
mass = {mass}
com = [{NOSE}, 0.0, 0.0]
viscous = {viscous}
coulomb = {coulomb}
friction = "{friction}"
{extra}
"""
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return gimbal_model(str(path))


def fly(model, duration, dq0, backend="compiled", step=None):
    """The passive gimbal from q = 0 at rates dq0 (state order: tilt, pan), logged each step."""
    return simulate("none", Still(), duration, default_config(model), gimbal=model,
                    backend=backend, start="rest", q0=np.zeros(len(dq0)), dq0=dq0, log_every=1,
                    step=step)


def slip_reference(theta0, v0, t_end, *, coulomb, breakaway, viscous=0.0, mgd=MASS * G * NOSE,
                   stribeck=0.0, inertia=I_TILT):
    """The tilt joint by solve_ivp, phase by phase: slipping with the direction fixed
    until the rate reaches zero (an event), then stuck while |m g d cos| <= breakaway,
    else slipping the way the load pushes. Returns (dense solutions with their
    intervals, the stop instants and angles)."""
    def curve(v):
        return coulomb + (breakaway - coulomb) * np.exp(-(v / stribeck) ** 2) if stribeck \
            else coulomb

    t, th, v = 0.0, theta0, v0
    pieces, stops = [], []
    direction = np.sign(v0)
    while t < t_end:
        load = -mgd * np.cos(th)
        if direction == 0:
            if abs(load) <= breakaway:
                pieces.append((t, t_end, lambda s, th=th: np.array([th + 0 * s, 0 * s])))
                break
            direction = np.sign(load)

        def rhs(_, y, d=direction):
            return [y[1], (-mgd * np.cos(y[0]) - viscous * y[1] - d * curve(y[1])) / inertia]

        def stop(_, y, d=direction):
            return d * y[1]
        stop.terminal, stop.direction = True, -1
        sol = solve_ivp(rhs, (t, t_end), [th, v], events=stop, dense_output=True, **IVP)
        pieces.append((t, sol.t[-1], sol.sol))
        if sol.status != 1:
            break
        t, th, v = sol.t_events[0][0], sol.y_events[0][0][0], 0.0
        stops.append((t, th))
        direction = 0.0
    return pieces, stops


def evaluate(pieces, t):
    out = np.empty((t.size, 2))
    for start, end, f in pieces:
        inside = (t >= start) & (t <= end)
        out[inside] = np.array(f(t[inside])).T
    return out


def stop_instants(result, joint=0):
    """The logged step in which each stop falls: (t before, t after) where the rate goes
    from non-zero to an exact zero."""
    dq = result.dq[:, joint]
    at = np.flatnonzero((dq[:-1] != 0) & (dq[1:] == 0))
    return [(result.t[k], result.t[k + 1]) for k in at]


def test_a_joint_below_its_breakaway_torque_stays_exactly_stuck(tmp_path):
    """m g d = 0.098 N m < 0.15 N m: 10 s at rest on a still base, not a bit of motion;
    the same joint under "sign" creeps (the integrator's chatter about dq = 0)."""
    model = tilt_file(tmp_path)
    result = fly(model, 10.0, [0.0, 0.0])
    assert np.max(np.abs(result.q - result.q[0])) <= STUCK_ATOL
    assert np.all(result.dq == 0.0)
    # The friction that holds it is the load: +m g d about the tilt axis.
    assert result.extras["friction"][-1, 0] == pytest.approx(MASS * G * NOSE, rel=1e-12)
    sign = fly(tilt_file(tmp_path, friction="sign", pan_friction="sign", name="tilt-sign"),
               10.0, [0.0, 0.0])
    assert abs(sign.q[-1, 0]) > 1e-4   # 3.4 mrad in 10 s at the default step


def test_a_swinging_joint_stops_at_the_instant_and_angle_and_stays(tmp_path):
    """Thrown up at 2 rad/s against gravity and 0.15 N m of Coulomb friction (viscous
    0.002 N m s): it moves as the event-located solution does, stops in the step that
    holds the solution's stop and at its angle, and stays there."""
    model = tilt_file(tmp_path, viscous=2e-3)
    result = fly(model, 1.0, [2.0, 0.0])
    pieces, stops = slip_reference(0.0, 2.0, 1.0, coulomb=0.15, breakaway=0.15, viscous=2e-3)
    assert len(stops) == 1
    t_stop, angle = stops[0]
    reference = evaluate(pieces, result.t)
    moving = result.t < t_stop
    scale = np.max(np.abs(reference[:, 0]))
    assert np.max(np.abs(result.q[moving, 0] - reference[moving, 0])) <= MOVING_RTOL * scale
    assert np.max(np.abs(result.dq[moving, 0] - reference[moving, 1])) <= MOVING_RTOL * 2.0
    [(before, after)] = stop_instants(result)
    assert before < t_stop <= after + STOP_ATOL
    assert np.max(np.abs(result.q[~moving, 0] - angle)) <= STOP_ATOL
    assert np.ptp(result.q[~moving, 0]) <= STUCK_ATOL
    assert np.all(result.q[:, 1] == 0.0)   # the pan joint: no torque, stuck throughout


def test_the_stop_instant_of_a_decelerating_joint_is_located_inside_the_step(tmp_path):
    """No gravity, Coulomb and viscous friction: the closed form stops the joint at
    t* = (I/D) ln(1 + D v0 / F) at theta* = (I/D) ((v0 + F/D)(1 - e^(-D t*/I)) - F t*/I);
    a step of 0.01 s puts t* far inside one step, where only a located event finds it."""
    coulomb, viscous, v0 = 0.05, 2e-3, 1.5
    model = tilt_file(tmp_path, coulomb=coulomb, viscous=viscous, mass=0.0, name="tilt-free")
    inertia = I_YY
    t_star = inertia / viscous * np.log(1 + viscous * v0 / coulomb)
    theta_star = inertia / viscous * ((v0 + coulomb / viscous)
                                      * (1 - np.exp(-viscous * t_star / inertia))
                                      - coulomb * t_star / inertia)
    result = fly(model, 0.5, [v0, 0.0])
    assert result.q[-1, 0] == pytest.approx(theta_star, abs=STOP_ATOL)
    [(before, after)] = stop_instants(result)
    assert before < t_star <= after
    assert result.states["friction_event_t"][-1, 0] == pytest.approx(t_star, abs=INSTANT_ATOL)
    # A coarse step: the stop still at its angle (RK4 over the located piece).
    coarse = fly(model, 0.5, [v0, 0.0], step=0.01)
    assert coarse.q[-1, 0] == pytest.approx(theta_star, abs=1e-6)
    assert coarse.states["friction_event_t"][-1, 0] == pytest.approx(t_star, abs=INSTANT_ATOL)
    # The instant the driver located (its NumPy twin's record; the C's states agree with
    # the twin's, test_the_compiled_driver_and_its_numpy_twin_agree).
    for step in (None, 0.01):
        twin = fly(model, 0.5, [v0, 0.0], backend="casadi", step=step)
        located = backend_for("none", "full", "casadi", gimbal=model).located
        assert [joints for _, joints in located] == [(0,)]
        assert located[0][0] == pytest.approx(t_star, abs=INSTANT_ATOL)
        assert twin.q[-1, 0] == pytest.approx(theta_star, abs=STOP_ATOL)
        assert twin.states["friction_event_t"][-1, 0] == located[0][0]


def test_breakaway_reversal_and_sticking_of_a_pendulum(tmp_path):
    """Breakaway 0.05 N m < m g d: thrown up, the nose stops, breaks away backward,
    falls past hanging, swings with Stribeck friction and sticks where the load is
    below the breakaway torque: every phase as solve_ivp's, each stop at its angle."""
    extra = "breakaway = 0.05\nstribeck_velocity = 0.1"
    model = tilt_file(tmp_path, coulomb=0.03, viscous=1e-3, extra=extra, name="tilt-pendulum")
    duration = 6.0
    result = fly(model, duration, [1.0, 0.0])
    pieces, stops = slip_reference(0.0, 1.0, duration, coulomb=0.03, breakaway=0.05,
                                   viscous=1e-3, stribeck=0.1)
    assert len(stops) >= 3   # up, reversal, and at least one more swing
    reference = evaluate(pieces, result.t)
    last_stop = stops[-1][0]
    moving = result.t < last_stop - 1e-3
    scale = np.max(np.abs(reference[:, 0]))
    assert np.max(np.abs(result.q[moving, 0] - reference[moving, 0])) <= MOVING_RTOL * scale
    located = stop_instants(result)
    final = result.t > last_stop + 1e-3
    assert np.max(np.abs(result.q[final, 0] - stops[-1][1])) <= STOP_ATOL
    assert np.ptp(result.q[final, 0]) <= STUCK_ATOL
    assert located[-1][0] < last_stop <= located[-1][1]
    # The instants the compiled driver located: each switch's, logged in the state.
    instants = np.unique(result.states["friction_event_t"][:, 0])
    instants = instants[instants > 0]
    np.testing.assert_allclose(instants, [t for t, _ in stops], rtol=0, atol=INSTANT_ATOL)


def test_the_compiled_driver_and_its_numpy_twin_agree(tmp_path):
    """The C driver's events and the NumPy twin's (``friction_events``): same steps."""
    model = tilt_file(tmp_path, coulomb=0.03, extra="breakaway = 0.05", name="tilt-twin")
    compiled = fly(model, 0.4, [1.0, 0.5])
    casadi = fly(model, 0.4, [1.0, 0.5], backend="casadi")
    np.testing.assert_allclose(compiled.q, casadi.q, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(compiled.dq == 0, casadi.dq == 0)
    np.testing.assert_allclose(compiled.states["friction_event_t"],
                               casadi.states["friction_event_t"], rtol=0, atol=1e-12)
    assert np.unique(compiled.states["friction_event_t"]).size > 1   # an event located


class Swaying:
    """A base swaying in pitch and yaw (rates A w cos(w t)): a moving reference."""

    name = "swaying"
    end_time = None

    def rates(self, t):
        t = np.atleast_1d(t)[:, None]
        a, w = np.array([0.0, 0.3, 0.2]), np.array([1.0, 9.0, 7.0])
        return a * w * np.cos(w * t), -a * w ** 2 * np.sin(w * t)

    def describe(self):
        return {"name": self.name}


def test_a_sampled_controller_sticks_and_slips_the_same_in_c_and_numpy(tmp_path):
    """pid sampled at 1 kHz (its held torque jumps at every sample, where a stuck joint's
    holding torque is checked again) on a swaying base: the two drivers agree, and the
    joints do stick and slip."""
    model = tilt_file(tmp_path, coulomb=0.03, extra="breakaway = 0.05", name="tilt-sampled")
    runs = [simulate("pid", Swaying(), 0.3, default_config(model), gimbal=model,
                     backend=backend, log_every=1, controller_rate=1000.0)
            for backend in ("compiled", "casadi")]
    np.testing.assert_allclose(runs[0].q, runs[1].q, rtol=0, atol=1e-12)
    stuck = runs[0].dq == 0
    assert stuck.any() and (~stuck).any()


#: The hardware loop at 1/step on ideal sensors against the simulator's sampled loop:
#: the embedded controller's reference differs by O(T_s^2) (Heun against RK4), 1e-8 rad
#: over 0.3 s (as tests/test_hardware_gimbal.py measures); a stop or breakaway a step
#: apart would differ by far more.
HARDWARE_ATOL = 3e-8   # [rad]


def test_the_hardware_loop_locates_the_same_events(tmp_path):
    """The embedded pid through ideal sensors at 1/step flies the sampled simulation's
    stick and slip (its driver locates the events the same way)."""
    from dataclasses import replace

    from isp_codegen.board.hardware import simulate_hardware

    model = tilt_file(tmp_path, coulomb=0.03, extra="breakaway = 0.05", name="tilt-hw")
    config = default_config(model)
    config = replace(config, simulation=replace(config.simulation, start="rest"))
    hw = simulate_hardware("pid", Swaying(), 0.3, config, gimbal=model, log_every=1)
    sampled = simulate("pid", Swaying(), 0.3, config, controller_rate=1e4, gimbal=model,
                       log_every=1)
    rows = len(hw.t)
    np.testing.assert_allclose(hw.q, sampled.q[:rows], rtol=0, atol=HARDWARE_ATOL)
    np.testing.assert_array_equal(hw.dq == 0, sampled.dq[:rows] == 0)
    assert np.any(hw.dq[1:] == 0)   # it does stick


def three_joint_file(tmp_path, breakaway):
    """The paper's chain with an off-diagonal roll inertia and imbalanced bodies; the
    pitch joint stick-slip, roll and yaw frictionless ("sign" with no coulomb)."""
    text = f"""name = "chain"
stabilize = "attitude"
los_axis = "x"
gravity = {G}

[[joint]]
name = "yaw"
axis = "z"
inertia = [6.55e-3, 1.46e-3, 5.46e-3, 0.0, 0.0, 0.0]

[[joint]]
name = "pitch"
axis = "y"
inertia = [4.98e-3, 2.02e-3, 3.46e-3, 0.0, 0.0, 0.0]
mass = 0.5
com = [0.002, 0.0, 0.001]
coulomb = 0.005
friction = "stick-slip"
breakaway = {breakaway}

[[joint]]
name = "roll"
axis = "x"
inertia = [4e-4, 2.53e-4, 3.0e-4, 2e-5, 1e-5, -1.5e-5]
mass = 0.3
com = [0.0, 0.003, -0.002]
"""
    path = tmp_path / "chain.toml"
    path.write_text(text)
    return gimbal_model(str(path))


def chain_reference(model, dq0, t_end, breakaway, coulomb):
    """The chain by solve_ivp: pitch held (its row of M ddq = h replaced by ddq = 0, the
    others' rows solved), its holding torque (M ddq - h)_pitch, until that reaches the
    breakaway torque (an event); then all three free, the pitch slipping with -F_c."""
    bodies = model.body_parameters()
    mass_matrix, forces = model.function("mass_matrix"), model.function("generalized_forces")
    pitch, still = 1, dict(w=np.zeros(3), dw=np.zeros(3), specific_force=[0.0, 0.0, -G])

    def parts(y, friction):
        q, dq = y[:3], y[3:]
        M = np.array(mass_matrix(q=q, body_inertia=bodies["body_inertia"],
                                 mass=bodies["mass"], com=bodies["com"])["M"])
        tau = np.zeros(3)
        tau[pitch] = friction
        h = np.array(forces(q=q, dq=dq, tau=tau, body_inertia=bodies["body_inertia"],
                            mass=bodies["mass"], com=bodies["com"], viscous=np.zeros(3),
                            coulomb=np.zeros(3), **still)["h"]).ravel()
        return M, h

    def held(y):
        M, h = parts(y, 0.0)
        free = [0, 2]
        ddq = np.zeros(3)
        ddq[free] = np.linalg.solve(M[np.ix_(free, free)], h[free])
        return ddq, (M @ ddq - h)[pitch]

    def rhs_held(_, y):
        return np.concatenate([y[3:] * [1, 0, 1], held(y)[0]])

    def breaks(_, y):
        return breakaway - abs(held(y)[1])
    breaks.terminal = True
    y0 = np.concatenate([np.zeros(3), dq0])
    first = solve_ivp(rhs_held, (0.0, t_end), y0, events=breaks, dense_output=True, **IVP)
    assert first.status == 1, "the pitch joint must break away inside the run"
    t_break, y_break = first.t_events[0][0], first.y_events[0][0]
    direction = -np.sign(held(y_break)[1])

    def rhs_free(_, y):
        M, h = parts(y, -direction * coulomb)
        return np.concatenate([y[3:], np.linalg.solve(M, h)])

    def stops(t, y):   # not at the breakaway itself, where the rate starts at zero
        return direction * y[3 + pitch] if t > t_break else 1.0
    stops.terminal, stops.direction = True, -1
    second = solve_ivp(rhs_free, (t_break, t_end), y_break, events=stops, dense_output=True,
                       **IVP)
    return first, second, t_break, lambda y: held(y)[1]


# The passive imbalanced chain's linearization has an unstable pole (a body above its
# joint): the step check's warning is about that, not about the step.
@pytest.mark.filterwarnings("ignore::isp_codegen.analysis.stability.StepWarning")
def test_a_stuck_joint_in_a_chain_holds_and_breaks_away_at_the_instant(tmp_path):
    """Roll and yaw thrown into motion, pitch stuck: its angle does not move, the others
    move as the constrained system solved by solve_ivp does, and the pitch breaks away
    when its holding torque reaches the breakaway torque, at that instant."""
    dq0 = np.array([6.0, 0.0, -4.0])   # state order: roll, pitch, yaw [rad/s]
    probe = three_joint_file(tmp_path, breakaway=1.0)
    held_run = fly(probe, 0.3, dq0)
    assert np.ptp(held_run.q[:, 1]) <= STUCK_ATOL and np.all(held_run.dq[:, 1] == 0)
    hold = np.abs(held_run.extras["friction"][:, 1])
    breakaway = 0.5 * (hold.min() + hold.max())   # crossed inside the run
    model = three_joint_file(tmp_path, breakaway=breakaway)
    duration = 0.3
    result = fly(model, duration, dq0)
    first, second, t_break, hold_of = chain_reference(model, dq0, duration, breakaway, 0.005)
    before = result.t < t_break
    reference = first.sol(result.t[before]).T
    scale = np.max(np.abs(reference[:, :3]))
    assert np.max(np.abs(result.q[before] - reference[:, :3])) <= MOVING_RTOL * scale
    # The friction that holds the pitch joint: the constrained system's torque.
    holding = np.array([hold_of(y) for y in reference[::50]])
    np.testing.assert_allclose(result.extras["friction"][before][::50, 1], holding,
                               rtol=0, atol=MOVING_RTOL * breakaway)
    assert np.ptp(result.q[before, 1]) <= STUCK_ATOL
    moved = np.flatnonzero(result.dq[:, 1] != 0)[0]
    assert result.t[moved - 1] < t_break <= result.t[moved]
    assert result.states["friction_event_t"][moved, 1] == pytest.approx(t_break,
                                                                        abs=INSTANT_ATOL)
    end = min(duration, second.t[-1])
    after = (result.t > t_break) & (result.t < end)
    reference = second.sol(result.t[after]).T
    assert np.max(np.abs(result.q[after] - reference[:, :3])) <= MOVING_RTOL * scale


def lugre_reference(t_end, sigma0, sigma1, sigma2, fc, fs, vs, v0):
    """The tilt joint with LuGre friction by solve_ivp (Radau: the bristle is stiff)."""
    mgd = MASS * G * NOSE

    def rhs(_, y):
        th, v, z = y
        g = fc + (fs - fc) * np.exp(-(v / vs) ** 2)
        dz = v - sigma0 * abs(v) * z / g
        friction = sigma0 * z + sigma1 * dz + sigma2 * v
        return [v, (-mgd * np.cos(th) - friction) / I_TILT, dz]
    return solve_ivp(rhs, (0.0, t_end), [0.0, v0, 0.0], dense_output=True, method="Radau",
                     rtol=1e-11, atol=1e-13)


def test_lugre_moves_as_its_differential_equation(tmp_path):
    """A LuGre tilt joint thrown up: angle, rate and bristle as solve_ivp's."""
    sigma0, sigma1, sigma2, fc, fs, vs = 200.0, 0.5, 2e-3, 0.1, 0.15, 0.05
    extra = f"breakaway = {fs}\nstribeck_velocity = {vs}\nsigma0 = {sigma0}\nsigma1 = {sigma1}"
    model = tilt_file(tmp_path, friction="lugre", coulomb=fc, viscous=sigma2, extra=extra,
                      name="tilt-lugre")
    result = fly(model, 0.6, [1.0, 0.0], step=2e-5)
    reference = lugre_reference(0.6, sigma0, sigma1, sigma2, fc, fs, vs, 1.0).sol(result.t).T
    scale = np.max(np.abs(reference[:, 0]))
    assert np.max(np.abs(result.q[:, 0] - reference[:, 0])) <= MOVING_RTOL * scale
    # Near rest the bristle holds the load (presliding): sigma0 z ~ -m g d, the
    # friction torque ~ +m g d.
    assert sigma0 * reference[-1, 2] == pytest.approx(-MASS * G * NOSE, rel=0.05)
    assert result.extras["friction"][-1, 0] == pytest.approx(MASS * G * NOSE, rel=0.05)


def test_sign_stays_the_default_and_a_file_round_trips(tmp_path):
    model = tilt_file(tmp_path, extra="breakaway = 0.2\nstribeck_velocity = 0.01")
    desc = model.description
    assert desc.friction_models() == ("stick-slip", "stick-slip")
    again = parse_gimbal(gimbal_toml(desc).encode())
    assert again.joints == desc.joints
    assert gimbal_model("paper").description.friction_models() == ("sign",) * 3
    lugre = tilt_file(tmp_path, friction="lugre", name="tilt-lugre-file", extra=(
        "breakaway = 0.2\nstribeck_velocity = 0.01\nsigma0 = 1e3\nsigma1 = 2.0")).description
    assert parse_gimbal(gimbal_toml(lugre).encode()).joints == lugre.joints
    assert lugre.friction_parameters()["sigma1"].tolist() == [2.0, 0.0]   # state: tilt, pan


@pytest.mark.parametrize("line, message", [
    ('friction = "coulomb"', "unknown model 'coulomb'"),
    ("breakaway = 0.1", "takes no breakaway"),
    ('friction = "stick-slip"\nbreakaway = 0.001', "below the joint's coulomb"),
    ('friction = "lugre"', "sigma0"),
    ('friction = "lugre"\nsigma0 = 1e3\nbreakaway = 0.02', "Stribeck velocity"),
    ('friction = "stick-slip"\nsigma0 = 1e3', "takes no sigma0"),
])
def test_bad_friction_keys_name_the_key(line, message):
    text = ('name = "g"\n[[joint]]\nname = "a"\naxis = "z"\ninertia = [1e-3, 1e-3, 1e-3, 0, 0, 0]\n'
            '[[joint]]\nname = "b"\naxis = "y"\ninertia = [1e-3, 1e-3, 1e-3, 0, 0, 0]\n'
            f'coulomb = 0.01\n{line}\n')
    with pytest.raises(UserError, match=message):
        parse_gimbal(text.encode(), source="g.toml")
