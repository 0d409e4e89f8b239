"""Margins of each joint's loop with what sits between the plant and the controller on a board.

``margins`` breaks the continuous loop at a joint's torque input. A board adds, per
``[hardware]`` (``config.HardwareSettings``), elements the continuous loop does not have;
here each is a transfer function placed where it acts, and the loop gain is evaluated
exactly on the imaginary axis (no Pade approximant: a delay is e^{-j w T} at every w).

The loop of the linear model (``linearize.LinearModel``) is split into the plant, torque u
in -> the controller's measured signals y = (q, dq) per joint out, P(s) (2m x m), and the
controller, y in -> its torque tau out, C(s) (m x 2m): the states q_ref and the law's own
(PID's integral) are the controller's, the rest (q, dq, the joints' plant elements,
friction states) the plant's. The controller reads the plant only through q and dq and
the plant the controller only through tau (checked). The board's loop is then::

    u = T(s) tau,   tau = C(s) S(s) y,   y = P(s) u

with T(s) = diag of the elements on the torque command (``"torque"``) and S(s) = diag of
those on each joint's angle channel (``"angle"``) and rate channel (``"rate"``); an element
on ``"both"`` multiplies a joint's angle and rate channels alike. Every joint has the same
elements; the loop broken at joint j's torque input (the other joints' loops closed, with
their elements) is, for M = T C S P,

    L_j = -(M_jj + M_jo (I - M_oo)^-1 M_oj)

(o: the other joints), the sign making 1 + L_j the return difference, as in ``margins``.
With no element it is ``LinearModel.loop_gain`` (a test holds the margins to
python-control's to 1e-9).

The sampled elements (zero-order hold, the encoder difference, the observer, the
controller's filters, the board's integration of the payload gyro) enter through their
exact response at z = e^{j w T}: the sampled loop's response without its aliases, which
holds below the Nyquist frequency pi / T; the crossings are searched up to it.

That continuous loop neglects aliasing, which matters as the crossover nears pi / T. The
sampled loop itself (:func:`sampled_loop`), sampled as ``stability.sampled_loop_radius``
samples it (the torque held over each period, the plant, the controller's states and
the continuous elements discretized exactly), gives the margins without that
approximation, broken at the held torque, M(z) = D(z) C_d(z) G(z) for z = e^{j w T} up to
pi / T: at the period where the sampled loop's eigenvalues reach |z| = 1 its gain or phase
margin is 0 (a test), where the continuous loop with the half-sample delay still reads
40 deg for a loop like kd / (J s), whose sampled loop dies at w_c T = 2 and not pi. As in
that limit, the controller's own states (PID's integral) integrate the continuous
measured signals (after their continuous lags) rather than the board's samples; the
elements on the samples act on the torque's direct dependence on q and dq, which is
where the rate estimate and the filters on de and s act (the integral reads e alone).

The elements (:func:`loop_elements`; T the sample period, 1 / ``sample_rate`` or the
plant's step at 0):

- ``zero-order hold`` (torque): (1 - e^{-sT}) / (sT): phase -w T / 2 (half a sample of
  delay), gain sinc(w T / 2);
- ``computation delay`` (torque, ``computation_delay``): e^{-sT};
  the two together: the delay T_d = (d + 1/2) T, d the samples of computation delay;
- ``motor lag`` (torque, ``motor_bandwidth`` f_m): 1 / (1 + s / (2 pi f_m));
- indirect stabilization: the joint rate from ``joint_rate = "encoder"``, (q_k - q_k-1) / T:
  (1 - e^{-sT}) / (sT) on the rate; ``"observer"``, the tracking observer forward-Euler
  over T (k1 = 2 w_o, k2 = w_o^2), its rate over the true one (-> w_o^2 / (s + w_o)^2 as
  T -> 0). The base gyro (``gyro_bandwidth`` and its ``anti_alias_bandwidth``) feeds the
  reference, outside the loop: on a still base it costs no phase (listed in ``outside``);
- direct stabilization: the payload gyro's ``payload_gyro_bandwidth`` and the
  ``anti_alias_bandwidth`` (each w_n^2 / (s^2 + 2 zeta w_n s + w_n^2), zeta = 1/sqrt(2))
  on the angle and the rate (the board integrates the rate it reads into the angle),
  and that integration, e_k = e_k-1 + T de_k: s T / (1 - e^{-sT}) on the angle (a lead
  of w T / 2);
- the controller's filter, backward Euler y_k = y_k-1 + a (x_k - y_k-1),
  a = w_c T / (1 + w_c T): a / (1 - (1 - a) e^{-sT}); PID's ``derivative_filter`` on the
  rate (de), the sliding laws' ``sliding_filter`` on both (s = de + c e);
- a notch on the controller's command (analog (s^2 + 2 d zeta w s + w^2) /
  (s^2 + 2 zeta w s + w^2)): :func:`notch`, added in :func:`loop_elements` when the
  board's settings have one.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .linearize import LinearModel

#: Where an element acts: the torque command, each joint's measured angle, its
#: measured rate, or both measured signals.
CHANNELS = ("torque", "angle", "rate", "both")
#: The damping of the gyros' and the anti-alias filter's second-order stages
#: (Butterworth, as the hardware loop flies them: ``board.hardware.FILTER_DAMPING``).
SENSOR_DAMPING = 1.0 / math.sqrt(2.0)
#: The frequency grid: points per decade, and its lowest frequency [rad/s]. Crossings
#: are bracketed on it and refined by Brent's method to ``BRENT_XTOL``.
GRID_PER_DECADE = 400
GRID_LOWEST_RAD_S = 1e-3
BRENT_XTOL = 1e-14
#: The sampled loop's band ends at the Nyquist frequency pi / T (z = -1); its grid
#: stops this share short of it.
NYQUIST_MARGIN = 1e-9
RESONANCE_POINTS = 161
RESONANCE_WIDTHS = 20.0
#: The split of the loop into plant and controller is exact: the couplings it drops
#: (the plant reading a controller state other than through tau, the controller a plant
#: state other than q and dq) are zero to this, relative to the largest entry.
SPLIT_RTOL = 1e-12


@dataclass(frozen=True)
class Element:
    """One transfer function of the board's loop.

    name : what it is ("computation delay", ...), the key of its phase cost
    channel : one of :data:`CHANNELS`
    response : the frequency response at w [rad/s], shape (N,) -> complex, shape (N,) (the
        same on every joint) or (N, m) (one per joint, state order)
    setting : the ``[hardware]`` key(s) it comes from
    realization : (A, B, C) of a continuous SISO element (the motor, a sensor's lag: it
        acts between the hold and the sampler, and the sampled loop discretizes it with
        the plant); None for one that acts on the samples (its ``response`` is at
        z = e^{j w T}, as the sampled loop takes it) or for the hold
    """

    name: str
    channel: str
    response: Callable[[np.ndarray], np.ndarray]
    setting: str
    realization: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def second_order(bandwidth_hz: float, damping: float = SENSOR_DAMPING):
    """w_n^2 / (s^2 + 2 zeta w_n s + w_n^2) at s = j w, w_n = 2 pi f."""
    wn = 2 * math.pi * bandwidth_hz
    return lambda w: wn * wn / ((1j * w) ** 2 + 2 * damping * wn * 1j * w + wn * wn)


def second_order_states(bandwidth_hz: float, damping: float = SENSOR_DAMPING):
    """(A, B, C) of :func:`second_order`: states (y, y')."""
    wn = 2 * math.pi * bandwidth_hz
    return (np.array([[0.0, 1.0], [-wn * wn, -2 * damping * wn]]), np.array([[0.0], [wn * wn]]),
            np.array([[1.0, 0.0]]))


def first_order_states(bandwidth_hz: float):
    """(A, B, C) of :func:`first_order`."""
    wc = 2 * math.pi * bandwidth_hz
    return np.array([[-wc]]), np.array([[wc]]), np.array([[1.0]])


def notch(frequency_hz: float, damping: float, depth: float):
    """(s^2 + 2 d zeta w s + w^2) / (s^2 + 2 zeta w s + w^2) at s = j w: gain d at w = 2 pi f
    (the analog prototype of the controller's notch, ``board.filters.analog_notch``)."""
    from ..board.filters import analog_notch

    num, den = analog_notch(frequency_hz, damping, depth)
    return lambda w: np.polyval(num, 1j * np.asarray(w)) / np.polyval(den, 1j * np.asarray(w))


def zero_order_hold(period: float):
    """(1 - e^{-sT}) / (sT) at s = j w: phase -w T / 2, gain sinc."""
    return lambda w: -np.expm1(-1j * w * period) / (1j * w * period)


def delay(seconds: float):
    """e^{-s T_d} at s = j w."""
    return lambda w: np.exp(-1j * w * seconds)


def first_order(bandwidth_hz: float):
    """1 / (1 + s / w_c) at s = j w, w_c = 2 pi f."""
    wc = 2 * math.pi * bandwidth_hz
    return lambda w: 1.0 / (1.0 + 1j * w / wc)


def backward_euler(bandwidth_hz: float, period: float):
    """The embedded controller's low-pass y_k = y_k-1 + a (x_k - y_k-1),
    a = w_c T / (1 + w_c T), at z = e^{j w T}."""
    wt = 2 * math.pi * bandwidth_hz * period
    a = wt / (1 + wt)
    return lambda w: a / (1 - (1 - a) * np.exp(-1j * w * period))


def encoder_rate(period: float):
    """(q_k - q_k-1) / T over the true rate: (1 - e^{-sT}) / (sT)."""
    return zero_order_hold(period)


def rectangle_integral(period: float):
    """e_k = e_k-1 + T de_k over the true integral: s T / (1 - e^{-sT})."""
    return lambda w: 1j * w * period / -np.expm1(-1j * w * period)


def observer_rate(bandwidth_hz: float, period: float):
    """The tracking observer's rate over the true rate, as the board steps it (forward
    Euler over T on the encoder angle q_k, its rate the state after the update):
    x1 += T (x2 + k1 (q - x1)), x2 += T k2 (q - x1), k1 = 2 w_o, k2 = w_o^2."""
    wo = 2 * math.pi * bandwidth_hz
    k1, k2, t = 2 * wo, wo * wo, period

    def response(w):
        zi = np.exp(-1j * w * t)           # z^-1; X1, X2 the states after the update
        # X1 (1 - zi + T k1 zi) - T zi X2 = T k1 Q;  T k2 zi X1 + (1 - zi) X2 = T k2 Q
        a11, a12, a21, a22 = 1 - zi + t * k1 * zi, -t * zi, t * k2 * zi, 1 - zi
        det = a11 * a22 - a12 * a21
        x2 = (a11 * t * k2 - a21 * t * k1) / det
        return x2 / (1j * w)
    return response


def loop_elements(hw, controller: str, period: float,
                  n_joints: int | None = None) -> tuple[list[Element], list[str]]:
    """The board's elements in the loop (:class:`Element`) for ``controller`` with
    ``[hardware]`` settings ``hw`` at the sample period ``period`` [s], and the settings
    that are on but act outside the loop (on a still base). ``n_joints``: the gimbal's, for
    the controller's notch (a setting per joint); None leaves the notch out.

    This is the one place the board's elements are listed: one more is one more entry.
    """
    from ..controllers import controller_info

    info = controller_info(controller)
    elements = [Element("zero-order hold", "torque", zero_order_hold(period), "sample_rate")]
    if hw.computation_delay:
        elements.append(Element("computation delay", "torque", delay(period),
                                "computation_delay"))
    if hw.motor_bandwidth > 0:
        elements.append(Element("motor lag", "torque", first_order(hw.motor_bandwidth),
                                "motor_bandwidth", first_order_states(hw.motor_bandwidth)))
    outside = []
    if hw.stabilization == "direct":
        if hw.payload_gyro_bandwidth > 0:
            elements.append(Element("payload gyro", "both", second_order(
                hw.payload_gyro_bandwidth), "payload_gyro_bandwidth",
                second_order_states(hw.payload_gyro_bandwidth)))
        if hw.anti_alias_bandwidth > 0:
            elements.append(Element("anti-alias filter", "both", second_order(
                hw.anti_alias_bandwidth), "anti_alias_bandwidth",
                second_order_states(hw.anti_alias_bandwidth)))
        elements.append(Element("pointing integration", "angle", rectangle_integral(period),
                                "stabilization"))
        if hw.gyro_bandwidth > 0:
            outside.append("gyro_bandwidth")
    else:
        if hw.joint_rate == "encoder":
            elements.append(Element("encoder rate", "rate", encoder_rate(period), "joint_rate"))
        elif hw.joint_rate == "observer":
            elements.append(Element("rate observer", "rate", observer_rate(
                hw.observer_bandwidth, period), "observer_bandwidth"))
        outside += [key for key in ("gyro_bandwidth", "anti_alias_bandwidth")
                    if getattr(hw, key) > 0]
        if hw.payload_gyro_bandwidth > 0:
            outside.append("payload_gyro_bandwidth")
    if not info.written:
        if controller == "pid" and hw.derivative_filter > 0:
            elements.append(Element("derivative filter", "rate", backward_euler(
                hw.derivative_filter, period), "derivative_filter"))
        if info.sliding and hw.sliding_filter > 0:
            elements.append(Element("sliding filter", "both", backward_euler(
                hw.sliding_filter, period), "sliding_filter"))
    if n_joints is not None:
        notch = controller_notch(hw, n_joints, period)
        if notch is not None:
            elements.append(notch)
    return elements, outside


def controller_notch(hw, n_joints: int, period: float) -> Element | None:
    """The embedded controller's notch on its torque command (``[hardware]
    controller_notch_*``, board/filters.py): its biquad at z = e^{j w T} per joint (1 on a
    joint without one), acting on the samples; None when no joint has one."""
    from ..board.embedded import notch_settings
    from ..board.filters import frequency_response, notch_coefficients

    frequency, width, depth = notch_settings(hw, n_joints, period)
    if not np.any(frequency > 0):
        return None
    biquads = [notch_coefficients(f, z, d, 1.0 / period) if f > 0 else None
               for f, z, d in zip(frequency, width, depth)]

    def response(w):
        hz = np.asarray(w, dtype=float) / (2 * math.pi)
        return np.column_stack([np.ones(hz.shape, complex) if biquad is None else
                                frequency_response(*biquad, hz, 1.0 / period)
                                for biquad in biquads])

    return Element("controller notch", "torque", response, "controller_notch_frequency")


@dataclass(frozen=True)
class LoopSplit:
    """The linear model as plant P(s) and controller C(s) (module docstring), on its moving
    states. ``a_plant`` (np, np), ``b_plant`` (np, m), ``out_plant`` (2m, np) the q and dq
    rows; ``a_ctrl`` (nc, nc), ``b_ctrl`` (nc, 2m), ``k_ctrl`` (m, nc), ``d_ctrl`` (m, 2m)."""

    a_plant: np.ndarray
    b_plant: np.ndarray
    out_plant: np.ndarray
    a_ctrl: np.ndarray
    b_ctrl: np.ndarray
    k_ctrl: np.ndarray
    d_ctrl: np.ndarray

    @property
    def poles(self) -> np.ndarray:
        return np.concatenate([np.linalg.eigvals(self.a_plant), np.linalg.eigvals(self.a_ctrl)])


def split_loop(linear: LinearModel, controller_states: tuple[str, ...]) -> LoopSplit:
    """``linear`` as plant and controller; ``controller_states``: the names (before "[")
    of the controller's states beside ``q_ref``."""
    m = len(linear.joints)
    keep = linear.moving()
    names = [linear.state_names[k] for k in keep]
    base = [n.split("[")[0] for n in names]
    ctrl = np.array([b == "q_ref" or b in controller_states for b in base])
    plant = ~ctrl
    a, b, k = linear.A[np.ix_(keep, keep)], linear.B_tau[keep], linear.K[:, keep]
    y = [names.index(f"{kind}[{j}]") for kind in ("q", "dq") for j in linear.joints]
    y_plant = [int(np.flatnonzero(np.flatnonzero(plant) == i)[0]) for i in y]
    a_open = a - b @ k
    scale = max(1.0, float(np.abs(a).max()))
    others = np.ones(int(plant.sum()), bool)
    others[y_plant] = False
    if (np.abs(a_open[np.ix_(plant, ctrl)]).max(initial=0.0) > SPLIT_RTOL * scale
            or np.abs(b[ctrl]).max(initial=0.0) > 0
            or np.abs(a[np.ix_(ctrl, plant)][:, others]).max(initial=0.0) > SPLIT_RTOL * scale
            or np.abs(k[:, plant][:, others]).max(initial=0.0) > SPLIT_RTOL * scale):
        raise ValueError("the loop does not split into a plant read through q and dq and a "
                         "controller read through its torque")
    out = np.zeros((2 * m, int(plant.sum())))
    out[np.arange(2 * m), y_plant] = 1.0
    return LoopSplit(a_plant=a_open[np.ix_(plant, plant)], b_plant=b[plant], out_plant=out,
                     a_ctrl=a[np.ix_(ctrl, ctrl)], b_ctrl=a[np.ix_(ctrl, plant)][:, y_plant],
                     k_ctrl=k[:, ctrl], d_ctrl=k[:, plant][:, y_plant])


def _resolvent(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(j w I - A)^-1 B for each w: shape (len(w), n, cols)."""
    n = a.shape[0]
    if n == 0:
        return np.zeros((len(w), 0, b.shape[1]), complex)
    lhs = 1j * w[:, None, None] * np.eye(n) - a[None]
    return np.linalg.solve(lhs, np.broadcast_to(b.astype(complex), (len(w), *b.shape)))


def _channels(elements: list[Element], w: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The elements' product on each joint's torque, (N, m), and on its measured angle and
    rate, (N, 2m) (angles, then rates). An element's response is (N,), the same on every
    joint, or (N, m), one per joint (state order)."""
    torque, angle, rate = (np.ones((len(w), m), complex) for _ in range(3))
    for e in elements:
        r = np.asarray(e.response(w), complex)
        r = np.broadcast_to(r[:, None] if r.ndim == 1 else r, (len(w), m))
        if e.channel == "torque":
            torque = torque * r
        if e.channel in ("angle", "both"):
            angle = angle * r
        if e.channel in ("rate", "both"):
            rate = rate * r
    return torque, np.concatenate([angle, rate], axis=1)


def loop_matrix(split: LoopSplit, elements: list[Element], w: np.ndarray) -> np.ndarray:
    """M(j w) = T C S P (module docstring), shape (len(w), m, m)."""
    w = np.atleast_1d(np.asarray(w, dtype=float))
    m = split.b_plant.shape[1]
    plant = split.out_plant[None] @ _resolvent(split.a_plant, split.b_plant, w)   # (N, 2m, m)
    ctrl = split.d_ctrl[None] + split.k_ctrl[None] @ _resolvent(split.a_ctrl, split.b_ctrl, w)
    torque, sensors = _channels(elements, w, m)
    return torque[:, :, None] * (ctrl * sensors[:, None, :]) @ plant


def loop_response(split: LoopSplit, elements: list[Element], joint: int,
                  w: np.ndarray) -> np.ndarray:
    """L_j(j w), the loop broken at ``joint``'s torque input, the others closed."""
    return broken(loop_matrix(split, elements, w), joint)


def _series(first, second):
    """State space (A, B, C, D) of ``second`` after ``first``."""
    a1, b1, c1, d1 = first
    a2, b2, c2, d2 = second
    n1, n2 = a1.shape[0], a2.shape[0]
    a = np.block([[a1, np.zeros((n1, n2))], [b2 @ c1, a2]])
    return a, np.vstack([b1, b2 @ d1]), np.hstack([d2 @ c1, c2]), d2 @ d1


def _chain(elements: list[Element], copies: int):
    """The continuous elements in cascade, one copy per channel (block diagonal), as
    (A, B, C, D) with ``copies`` inputs and outputs; the identity when there are none."""
    from scipy.linalg import block_diag

    out = (np.zeros((0, 0)), np.zeros((0, copies)), np.zeros((copies, 0)), np.eye(copies))
    for e in elements:
        a, b, c = e.realization
        out = _series(out, (block_diag(*[a] * copies), block_diag(*[b] * copies),
                            block_diag(*[c] * copies), np.zeros((copies, copies))))
    return out


@dataclass(frozen=True)
class SampledLoop:
    """The loop sampled at ``period`` (as ``stability.sampled_loop_radius`` samples it: the
    torque held over each period, every other state continuous) with the board's
    continuous elements discretized with it: X_k+1 = Phi X_k + Gamma u_k, the measured
    signals after their continuous lags ``y_k = c_y X_k`` (2m) and the controller's states
    ``c_x X_k``; its torque tau_k = d_ctrl S_d y_k + k_ctrl c_x X_k."""

    period: float
    phi: np.ndarray
    gamma: np.ndarray
    c_y: np.ndarray
    c_x: np.ndarray
    d_ctrl: np.ndarray
    k_ctrl: np.ndarray


def sampled_loop(split: LoopSplit, elements: list[Element], period: float) -> SampledLoop:
    """The sampled loop of ``split`` with ``elements``' continuous ones (torque side: after
    the hold; measured side: before the sampler) discretized with the plant."""
    from .rk4 import zero_order_hold as hold

    m = split.b_plant.shape[1]
    continuous = [e for e in elements if e.realization is not None]
    torque = _chain([e for e in continuous if e.channel == "torque"], m)
    angle = _chain([e for e in continuous if e.channel in ("angle", "both")], m)
    rate = _chain([e for e in continuous if e.channel in ("rate", "both")], m)
    from scipy.linalg import block_diag

    sensors = tuple(block_diag(x, y) for x, y in zip(angle, rate))
    plant = (split.a_plant, split.b_plant, split.out_plant, np.zeros((2 * m, m)))
    a_g, b_g, c_g, d_g = _series(_series(torque, plant), sensors)
    ng, nc = a_g.shape[0], split.a_ctrl.shape[0]
    a = np.block([[a_g, np.zeros((ng, nc))], [split.b_ctrl @ c_g, split.a_ctrl]])
    b = np.vstack([b_g, split.b_ctrl @ d_g])
    phi, gamma = hold(a, b, period)
    return SampledLoop(period=period, phi=phi, gamma=gamma,
                       c_y=np.hstack([c_g, np.zeros((2 * m, nc))]),
                       c_x=np.hstack([np.zeros((nc, ng)), np.eye(nc)]),
                       d_ctrl=split.d_ctrl, k_ctrl=split.k_ctrl)


def sampled_matrix(loop: SampledLoop, elements: list[Element], w: np.ndarray) -> np.ndarray:
    """M(e^{j w T}): held torque in -> the torque the controller computes (after the
    elements that act on the samples: the delay, the rate estimate, the filters),
    shape (len(w), m, m). The hold is the discretization's."""
    w = np.atleast_1d(np.asarray(w, dtype=float))
    m = loop.d_ctrl.shape[0]
    n = loop.phi.shape[0]
    z = np.exp(1j * w * loop.period)
    states = np.linalg.solve(z[:, None, None] * np.eye(n) - loop.phi[None],
                             np.broadcast_to(loop.gamma.astype(complex), (len(w), *loop.gamma.shape)))
    sampled = [e for e in elements if e.realization is None and e.name != "zero-order hold"]
    torque, channels = _channels(sampled, w, m)
    y = loop.c_y[None] @ states                                     # (N, 2m, m)
    tau = (loop.d_ctrl[None] * channels[:, None, :]) @ y + loop.k_ctrl[None] @ (loop.c_x[None]
                                                                                @ states)
    return torque[:, :, None] * tau


def broken(big: np.ndarray, joint: int) -> np.ndarray:
    """-(M_jj + M_jo (I - M_oo)^-1 M_oj): the loop broken at ``joint``, the others closed."""
    m = big.shape[1]
    o = [k for k in range(m) if k != joint]
    out = big[:, joint, joint]
    if o:
        m_oo = np.eye(m - 1) - big[:, o][:, :, o]
        out = out + (big[:, [joint]][:, :, o]
                     @ np.linalg.solve(m_oo, big[:, o][:, :, [joint]]))[:, 0, 0]
    return -out


def frequency_grid(split: LoopSplit, highest: float) -> np.ndarray:
    """Log-spaced w [rad/s] from ``GRID_LOWEST_RAD_S`` to ``highest``, and about each
    lightly damped pole p (|Re p| < |Im p|) ``RESONANCE_POINTS`` more across
    |Im p| +- ``RESONANCE_WIDTHS`` |Re p| (its peak's half-power width is 2 |Re p|), so a
    narrow peak's two crossings are not stepped over."""
    decades = math.log10(highest / GRID_LOWEST_RAD_S)
    parts = [np.logspace(math.log10(GRID_LOWEST_RAD_S), math.log10(highest),
                         max(2, int(math.ceil(decades * GRID_PER_DECADE)) + 1))]
    for p in split.poles:
        wn, width = abs(p.imag), max(abs(p.real), 1e-9 * abs(p.imag))
        if GRID_LOWEST_RAD_S < wn < highest and width < wn:
            parts.append(wn + width * np.linspace(-RESONANCE_WIDTHS, RESONANCE_WIDTHS,
                                                  RESONANCE_POINTS))
    w = np.unique(np.concatenate(parts))
    return w[(w >= GRID_LOWEST_RAD_S) & (w <= highest)]


def grid_margins(response: Callable[[np.ndarray], np.ndarray],
                 w: np.ndarray, nyquist: float | None = None) -> dict[str, Any]:
    """Margins of the loop gain ``response`` (w [rad/s] -> L(j w)) found on the grid ``w``
    and refined by Brent's method, chosen as python-control chooses them: the gain margin
    closest to 1 (smallest |log GM|) over the phase crossovers (L real and negative), the
    phase margin smallest in magnitude over the gain crossovers (|L| = 1).

    Returns ``margins``'s keys (``gain_db``, ``phase_deg``, ``crossover_hz``,
    ``phase_crossover_hz``; None where none exists on the grid) and ``delay_margin_s``,
    the phase margin over the crossover's angular frequency [s] (negative: unstable).
    """
    from scipy.optimize import brentq

    scalar = lambda x: complex(response(np.array([x]))[0])
    values = response(w)
    mag = np.abs(values) - 1.0
    crossings = [brentq(lambda x: abs(scalar(x)) - 1.0, w[i], w[i + 1], xtol=BRENT_XTOL,
                        rtol=4 * np.finfo(float).eps)
                 for i in np.flatnonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))]
    arg = np.angle(-values)
    phase = []
    for i in np.flatnonzero(np.sign(arg[:-1]) != np.sign(arg[1:])):
        if values[i].real > 0 and values[i + 1].real > 0:
            continue        # the jump of angle(-L) across L > 0
        x = brentq(lambda x: np.angle(-scalar(x)), w[i], w[i + 1], xtol=BRENT_XTOL,
                   rtol=4 * np.finfo(float).eps)
        if scalar(x).real < 0:
            phase.append(x)
    if nyquist is not None and scalar(nyquist).real < 0:
        phase.append(nyquist)
    out: dict[str, Any] = {"gain_db": None, "phase_deg": None, "crossover_hz": None,
                           "phase_crossover_hz": None, "delay_margin_s": None}
    if phase:
        gains = np.array([1.0 / abs(scalar(x)) for x in phase])
        k = int(np.argmin(np.abs(np.log(gains))))
        out["gain_db"] = float(20 * math.log10(gains[k]))
        out["phase_crossover_hz"] = float(phase[k] / (2 * math.pi))
    if crossings:
        pms = np.array([np.remainder(np.angle(scalar(x), deg=True), 360.0) - 180.0
                        for x in crossings])
        k = int(np.argmin(np.abs(pms)))
        out["phase_deg"] = float(pms[k])
        out["crossover_hz"] = float(crossings[k] / (2 * math.pi))
        out["delay_margin_s"] = float(math.radians(pms[k]) / crossings[k])
    return out


def sample_period(config, step: float) -> float:
    """The board's sample period [s]: 1 / ``[hardware] sample_rate`` (a whole number of the
    plant's steps ``step``, as the hardware loop requires), or ``step`` at 0."""
    from ..loop.run_spec import sample_steps

    every = sample_steps("hardware.sample_rate", config.hardware.sample_rate, step,
                         zero="every step")
    return every * step


def hardware_margins(linear: LinearModel, controller_states: tuple[str, ...], hw, controller: str,
                     period: float, without: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """``isp analyze``'s margins with the board (``loop_elements``), beside ``without``
    (``margins.all_margins``).

    Returns
    -------
    dict
        ``sample_rate_hz``, ``delay_s`` (T_d = (d + 1/2) T: the computation delay and the
        hold's half sample) [s], ``elements`` (name, channel, setting), ``outside`` (the
        settings on that act outside the loop), ``nyquist_hz`` (the crossings are
        searched below it), and ``joints.JOINT`` with ``without`` (the continuous loop's
        margins and its ``delay_margin_s``), ``with`` (the board's, the continuous loop
        with its elements), ``sampled`` (the same margins of the sampled loop itself,
        :func:`sampled_loop`: exact where ``with`` neglects aliasing), and
        ``phase_cost_deg.ELEMENT``: the phase the element takes from L at the board's
        crossover, arg L(j w_c) - arg L_without-it(j w_c) [deg] (at the continuous
        loop's crossover when the board's loop has none), and ``phase_cost_deg.total``.
    """
    elements, outside = loop_elements(hw, controller, period, len(linear.joints))
    split = split_loop(linear, controller_states)
    nyquist = math.pi / period
    grid = frequency_grid(split, nyquist)
    sampled = sampled_loop(split, elements, period)
    # z = -1 itself is the end of the sampled loop's band; stop a hair short of it
    sampled_grid = grid[grid < nyquist * (1 - NYQUIST_MARGIN)]
    out: dict[str, Any] = {
        "sample_rate_hz": 1.0 / period,
        "delay_s": period * ((1.0 if hw.computation_delay else 0.0) + 0.5),
        "nyquist_hz": nyquist / (2 * math.pi),
        "elements": [{"name": e.name, "channel": e.channel, "setting": e.setting}
                     for e in elements],
        "outside": outside, "joints": {}}
    for j, joint in enumerate(linear.joints):
        plain = dict(without[joint])
        if plain["phase_deg"] is not None and plain["crossover_hz"]:
            plain["delay_margin_s"] = math.radians(plain["phase_deg"]) / (
                2 * math.pi * plain["crossover_hz"])
        else:
            plain["delay_margin_s"] = None
        board = grid_margins(lambda w, j=j: loop_response(split, elements, j, w), grid)
        exact = grid_margins(lambda w, j=j: broken(sampled_matrix(sampled, elements, w), j),
                             sampled_grid, nyquist)
        at_hz = board["crossover_hz"] if board["crossover_hz"] is not None \
            else plain["crossover_hz"]
        cost: dict[str, float | None] = {}
        if at_hz is not None:
            wc = np.array([2 * math.pi * at_hz])
            full = loop_response(split, elements, j, wc)[0]
            for e in elements:
                rest = [x for x in elements if x is not e]
                cost[e.name] = float(np.degrees(np.angle(
                    full / loop_response(split, rest, j, wc)[0])))
            cost["total"] = float(np.degrees(np.angle(full / loop_response(split, [], j, wc)[0])))
        out["joints"][joint] = {"without": plain, "with": board, "sampled": exact,
                                "phase_cost_deg": cost}
    return out
