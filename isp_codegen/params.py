"""Gimbal parameters: the paper's values (Table 2) as named defaults.

Vectors follow the contract: ``inertia`` (9) = [I_Rx, I_Ry, I_Rz, I_Px, I_Py, I_Pz,
I_Yx, I_Yy, I_Yz] [kg m^2]; ``viscous`` (3) = [D_R, D_P, D_Y] [N m s];
``coulomb`` (3) = [F_R, F_P, F_Y] [N m].

The paper prints friction for the roll joint only (D_PR = 0.01 N m s,
F_PR = 0.01 N m); the same values are assumed for pitch and yaw.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from .controllers import CONTROLLERS, SMC_DEFAULTS, TABLE3_PID, TABLE3_SLIDING
from .plausibility import moment_problem
from .settings import NON_NEGATIVE, Limit, setting

__all__ = ["CONTROLLERS", "PLANTS", "AXES", "Gimbal", "PidGains", "AfsmcParams", "SmcParams"]
#: The plant models a run can fly: the derived coupled dynamics, or the paper's Eq. 12.
PLANTS = ("full", "simplified")

INERTIA_NAMES = ("I_Rx", "I_Ry", "I_Rz", "I_Px", "I_Py", "I_Pz", "I_Yx", "I_Yy", "I_Yz")
AXES = ("roll", "pitch", "yaw")
#: Relative slack of the triangle inequality of inertia: a flat plate meets it with
#: equality, and rounding of typed-in values must not reject it.
TRIANGLE_RTOL = 1e-9

#: Table 2 [kg m^2].
PAPER_INERTIA = (4e-4, 2.53e-4, 2.53e-4, 4.98e-3, 2.02e-3, 3.46e-3, 6.55e-3, 1.46e-3, 5.46e-3)
#: Table 2, roll joint, assumed for all three [N m s] and [N m].
PAPER_VISCOUS = (0.01, 0.01, 0.01)
PAPER_COULOMB = (0.01, 0.01, 0.01)


def _array(values) -> np.ndarray:
    return np.array(values, dtype=float)


@dataclass(frozen=True)
class Gimbal:
    """Inertia and joint friction of the three gimbals."""

    NOTE: ClassVar[str] = (
        "Gimbal inertias and joint friction (paper Table 2). Friction on axis i:\n"
        "-viscous_i*dq_i - coulomb_i*sign(dq_i). The paper prints the roll joint's\n"
        "friction only; the same values are assumed for pitch and yaw.")

    # Checked in __post_init__ (positive, rigid-body moments, non-negative friction).
    inertia: np.ndarray = setting(
        default_factory=lambda: _array(PAPER_INERTIA), unit="kg m^2",
        doc="I_Rx, I_Ry, I_Rz, I_Px, I_Py, I_Pz, I_Yx, I_Yy, I_Yz",
        limit=Limit(low=0.0, low_open=True, note="each body's I_xx <= I_yy + I_zz"))
    viscous: np.ndarray = setting(default_factory=lambda: _array(PAPER_VISCOUS), unit="N m s",
                                  doc="D_R, D_P, D_Y", limit=NON_NEGATIVE)
    coulomb: np.ndarray = setting(default_factory=lambda: _array(PAPER_COULOMB), unit="N m",
                                  doc="F_R, F_P, F_Y", limit=NON_NEGATIVE)

    def __post_init__(self):
        for name, size in (("inertia", 9), ("viscous", 3), ("coulomb", 3)):
            value = _array(getattr(self, name))
            if value.shape != (size,):
                raise ValueError(f"gimbal.{name} needs {size} values, got {value.size}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"gimbal.{name} has a non-finite value")
            object.__setattr__(self, name, value)
        if np.any(self.inertia <= 0):
            bad = [INERTIA_NAMES[k] for k in np.flatnonzero(self.inertia <= 0)]
            raise ValueError(f"gimbal.inertia: {', '.join(bad)} must be positive")
        for name in ("viscous", "coulomb"):
            if np.any(getattr(self, name) < 0):
                raise ValueError(f"gimbal.{name} must not be negative")
        for k, moment in enumerate(self.inertia):
            problem = moment_problem(float(moment))
            if problem is not None:
                raise ValueError(f"gimbal.inertia: {INERTIA_NAMES[k]}: {problem}")
        for body in range(3):  # a rigid body's principal moments obey the triangle inequality
            moments = self.inertia[3 * body:3 * body + 3]
            for k in range(3):
                others = moments.sum() - moments[k]
                if moments[k] > others * (1 + TRIANGLE_RTOL):
                    raise ValueError(
                        f"gimbal.inertia: {INERTIA_NAMES[3 * body + k]} = {moments[k]:g} is larger "
                        f"than the sum of the body's other two ({others:g}); no rigid body has "
                        f"such moments (I_xx <= I_yy + I_zz)")

    def inertia_of(self, name: str) -> float:
        """One principal inertia by name, e.g. ``inertia_of("I_Rx")`` [kg m^2]."""
        return float(self.inertia[INERTIA_NAMES.index(name)])

    def with_inertia(self, **values: float) -> Gimbal:
        """A copy with some inertias changed by name."""
        inertia = self.inertia.copy()
        for name, value in values.items():
            inertia[INERTIA_NAMES.index(name)] = value
        return replace(self, inertia=inertia)

    def frictionless(self) -> Gimbal:
        return replace(self, viscous=np.zeros(3), coulomb=np.zeros(3))


# --- Controllers (paper Table 3, ``controllers.TABLE3_*``); every vector is per axis
# [roll, pitch, yaw]. -------------------------------------------------------------------

def _table3(table: dict, name: str, *, unit: str = "", doc: str = "",
            limit: Limit | None = None):
    """A field whose default is a Table 3 entry (a fresh array), with its facts."""
    return setting(default_factory=lambda: np.array(table[name], dtype=float), unit=unit,
                   doc=doc, limit=limit)


@dataclass(frozen=True)
class PidGains:
    """tau = -(kp e + ki integral(e) dt + kd de), e = q - q_ref (Table 3)."""

    NOTE: ClassVar[str] = ("PID: tau = -(kp e + ki integral(e) dt + kd de), e = q - q_ref "
                           "(paper Table 3).\nVectors are per axis [roll, pitch, yaw].")

    kp: np.ndarray = _table3(TABLE3_PID, "kp", unit="N m/rad", limit=NON_NEGATIVE)
    ki: np.ndarray = _table3(TABLE3_PID, "ki", unit="N m/(rad s)", limit=NON_NEGATIVE)
    kd: np.ndarray = _table3(TABLE3_PID, "kd", unit="N m s/rad", limit=NON_NEGATIVE)


@dataclass(frozen=True)
class AfsmcParams:
    """The ``afsmc`` controller: the adaptive fuzzy sliding-mode law of Eq. (16-29, 42), Table 3 defaults.

    s = de + c e;  tau = -((a + sigma) s + f u_f);
    df_ij/dt = gamma_ij s_i u_f,j;  dsigma_i/dt = eta_i s_i^2 - leak_i sigma_i.

    The robust modifications of the adaptation, all 0 (off) by default as in the paper
    (``derive.controllers.robust_rates`` argues the bound each gives):
    ``f_leak`` adds -f_leak_i (f_ij - f0_ij) to df_ij/dt, the leakage of f as
    ``sigma_leak`` is that of sigma; ``e_mod`` adds e_mod_i |s_i| to both leaks
    (e-modification); ``f_bound`` > 0 projects f onto |f_ij - f0_ij| <= f_bound_i and
    ``sigma_max`` > 0 sigma onto sigma_i <= sigma_max_i.

    ``breakpoints`` are the seven [a1..a7] per axis of Table 3: fuzzy set k
    (NB, NM, ZO, PM, PB for k = 1..5) has its feet at a_k and a_(k+2) and its
    peak at a_(k+1); s is clamped to [a2, a6] so that the outer sets saturate.
    ``outputs`` are the five output values Phi per axis [N m].
    """

    NOTE: ClassVar[str] = (
        "Adaptive fuzzy sliding-mode controller (paper Eq. 16-29, 42, Table 3).\n"
        "s = de + c e; tau = -((a + sigma) s + f u_f); df_ij/dt = gamma_ij s_i u_f,j;\n"
        "dsigma_i/dt = eta_i s_i^2 - sigma_leak_i sigma_i. Rows are [roll, pitch, yaw].\n"
        "Robust adaptation, 0 = off: f_leak adds -f_leak_i (f_ij - f0_ij) to df_ij/dt;\n"
        "e_mod adds e_mod_i |s_i| to both leaks; f_bound projects f onto\n"
        "|f_ij - f0_ij| <= f_bound_i; sigma_max projects sigma onto sigma_i <= sigma_max_i.")

    c: np.ndarray = _table3(TABLE3_SLIDING, "c", unit="1/s", doc="sliding-surface slope",
                            limit=Limit(low=0.0, low_open=True,
                                        note="the sliding surface s = de + c e"))
    a: np.ndarray = _table3(TABLE3_SLIDING, "a", unit="N m s/rad", doc="fixed gain on s",
                            limit=NON_NEGATIVE)
    gamma: np.ndarray = _table3(TABLE3_SLIDING, "gamma", unit="-",
                                doc="adaptation rates of f, 3 x 3",
                                limit=Limit(low=0.0, note="adaptation rates"))
    eta: np.ndarray = _table3(TABLE3_SLIDING, "eta", doc="adaptation rate of sigma",
                              limit=NON_NEGATIVE)
    #: strictly increasing per row (checked in ``config``)
    breakpoints: np.ndarray = _table3(TABLE3_SLIDING, "breakpoints", unit="rad/s",
                                      doc="a1..a7 of the five fuzzy sets of s, per axis (3 x 7)")
    outputs: np.ndarray = _table3(TABLE3_SLIDING, "outputs", unit="N m",
                                  doc="outputs of NB, NM, ZO, PM, PB per axis (3 x 5)")
    #: 0 as in the paper: sigma then only ever grows
    sigma_leak: np.ndarray = _table3(TABLE3_SLIDING, "leak", unit="1/s",
                                     doc="leakage on sigma (0 in the paper)", limit=NON_NEGATIVE)
    #: identity lets each axis's fuzzy output act on its own axis from the start
    f0: np.ndarray = _table3(TABLE3_SLIDING, "f0", unit="-",
                             doc="initial adaptive matrix f (the paper does not give it)")
    sigma0: np.ndarray = _table3(TABLE3_SLIDING, "sigma0", unit="N m s/rad",
                                 doc="initial sigma", limit=NON_NEGATIVE)
    f_leak: np.ndarray = _table3(TABLE3_SLIDING, "f_leak", unit="1/s",
                                 doc="leakage on the fuzzy gain f towards f0, as sigma_leak "
                                 "on sigma (0: none)", limit=NON_NEGATIVE)
    e_mod: np.ndarray = _table3(TABLE3_SLIDING, "e_mod", unit="1/rad",
                                doc="e-modification: e_mod |s| added to both leaks (0: none)",
                                limit=NON_NEGATIVE)
    f_bound: np.ndarray = _table3(TABLE3_SLIDING, "f_bound", unit="-",
                                  doc="projection |f_ij - f0_ij| <= f_bound_i (0: no bound)",
                                  limit=NON_NEGATIVE)
    sigma_max: np.ndarray = _table3(TABLE3_SLIDING, "sigma_max", unit="N m s/rad",
                                    doc="projection sigma_i <= sigma_max_i (0: no bound)",
                                    limit=NON_NEGATIVE)

    def robust_modifications(self) -> dict[str, np.ndarray]:
        """The law inputs of the robust adaptation, by the law's names (f0 included: f
        leaks towards it)."""
        return {"f0": self.f0, "f_leak": self.f_leak, "e_mod": self.e_mod,
                "f_bound": self.f_bound, "sigma_max": self.sigma_max}


@dataclass(frozen=True)
class SmcParams(AfsmcParams):
    """The ``smc`` baseline: the sliding-mode law with u_f = Phi_PB sign(s).

    Same fields and defaults as the afsmc law except that adaptation is off
    (gamma = 0, eta = 0), so f and sigma stay at f0 and sigma0. With the
    adaptation on, the sign term's chattering keeps s_i away from zero, so
    eta s^2 and gamma s u_f pump sigma and f up without bound until the loop
    goes unstable: on the default sine motion, sampled at 10 kHz, the run
    diverged at t = 1.02 s (sigma and f adapting) and at t = 7.1 s (sigma only).
    Set gamma and eta in [smc] to fly the adaptive version anyway.

    Being discontinuous, this law is always flown sampled with zero-order hold
    (at 1/step unless [simulation] controller_rate says otherwise): see
    ``simulate``.
    """

    NOTE: ClassVar[str] = ("Sliding-mode baseline, u_f = Phi_PB sign(s): the fields of [afsmc], "
                           "with the\nadaptation off by default (gamma = 0, eta = 0; set them to "
                           "turn it on).")

    gamma: np.ndarray = _table3(SMC_DEFAULTS, "gamma", unit="-",
                                doc="adaptation rates of f, 3 x 3",
                                limit=Limit(low=0.0, note="adaptation rates"))
    eta: np.ndarray = _table3(SMC_DEFAULTS, "eta", doc="adaptation rate of sigma",
                              limit=NON_NEGATIVE)
