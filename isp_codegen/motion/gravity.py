"""The specific force at O: what an accelerometer at the gimbal's centre reads, in B.

f = a_O - g, in B [m/s^2]. The inertial frame is the one the base's ZYX Euler
angles are measured from: x along the mean heading, z down, so g = [0, 0, +g]
there and a base at rest and level reads f = [0, 0, -g].

- :func:`specific_force_from_attitude`: from the base's attitude (its ZYX Euler
  angles), the inertial acceleration of the base's centre of motion, and the
  lever arm r of O from that centre (in B):
  f = R^T (a_c - g) + dw x r + w x (w x r), R = Rz(psi) Ry(theta) Rx(phi).
- :class:`GravityFromRates`: for a motion known only by its body rates, the
  gravity direction in B integrated from them, the base level at t = 0:
  d(g_B)/dt = -w x g_B, g_B(0) = [0, 0, g], and f = -g_B (no linear
  acceleration is known).
"""
from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

#: Step of :class:`GravityFromRates`' RK4 [s]: with base rates under a few rad/s the
#: local error (w h)^5 / 120 is below 1e-15 of g; the cubic Hermite interpolation
#: between the knots, with exact derivatives, errs by (w h)^4 / 384, ~1e-14 of g.
GRAVITY_STEP = 1e-3


def base_rotation(angles: np.ndarray) -> np.ndarray:
    """inertial_R_base for ZYX Euler angles [phi, theta, psi] (n, 3) [rad]: (n, 3, 3)."""
    phi, theta, psi = np.asarray(angles, float).T
    cf, sf, ct, st, cp, sp = (np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta),
                              np.cos(psi), np.sin(psi))
    return np.stack([
        np.stack([cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf], axis=-1),
        np.stack([sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf], axis=-1),
        np.stack([-st, ct * sf, ct * cf], axis=-1),
    ], axis=1)


def specific_force_from_attitude(angles: np.ndarray, gravity: float,
                                 acceleration: np.ndarray | None = None,
                                 w: np.ndarray | None = None, dw: np.ndarray | None = None,
                                 lever_arm: np.ndarray | None = None) -> np.ndarray:
    """f at O in B [m/s^2], shape (n, 3).

    Parameters
    ----------
    angles : ndarray, shape (n, 3)
        The base's ZYX Euler angles [roll, pitch, yaw] [rad].
    gravity : float
        [m/s^2].
    acceleration : ndarray, shape (n, 3), optional
        Inertial acceleration of the base's centre of motion [m/s^2], in the
        inertial frame (x along the mean heading, z down); zero when not given.
    w, dw : ndarray, shape (n, 3), optional
        Body rates of B in B [rad/s] and their derivatives [rad/s^2]; needed with
        a lever arm.
    lever_arm : ndarray, shape (3,), optional
        O from the centre of motion, in B [m]; zero when not given.
    """
    rotation = base_rotation(angles)
    inertial = np.zeros((rotation.shape[0], 3)) if acceleration is None \
        else np.array(acceleration, float)
    inertial[:, 2] -= gravity
    f = np.einsum("nji,nj->ni", rotation, inertial)  # R^T (a_c - g)
    if lever_arm is not None and np.any(np.asarray(lever_arm) != 0):
        r = np.asarray(lever_arm, float)
        f += np.cross(dw, r) + np.cross(w, np.cross(w, r))
    return f


class GravityFromRates:
    """-g_B(t), g_B integrated from the body rates with the base level at t = 0.

    The knots are t_k = k h; the integration runs forward on demand, as far as
    the latest time asked for, and is kept (arrays that grow by doubling, so that a
    long run asked chunk by chunk costs its length, not its square). The RK4 runs in
    C (``c/gravity_rk4.c``, compiled once and cached) where a C compiler is found,
    else in its Python twin, which gives the same bits.

    Parameters
    ----------
    rates : callable
        ``rates(t) -> (w, dw)``, body rates of B in B [rad/s], arrays (n, 3).
    gravity : float
        |g| [m/s^2].
    step : float
        RK4 step h [s] (:data:`GRAVITY_STEP`).
    """

    #: Knots integrated per call of the rates (bounds the arrays it asks for).
    CHUNK = 50000

    def __init__(self, rates: Callable, gravity: float, step: float = GRAVITY_STEP):
        self.rates, self.h = rates, float(step)
        self._n = 1                      # knots integrated so far
        self._g = np.zeros((1024, 3))    # g_B at the knots [m/s^2]
        self._g[0, 2] = float(gravity)
        self._dg = np.zeros((1024, 3))   # its derivative -w x g_B there, once w is known

    def _extend(self, knots: int) -> None:
        """Integrate until there are at least ``knots`` knots."""
        h = self.h
        while self._n < knots:
            first = self._n - 1
            count = min(self.CHUNK, knots - self._n)
            half = (first + 0.5 * np.arange(2 * count + 1)) * h
            w = np.ascontiguousarray(np.asarray(self.rates(half)[0], float).reshape(-1, 3))
            if self._g.shape[0] < first + count + 1:
                size = max(2 * self._g.shape[0], first + count + 1)
                self._g, self._dg = (np.resize(a, (size, 3)) for a in (self._g, self._dg))
            g = self._g[first:first + count + 1]   # a view: the knots' rows
            _rk4(w, count, h, g)
            # The ODE's derivative at each knot, with the rate at that knot (the last
            # knot's is computed again with the next stretch, to the same value).
            self._dg[first:first + count + 1] = -np.cross(w[0::2], g)
            self._n = first + count + 1

    def gravity_in_base(self, t: np.ndarray) -> np.ndarray:
        """g_B at times t >= 0 [s], shape (n, 3) [m/s^2]."""
        t = np.asarray(t, float).reshape(-1)
        if t.size == 0:
            return np.zeros((0, 3))
        self._extend(int(math.floor(float(np.max(t)) / self.h)) + 2)
        g, dg = self._g[:self._n], self._dg[:self._n]
        k = np.clip(np.floor(t / self.h).astype(int), 0, self._n - 2)
        s = ((t - k * self.h) / self.h)[:, None]
        # Cubic Hermite between knots k and k + 1, with the ODE's derivatives.
        h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
        h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
        return h00 * g[k] + h10 * self.h * dg[k] + h01 * g[k + 1] + h11 * self.h * dg[k + 1]

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """f = -g_B at times t >= 0 [s], shape (n, 3) [m/s^2]."""
        return -self.gravity_in_base(t)

    def with_derivatives(self, t: np.ndarray, w: np.ndarray, dw: np.ndarray) -> np.ndarray:
        """[f, df, ddf] at times t >= 0 [s], shape (n, 9) [m/s^2, m/s^3, m/s^4], f = -g_B,
        given the body rates w [rad/s] and dw [rad/s^2] there, each (n, 3): the ODE's
        f' = -w x f and f'' = -dw x f - w x f'."""
        f = self(t)
        df = -np.cross(w, f)
        return np.hstack([f, df, -np.cross(dw, f) - np.cross(w, df)])


#: The C of the RK4 (built once per process, or None without a compiler).
RK4_SOURCE = Path(__file__).resolve().parent / "c" / "gravity_rk4.c"
_RK4_C: list = []


def _rk4_in_c():
    """The C RK4 (``isp_gravity_rk4``), compiled or taken from the cache; None when no C
    compiler is found or it fails (the Python twin then runs)."""
    if not _RK4_C:
        from ..c_library import CompileError, build_library

        try:
            function = build_library(RK4_SOURCE.read_text(), "isp_gravity_rk4").handle.isp_gravity_rk4
        except CompileError:
            function = None
        else:
            array = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
            function.restype = None
            function.argtypes = [array, ctypes.c_longlong, ctypes.c_double, array]
        _RK4_C.append(function)
    return _RK4_C[0]


def _rk4(w: np.ndarray, count: int, h: float, g: np.ndarray, use_c: bool = True) -> None:
    """``count`` RK4 steps of h [s] of d(g_B)/dt = -w x g_B from row 0 of ``g`` into rows
    1 to count, w [rad/s] at every half step (2 count + 1, 3); in C, else in Python."""
    function = _rk4_in_c() if use_c else None
    if function is not None and g.flags.c_contiguous:
        function(w, count, h, g)
        return
    rows = w.tolist()
    x, y, z = g[0].tolist()
    out = []
    for k in range(count):
        (ax, ay, az), (mx, my, mz), (bx, by, bz) = rows[2 * k], rows[2 * k + 1], rows[2 * k + 2]
        # -w x g, written out: this loop runs once per knot.
        k1 = (az * y - ay * z, ax * z - az * x, ay * x - ax * y)
        x2, y2, z2 = x + h / 2 * k1[0], y + h / 2 * k1[1], z + h / 2 * k1[2]
        k2 = (mz * y2 - my * z2, mx * z2 - mz * x2, my * x2 - mx * y2)
        x3, y3, z3 = x + h / 2 * k2[0], y + h / 2 * k2[1], z + h / 2 * k2[2]
        k3 = (mz * y3 - my * z3, mx * z3 - mz * x3, my * x3 - mx * y3)
        x4, y4, z4 = x + h * k3[0], y + h * k3[1], z + h * k3[2]
        k4 = (bz * y4 - by * z4, bx * z4 - bz * x4, by * x4 - bx * y4)
        x += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        y += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        z += h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        out.append((x, y, z))
    if out:
        g[1:count + 1] = out
