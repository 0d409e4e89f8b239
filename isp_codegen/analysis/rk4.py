"""The largest step at which the integrator, or a sampled controller, keeps the loop stable.

Classical RK4 applied to dx/dt = lambda x multiplies x by
R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24 per step, z = h lambda; it is stable while
|R(z)| <= 1. On the negative real axis the region ends at |z| = 2.785; along
another direction from the origin the boundary is found numerically (the
first r > 0 with |R(r e^(i arg lambda))| = 1). The largest stable step of a
linear loop is the smallest r / |lambda| over its poles; the loop's fastest
pole usually sets it.

A controller sampled at period T with zero-order hold (the smc baseline is
flown at T = h) is limited by the sampled loop instead: x_(k+1) = (Phi + Gamma
K) x_k with Phi = e^(A_open T), Gamma = integral_0^T e^(A_open t) dt B_tau; its
limit is the largest T with every eigenvalue inside the unit circle, found by
bisection.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq

#: RK4's stability boundary on the negative real axis, |h lambda| (2.7853).
RK4_REAL_LIMIT = 2.785293563405282
#: Poles this small [rad/s] are the frozen states' zeros (the reference on a still
#: base, the adaptive gains): exactly 0 in practice; they do not limit the step.
ZERO_POLE = 1e-9
#: Scan step along a ray for the first crossing of |R| = 1 (the region's radius is
#: at most 2.83 in any direction, so 1e-3 brackets every crossing).
_SCAN = 1e-3
#: |cos(angle)| below this is the imaginary axis (cos(pi/2) is 6e-17, not 0).
_AXIS = 1e-12
#: Relative precision of the sampled-loop bisection.
_BISECT_RTOL = 1e-6
#: Spectral radius above this is unstable (1 + rounding of expm and eig).
UNIT_RADIUS = 1.0 + 1e-9


def rk4_amplification(z: complex | np.ndarray) -> complex | np.ndarray:
    """R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24, RK4's growth factor per step."""
    return 1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24


def boundary_radius(angle: float) -> float:
    """First r > 0 with |R(r e^(i angle))| = 1: where the ray leaves RK4's stability region.

    Parameters
    ----------
    angle : float
        Direction from the origin [rad]; pi is the negative real axis.

    Returns
    -------
    float
        The radius; 0 for directions into the right half plane, where |R| > 1 at once.
    """
    direction = complex(math.cos(angle), math.sin(angle))
    if direction.real > _AXIS:  # a growing mode: unstable whatever the step
        return 0.0

    def excess(r: float) -> float:
        return abs(rk4_amplification(r * direction)) - 1.0

    radii = np.arange(1, int(4.0 / _SCAN) + 1) * _SCAN
    # Near the origin on the imaginary axis |R| = 1 - r^6/144 rounds to 1 (or a bit
    # above): a crossing must clear the rounding.
    outside = np.flatnonzero(np.abs(rk4_amplification(radii * direction)) > 1.0 + 1e-12)
    if outside.size == 0:
        return 4.0  # not reached: the region lies inside |z| < 2.9
    r = float(radii[outside[0]])
    return brentq(excess, r - _SCAN, r, xtol=1e-14, rtol=1e-13)


def max_stable_rk4_step(poles: np.ndarray) -> tuple[float, complex | None]:
    """Largest RK4 step [s] at which every pole stays in the stability region.

    Parameters
    ----------
    poles : ndarray, complex, [rad/s]

    Returns
    -------
    step : float
        [s]; inf when every pole is zero, 0 when a pole lies in the right half plane.
    limiting : complex or None
        The pole that sets it.
    """
    best, limiting = math.inf, None
    for pole in np.asarray(poles, dtype=complex):
        magnitude = abs(pole)
        if magnitude <= ZERO_POLE:
            continue
        step = boundary_radius(math.atan2(pole.imag, pole.real)) / magnitude
        if step < best:
            best, limiting = step, complex(pole)
    return best, limiting


def zero_order_hold(a: np.ndarray, b: np.ndarray,
                    period: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) of dx/dt = a x + b u with u held over ``period`` [s]: Phi = e^(a T),
    Gamma = integral_0^T e^(a t) dt b, from one matrix exponential of the block [[a, b], [0, 0]]."""
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a * period, b * period
    e = expm(block)
    return e[:n, :n], e[:n, n:]


def sampled_spectral_radius(a_open: np.ndarray, b_tau: np.ndarray, k: np.ndarray,
                            period: float) -> float:
    """Spectral radius of the loop sampled with zero-order hold at ``period`` [s]."""
    phi, gamma = zero_order_hold(a_open, b_tau, period)
    return float(np.max(np.abs(np.linalg.eigvals(phi + gamma @ k))))


def max_stable_sample_period(a_open: np.ndarray, b_tau: np.ndarray, k: np.ndarray,
                             guess: float | None = None) -> float:
    """Largest zero-order-hold period [s] that keeps the sampled loop stable.

    The first instability going up from short periods (the continuous loop is
    taken as stable): from ``guess`` (default 1/|fastest closed-loop pole|, near
    where a real pole's sampled loop goes unstable at 2/|lambda|) the bracket is
    halved or doubled until it holds the change, then bisected. The frozen
    states' unit eigenvalues are to be removed by the caller. inf when the loop
    is stable at every period tried up to 1e3 s.
    """
    if guess is None:
        fastest = np.max(np.abs(np.linalg.eigvals(a_open + b_tau @ k)), initial=0.0)
        guess = 1.0 / fastest if fastest > 0 else 1.0
    stable = lambda period: sampled_spectral_radius(a_open, b_tau, k, period) <= UNIT_RADIUS
    low = high = guess
    if stable(guess):
        while stable(high):
            low, high = high, 2 * high
            if high > 1e3:
                return math.inf
    else:
        while not stable(low):
            high, low = low, low / 2
            if low < 1e-12:
                return 0.0
    while high - low > _BISECT_RTOL * high:
        mid = 0.5 * (low + high)
        if stable(mid):
            low = mid
        else:
            high = mid
    return low
