"""Numerical checks of the paper's simplifying assumptions (Section 2-4) and its
control-coefficient sign checks (Section 2-5), for any gimbal.

The paper designs its controller on a simplified model justified by four
assumptions:

1. I_Ry = I_Rz (Eq. 8): the roll gimbal is axisymmetric, so the pitch-yaw
   coupling A_Ppsi = A_Ytheta = (I_Ry - I_Rz) sin(phi) cos(phi) cos(theta) vanishes.
2. I_Yz > I_Px (Eq. 9): what the paper's Eq. (13) needs to keep the control
   coefficient positive. The derived model does not need it (see
   :func:`check_assumption_2`).
3. A_Ypsi - I_Rx sin^2(theta) ~ A_Ypsi (Eq. 10).
4. The pitch joint stays within (-10 deg, 0) (Eq. 11, 15).

Verdicts. Each check "holds", "fails" or is "not checked"; the report's exit
status is 1 when any fails. Assumption 2 is judged as the paper states it, so
I_Px >= I_Yz fails (exit 1) although the derived model does not need it; the
check's figures say what it means for the correct model. Assumption 4 is about
the base motion and is checked only when one is given. The Section 2-5 checks
count too: a control coefficient or det F that is not positive fails.

:func:`verify` runs every check and returns a :class:`VerifyReport`, plain data;
:func:`to_markdown` renders it for people and ``VerifyReport.to_dict()`` for
machines. Nothing here prints, reads flags or exits: ``isp verify`` does that.

Every model quantity comes from the generated functions (:mod:`isp_codegen.model`)
except two small transcriptions of the paper's printed formulas, evaluated in
NumPy because they are what is being judged: Eq. (22)'s matrix F
(:func:`eq22_f_matrix`) and App. A1 Eq. (9)'s printed A_Ypsi
(:func:`paper_coefficient`). The canonical transcriptions, compared symbolically
against the derivation, are in the build-time ``derive/paper.py``; run time
does not import it.

The simplified model's mass matrix M_s is the generated ``mass_matrix`` at the
inertia with I_Rz replaced by I_Ry: that is how the derivation defines Eq. (12)
(it keeps MXR, MYP, MZY exact), and the tests check that
``dynamics_simplified = M_s^-1 [MXR, MYP, MZY]``.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from typing import Any, Callable, Protocol

import casadi as ca
import numpy as np

from . import crosscheck_report, model
from .reference import initial_reference
from .errors import UserError
from .params import INERTIA_NAMES, Gimbal

# --- Named tolerances --------------------------------------------------------------------

#: Model error a simplification may cause and still "hold": 1 % of the exact joint
#: acceleration (or of the exact control coefficient). The controller is designed to
#: absorb model uncertainty (its adaptive and fuzzy terms exist for that), and the
#: inertias it is given are rarely known to better than a few percent (CAD or
#: identification), so an error ten times smaller than that changes nothing in the
#: design; a larger one is worth a designer's attention.
MODEL_ERROR_TOLERANCE = 0.01

#: Assumption 1 holds when the worst-case relative ddq error of dropping the
#: I_Ry - I_Rz terms, max over the angles of ||M_s^-1 (M - M_s)||_2, is at most this.
ASSUMPTION_1_TOLERANCE = MODEL_ERROR_TOLERANCE

#: Assumption 3 holds when the neglected I_Rx sin^2(theta) is at most this fraction of
#: A_Ypsi over the pitch range (the coefficient 1/(A_Ypsi - I_Rx sin^2) then changes by
#: at most r/(1 - r), about the same 1 %).
ASSUMPTION_3_TOLERANCE = MODEL_ERROR_TOLERANCE

#: The paper's pitch range, Eq. (11) and (15): -10 deg < theta < 0 [deg].
PAPER_PITCH_RANGE_DEG = (-10.0, 0.0)

#: Slack on the ends of the pitch range when judging a reference trajectory [rad]:
#: a reference that starts exactly at theta = 0 (the paper's zero initial
#: conditions) is within the range to integration accuracy, not outside it.
PITCH_RANGE_SLACK = 1e-9

#: Grid of the deterministic checks: pitch samples over the range (ends included)
#: and roll samples over the roll range; a 1 deg roll step puts samples on the
#: multiples of 45 deg where sin(phi) cos(phi) and sin^2(phi) have their extremes.
GRID_PITCH_POINTS = 201
GRID_ROLL_STEP_DEG = 1.0

#: Percentiles reported for every error distribution.
PERCENTILES = (50, 95, 99)

#: Floor of the norm of the exact ddq in a relative error [rad/s^2]: keeps the ratio
#: finite at a sample where the exact acceleration happens to vanish; far below any
#: acceleration the envelope produces (tens to thousands of rad/s^2).
DDQ_NORM_FLOOR = 1e-9

#: Defaults of the line-of-sight reference integration (Assumption 4).
DEFAULT_DURATION = 10.0   # [s]
DEFAULT_REFERENCE_STEP = 1e-3   # [s]; RK4, the base rates vary on seconds


# --- Inputs ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Envelope:
    """The operating envelope sampled by the sweep and gridded by the checks.

    Angles in degrees (as the field names say), the rest in SI. Each sample draws
    every component uniformly: angles within their ranges, the others within
    [-limit, +limit] on each axis.
    """

    pitch_deg: tuple[float, float] = PAPER_PITCH_RANGE_DEG   #: pitch joint theta [deg]
    roll_deg: tuple[float, float] = (-180.0, 180.0)          #: roll joint phi [deg]
    yaw_deg: tuple[float, float] = (-180.0, 180.0)           #: yaw joint psi [deg]
    #: Joint rates |dq_i| [rad/s]: line-of-sight tracking on a small boat needs
    #: well under 1 rad/s; 2 leaves room for transients.
    joint_rate: float = 2.0
    #: Base body rates |w_i| [rad/s] in B: boat roll of 10 deg at 0.3 Hz peaks
    #: near 0.3 rad/s; 1 covers rough seas.
    base_rate: float = 1.0
    #: Base angular accelerations |dw_i| [rad/s^2] in B.
    base_accel: float = 5.0
    #: Motor torques |tau_i| [N m]: the size of the paper's control actions.
    torque: float = 0.5

    def __post_init__(self):
        for name in ("pitch_deg", "roll_deg", "yaw_deg"):
            low, high = (float(v) for v in getattr(self, name))
            if not (math.isfinite(low) and math.isfinite(high)) or low > high:
                raise UserError(f"envelope {name}: need finite low <= high, got {low}, {high}")
            object.__setattr__(self, name, (low, high))
        low, high = self.pitch_deg
        if low <= -90.0 or high >= 90.0:
            # cos(theta) = 0 is gimbal lock: the line-of-sight rates do not exist there.
            raise UserError(f"envelope pitch_deg: must stay within (-90, 90), got {low}, {high}")
        for name in ("joint_rate", "base_rate", "base_accel", "torque"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0:
                raise UserError(f"envelope {name}: must be finite and >= 0, got {value}")
            object.__setattr__(self, name, value)


class Motion(Protocol):
    """A base motion: body rates of B and their derivatives at given times."""

    def rates(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """w [rad/s] and dw [rad/s^2] in B, each shape (n, 3), at times t [s], shape (n,)."""


# --- Results -----------------------------------------------------------------------------

HOLDS, FAILS, NOT_CHECKED = "holds", "fails", "not checked"


@dataclass
class Check:
    """One check's verdict, its headline margin and the figures behind it.

    ``margin`` is signed so that a positive value means "holds with this much to
    spare" and a negative one "fails by this much"; its unit is ``margin_unit``.
    """

    key: str
    title: str
    status: str
    margin: float | None
    margin_unit: str
    summary: str
    #: The measured quantity the verdict is about, and the condition it must meet.
    value: float | list[float] | None = None
    limit: str = ""
    figures: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def failed(self) -> bool:
        return self.status == FAILS


@dataclass
class ErrorStats:
    """Distribution of a relative error over samples [-] (1.0 = 100 %)."""

    samples: int
    max: float
    p50: float
    p95: float
    p99: float

    @classmethod
    def of(cls, values: np.ndarray) -> "ErrorStats":
        values = np.asarray(values, float).ravel()
        p50, p95, p99 = np.percentile(values, PERCENTILES)
        return cls(int(values.size), float(values.max()), float(p50), float(p95), float(p99))


@dataclass
class VerifyReport:
    """Everything ``isp verify`` reports; ``to_dict()`` is its ``--json``."""

    inertia: dict[str, float]
    envelope: Envelope
    samples: int
    seed: int
    checks: list[Check]
    #: Relative errors over the envelope sample: keys ``ddq_simplified``,
    #: ``ddq_eq22``, ``inverse_mass_eq22`` (see :func:`envelope_errors`).
    envelope_errors: dict[str, ErrorStats]
    motion: dict[str, Any] | None = None
    closed_loop: dict[str, Any] | None = None
    #: The paper cross-check's summary (generated/crosscheck.json), for people.
    crosscheck: list[str] = field(default_factory=list)

    @property
    def all_hold(self) -> bool:
        """True when no check failed (a check that was not run does not fail)."""
        return not any(check.failed for check in self.checks)

    @property
    def exit_status(self) -> int:
        """0 when every check holds, 1 when one fails."""
        return 0 if self.all_hold else 1

    def check(self, key: str) -> Check:
        return next(c for c in self.checks if c.key == key)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (str, float, int, bool, list, None): JSON-able."""
        return _plain({
            "all_hold": self.all_hold,
            "exit_status": self.exit_status,
            "inertia": self.inertia,
            "envelope": asdict(self.envelope),
            "samples": self.samples,
            "seed": self.seed,
            "tolerances": {
                "assumption_1_ddq_rel": ASSUMPTION_1_TOLERANCE,
                "assumption_3_rel": ASSUMPTION_3_TOLERANCE,
                "pitch_range_deg": list(PAPER_PITCH_RANGE_DEG),
            },
            "checks": {c.key: {k: v for k, v in asdict(c).items() if k != "key"}
                       for c in self.checks},
            "envelope_errors": {k: asdict(v) for k, v in self.envelope_errors.items()},
            "motion": self.motion,
            "closed_loop": self.closed_loop,
            "crosscheck": self.crosscheck,
        })


def _plain(value):
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


# --- Evaluating the generated functions over many points ---------------------------------

@lru_cache(maxsize=32)
def _mapped(name: str, n: int) -> ca.Function:
    return model.load(name).map(n)


def evaluate(name: str, n: int, **inputs: np.ndarray) -> dict[str, np.ndarray]:
    """Evaluate the generated function ``name`` at ``n`` points in one CasADi call.

    Parameters
    ----------
    name : str
        A generated function (see the contract's table).
    n : int
        Number of points.
    **inputs : ndarray
        Each either shape (n, k), one row per point, or shape (k,), the same at
        every point (e.g. ``inertia``).

    Returns
    -------
    dict of ndarray
        Each output, shape (n, k) for a column output, (n, r, c) for a matrix one
        (``M``: (n, 3, 3), rows and columns [phi, theta, psi]).
    """
    f = model.load(name)
    args = {}
    for key, value in inputs.items():
        value = np.asarray(value, float)
        args[key] = value.reshape(-1, 1) if value.ndim == 1 else value.T
    out = _mapped(name, n)(**args)
    result = {}
    for key, value in out.items():
        rows, cols = f.size_out(key)
        value = np.array(value)
        if cols == 1:
            result[key] = value.T
        else:
            result[key] = value.reshape(rows, n, cols).transpose(1, 0, 2)
    return result


def simplified_inertia(inertia: np.ndarray) -> np.ndarray:
    """The inertia Assumption 1 turns it into: I_Rz replaced by I_Ry (as derive/ does)."""
    inertia = np.array(inertia, float)
    inertia[2] = inertia[1]
    return inertia


def eq22_f_matrix(theta: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """The paper's Eq. (22) matrix F, as printed, so that ddq ~ F [MXR, MYP, MZY].

    F = [[1/I_Rx, 0, s/K], [0, 1/(I_Py + I_Ry), 0], [s/K, 0, 1/K]],
    s = sin(theta), K = I_Yz + I_Pz + I_Rz.

    Parameters
    ----------
    theta : ndarray
        Pitch joint angles [rad], shape (n,).
    inertia : ndarray
        The contract's inertia vector [kg m^2], shape (9,).

    Returns
    -------
    ndarray
        F [1/(kg m^2)], shape (n, 3, 3), rows and columns [roll, pitch, yaw].
    """
    i_rx, i_ry, i_rz, _, i_py, i_pz, _, _, i_yz = np.asarray(inertia, float)
    s = np.sin(np.asarray(theta, float))
    k = i_yz + i_pz + i_rz
    f = np.zeros((s.size, 3, 3))
    f[:, 0, 0] = 1.0 / i_rx
    f[:, 0, 2] = f[:, 2, 0] = s / k
    f[:, 1, 1] = 1.0 / (i_py + i_ry)
    f[:, 2, 2] = 1.0 / k
    return f


def paper_coefficient(phi: np.ndarray, theta: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """A_Ypsi - I_Rx sin^2(theta) with the paper's printed A_Ypsi (App. A1 Eq. 9) [kg m^2].

    The printed A_Ypsi = I_Yz - s^2 (I_Px - I_Rx) + c^2 (I_Pz + I_Rz cphi^2 + I_Ry sphi^2)
    makes the coefficient I_Yz - s^2 I_Px + c^2 (...): Eq. (13), which needs
    I_Yz > I_Px to stay positive at every pitch angle. Shapes of phi and theta
    broadcast; angles in [rad].
    """
    i_rx, i_ry, i_rz, i_px, _, i_pz, _, _, i_yz = np.asarray(inertia, float)
    s2, c2 = np.sin(theta) ** 2, np.cos(theta) ** 2
    a_ypsi = (i_yz - s2 * (i_px - i_rx)
              + c2 * (i_pz + i_rz * np.cos(phi) ** 2 + i_ry * np.sin(phi) ** 2))
    return a_ypsi - i_rx * s2


@dataclass(frozen=True)
class _Grid:
    """(phi, theta) grid of the deterministic checks; M does not depend on psi."""

    phi: np.ndarray     # (n,) [rad]
    theta: np.ndarray   # (n,) [rad]

    @property
    def q(self) -> np.ndarray:
        return np.column_stack([self.phi, self.theta, np.zeros_like(self.phi)])

    @property
    def n(self) -> int:
        return self.phi.size


def _grid(envelope: Envelope, pitch_deg: tuple[float, float] | None = None) -> _Grid:
    low, high = pitch_deg or envelope.pitch_deg
    theta = np.deg2rad(np.linspace(low, high, GRID_PITCH_POINTS))
    r_low, r_high = envelope.roll_deg
    # M depends on phi through sin^2, cos^2 and sin cos only: period 180 deg.
    r_high = min(r_high, r_low + 180.0)
    steps = max(2, int(round((r_high - r_low) / GRID_ROLL_STEP_DEG)) + 1)
    phi = np.deg2rad(np.linspace(r_low, r_high, steps))
    pp, tt = np.meshgrid(phi, theta, indexing="ij")
    return _Grid(pp.ravel(), tt.ravel())


@lru_cache(maxsize=8)
def _grid_terms_cached(inertia: tuple[float, ...], pitch_deg: tuple[float, float],
                       roll_deg: tuple[float, float]) -> tuple[_Grid, dict[str, np.ndarray]]:
    grid = _grid(Envelope(pitch_deg=pitch_deg, roll_deg=roll_deg))
    values = {k: x[:, 0] for k, x in evaluate("a_terms", grid.n, q=grid.q,
                                              inertia=np.array(inertia)).items()}
    values["M"] = evaluate("mass_matrix", grid.n, q=grid.q, inertia=np.array(inertia))["M"]
    return grid, values


def _grid_terms(inertia: np.ndarray, envelope: Envelope,
                pitch_deg: tuple[float, float] | None = None) -> tuple[_Grid, dict[str, np.ndarray]]:
    """The grid and the A-terms (n,) and mass matrix (n, 3, 3) on it, computed once
    per inertia and ranges (several checks need the same)."""
    grid, values = _grid_terms_cached(tuple(float(x) for x in inertia),
                                      tuple(pitch_deg or envelope.pitch_deg), envelope.roll_deg)
    return grid, {k: x.copy() for k, x in values.items()}


def _where(grid: _Grid, k: int) -> dict[str, float]:
    return {"roll_deg": float(np.rad2deg(grid.phi[k])), "pitch_deg": float(np.rad2deg(grid.theta[k]))}


def _relative(diff: np.ndarray, exact: np.ndarray) -> np.ndarray:
    """Row-wise ||diff|| / ||exact|| (2-norms), shape (n,)."""
    return np.linalg.norm(diff, axis=1) / np.maximum(np.linalg.norm(exact, axis=1), DDQ_NORM_FLOOR)


# --- The four assumptions ----------------------------------------------------------------

def check_assumption_1(gimbal: Gimbal, envelope: Envelope) -> Check:
    """Assumption 1, I_Ry = I_Rz (Eq. 8): how different they are, and what that costs.

    The simplified model drops A_Ppsi = A_Ytheta = (I_Ry - I_Rz) sin(phi) cos(phi)
    cos(theta) and sets I_Rz = I_Ry in A_Ptheta and A_Ypsi. Its ddq error is
    ddq_s - ddq = M_s^-1 (M - M_s) ddq for whatever torques and base motion, so
    ||M_s^-1 (M - M_s)||_2 is the exact worst-case relative ddq error at that angle;
    the check takes its maximum over the (roll, pitch) grid.
    """
    inertia = gimbal.inertia
    i_ry, i_rz = inertia[1], inertia[2]
    rel_diff = abs(i_ry - i_rz) / max(i_ry, i_rz)
    grid, terms = _grid_terms(inertia, envelope)
    coupling = np.abs(terms["A_Ppsi"])
    diagonal = np.sqrt(terms["A_Ptheta"] * terms["A_Ypsi"])
    coupling_rel = coupling / diagonal
    mass = terms["M"]
    mass_s = _grid_terms(simplified_inertia(inertia), envelope)[1]["M"]
    bound = np.linalg.norm(np.linalg.solve(mass_s, mass - mass_s), ord=2, axis=(1, 2))
    worst = int(np.argmax(bound))
    k_coupling = int(np.argmax(coupling_rel))
    holds = bound[worst] <= ASSUMPTION_1_TOLERANCE
    return Check(
        key="assumption_1",
        title="Assumption 1: I_Ry = I_Rz (Eq. 8)",
        status=HOLDS if holds else FAILS,
        margin=float(ASSUMPTION_1_TOLERANCE - bound[worst]),
        margin_unit="relative ddq error below the tolerance",
        value=float(bound[worst]),
        limit=f"worst-case relative ddq error <= {ASSUMPTION_1_TOLERANCE:g}",
        summary=(f"|I_Ry - I_Rz| / max = {rel_diff:.3g}; dropped coupling A_Ppsi = A_Ytheta up to "
                 f"{coupling_rel[k_coupling]:.3g} of sqrt(A_Ptheta A_Ypsi); worst-case relative "
                 f"ddq error of the simplified model {bound[worst]:.3g} "
                 f"(tolerance {ASSUMPTION_1_TOLERANCE:g})"),
        figures={
            "I_Ry": float(i_ry), "I_Rz": float(i_rz),
            "relative_difference": float(rel_diff),
            "coupling_max_abs": float(coupling[k_coupling]),
            "coupling_max_relative_to_diagonal": float(coupling_rel[k_coupling]),
            "coupling_max_at": _where(grid, k_coupling),
            "ddq_worst_case_relative_error": float(bound[worst]),
            "ddq_worst_case_at": _where(grid, worst),
            "tolerance": ASSUMPTION_1_TOLERANCE,
        },
        notes=[
            "coupling relative to the diagonal: |A_Ppsi| / sqrt(A_Ptheta A_Ypsi), the "
            "normalized off-diagonal term of the mass matrix",
            "worst-case ddq error: max over angles of ||M_s^-1 (M - M_s)||_2, which bounds "
            "||ddq_simplified - ddq_full|| / ||ddq_full|| for every torque and base motion "
            "and is reached for some",
        ],
    )


def check_assumption_2(gimbal: Gimbal, envelope: Envelope) -> Check:
    """Assumption 2, I_Yz > I_Px (Eq. 9): the paper's margin and what the derivation needs.

    The derived A_Ypsi = I_Yz + (I_Px + I_Rx) s^2 + c^2 (I_Pz + I_Ry sphi^2 + I_Rz cphi^2),
    so A_Ypsi - I_Rx s^2 = I_Yz + I_Px s^2 + c^2 (...) > 0 for any positive inertias:
    the correct model does not need Assumption 2. The paper's printed A_Ypsi (App. A1
    Eq. 9) has -s^2 (I_Px - I_Rx), a sign error, which makes its coefficient (Eq. 13)
    I_Yz - s^2 I_Px + c^2 (...) and so needs I_Yz > I_Px at theta = +-90 deg.

    The verdict is the paper's assumption as stated: I_Px >= I_Yz fails (exit 1),
    and the figures say what that means for the correct model.
    """
    inertia = gimbal.inertia
    i_yz, i_px = inertia[8], inertia[3]
    margin = i_yz - i_px
    derived = {}
    for label, pitch in (("pitch_range", None), ("any_pitch", (-89.0, 89.0))):
        g, terms = _grid_terms(inertia, envelope, pitch)
        coefficient = terms["A_Ypsi"] - inertia[0] * np.sin(g.theta) ** 2
        k = int(np.argmin(coefficient))
        derived[label] = {
            "coefficient_min": float(coefficient[k]),
            "coefficient_min_at": _where(g, k),
            "mass_matrix_min_eigenvalue": float(np.linalg.eigvalsh(terms["M"]).min()),
        }
        if label == "pitch_range":
            grid = g
        else:
            full_grid = g
    paper_range = paper_coefficient(grid.phi, grid.theta, inertia)
    paper_any = paper_coefficient(full_grid.phi, full_grid.theta, inertia)
    # At theta = +-90 deg the printed coefficient is exactly I_Yz - I_Px.
    paper_worst = min(float(paper_any.min()), float(margin))
    holds = margin > 0
    crosscheck = crosscheck_report.find_entry("A_Ypsi")
    if holds:
        summary = (f"I_Yz - I_Px = {margin:.3g} kg m^2 ({margin / i_yz:.1%} of I_Yz); the derived "
                   f"model does not need it: A_Ypsi - I_Rx sin^2 >= "
                   f"{derived['any_pitch']['coefficient_min']:.3g} kg m^2 at any pitch")
    else:
        summary = (f"I_Yz - I_Px = {margin:.3g} kg m^2: the paper's Assumption 2 fails; the "
                   f"derived model stays positive-definite and its coefficient A_Ypsi - "
                   f"I_Rx sin^2 >= {derived['any_pitch']['coefficient_min']:.3g} kg m^2 at any "
                   f"pitch; only the paper's printed coefficient (Eq. 13) reaches "
                   f"{paper_worst:.3g} kg m^2")
    notes = [
        "derived: A_Ypsi - I_Rx sin^2(theta) = I_Yz + I_Px sin^2(theta) + cos^2(theta) (I_Pz + "
        "I_Ry sin^2(phi) + I_Rz cos^2(phi)) > 0 for any positive inertias; Assumption 2 is "
        "not needed by the correct model",
        "paper: App. A1 Eq. (9) prints -sin^2(theta) (I_Px - I_Rx) where the derivation has "
        "+sin^2(theta) (I_Px + I_Rx); that sign error is what makes Eq. (13) need I_Yz > I_Px",
        "the verdict follows the paper's assumption as stated, so a gimbal with I_Px >= I_Yz "
        "fails it (exit status 1) even though the correct model does not need it",
    ]
    if crosscheck is None:
        notes.append("cross-check report entry A_Ypsi (generated/crosscheck.json): not found")
    else:
        notes.append(f"cross-check report, A_Ypsi: {crosscheck.get('verdict')}"
                     + (f" ({crosscheck['note']})" if crosscheck.get("note") else ""))
    return Check(
        key="assumption_2",
        title="Assumption 2: I_Yz > I_Px (Eq. 9)",
        status=HOLDS if holds else FAILS,
        margin=float(margin),
        margin_unit="kg m^2 (I_Yz - I_Px)",
        value=float(margin),
        limit="I_Yz - I_Px > 0 [kg m^2]",
        summary=summary,
        figures={
            "I_Yz": float(i_yz), "I_Px": float(i_px),
            "margin": float(margin), "relative_margin": float(margin / i_yz),
            "needed_by_derived_model": False,
            "derived": derived,
            "paper_coefficient_min_pitch_range": float(paper_range.min()),
            "paper_coefficient_min_any_pitch": paper_worst,
            "crosscheck_A_Ypsi": crosscheck,
        },
        notes=notes,
    )


def check_assumption_3(gimbal: Gimbal, envelope: Envelope) -> Check:
    """Assumption 3, A_Ypsi - I_Rx sin^2(theta) ~ A_Ypsi (Eq. 10): the neglected share.

    The figure is max over the (roll, pitch) grid of I_Rx sin^2(theta) / A_Ypsi,
    with A_Ypsi the derived one.
    """
    inertia = gimbal.inertia
    grid, terms = _grid_terms(inertia, envelope)
    a_ypsi = terms["A_Ypsi"]
    neglected = inertia[0] * np.sin(grid.theta) ** 2
    ratio = neglected / a_ypsi
    k = int(np.argmax(ratio))
    holds = ratio[k] <= ASSUMPTION_3_TOLERANCE
    return Check(
        key="assumption_3",
        title="Assumption 3: A_Ypsi - I_Rx sin^2(theta) ~ A_Ypsi (Eq. 10)",
        status=HOLDS if holds else FAILS,
        margin=float(ASSUMPTION_3_TOLERANCE - ratio[k]),
        margin_unit="share of A_Ypsi below the tolerance",
        value=float(ratio[k]),
        limit=f"I_Rx sin^2(theta) / A_Ypsi <= {ASSUMPTION_3_TOLERANCE:g}",
        summary=(f"I_Rx sin^2(theta) / A_Ypsi up to {ratio[k]:.3g} over the pitch range "
                 f"(tolerance {ASSUMPTION_3_TOLERANCE:g})"),
        figures={
            "max_ratio": float(ratio[k]),
            "max_ratio_at": _where(grid, k),
            "neglected_max": float(neglected.max()),
            "A_Ypsi_min": float(a_ypsi.min()),
            "A_Ypsi_max": float(a_ypsi.max()),
            "coefficient_change_max": float(ratio[k] / (1 - ratio[k])),
            "tolerance": ASSUMPTION_3_TOLERANCE,
        },
        notes=["coefficient_change_max: relative change of 1/(A_Ypsi - I_Rx sin^2) that "
               "the approximation makes, r / (1 - r)"],
    )


def reference_trajectory(motion: Motion, duration: float, step: float = DEFAULT_REFERENCE_STEP,
                         q0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the line-of-sight reference dq_ref = los_rates(q_ref, w)["dq"] (RK4).

    Parameters
    ----------
    motion : Motion
        Anything with ``rates(t) -> (w, dw)``, each (n, 3) in B [rad/s, rad/s^2].
    duration : float
        Time span [s].
    step : float
        RK4 step [s].
    q0 : ndarray, optional
        Initial reference [phi, theta, psi] [rad], shape (3,); zero when not given
        (:func:`verify` passes :func:`initial_reference`).

    Returns
    -------
    t : ndarray
        Times [s], shape (n + 1,).
    q_ref : ndarray
        Reference joint angles [rad], shape (n + 1, 3).
    """
    if not (math.isfinite(duration) and duration > 0):
        raise UserError(f"duration must be a positive number of seconds, got {duration}")
    if not (math.isfinite(step) and 0 < step <= duration):
        raise UserError(f"reference step must be in (0, duration], got {step}")
    n = int(math.ceil(duration / step - 1e-9))
    h = duration / n
    # RK4 needs the base rates at each step's start, middle and end.
    t_half = np.arange(2 * n + 1) * (h / 2)
    w, _ = motion.rates(t_half)
    w = np.asarray(w, float).reshape(2 * n + 1, 3)
    los = model.load("los_rates")
    q = ca.SX.sym("q", 3)
    w0, wm, w1 = ca.SX.sym("w0", 3), ca.SX.sym("wm", 3), ca.SX.sym("w1", 3)
    zero = ca.DM.zeros(3)

    def rate(qq, ww):
        return los(q=qq, w=ww, dw=zero)["dq"]

    k1 = rate(q, w0)
    k2 = rate(q + h / 2 * k1, wm)
    k3 = rate(q + h / 2 * k2, wm)
    k4 = rate(q + h * k3, w1)
    rk4 = ca.Function("los_rk4", [q, w0, wm, w1], [q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    # mapaccum runs all n steps in one call, carrying q from each step to the next.
    steps = rk4.mapaccum(n)
    start = np.zeros(3) if q0 is None else np.asarray(q0, float)
    out = np.array(steps(start, w[0:-1:2].T, w[1::2].T, w[2::2].T)).T
    return np.arange(n + 1) * h, np.vstack([start, out])


def check_assumption_4(q_ref: np.ndarray | None, motion_name: str | None = None,
                       pitch_range_deg: tuple[float, float] = PAPER_PITCH_RANGE_DEG,
                       envelope: Envelope | None = None) -> Check:
    """Assumption 4, pitch within (-10 deg, 0) (Eq. 11, 15), along a reference trajectory.

    Parameters
    ----------
    q_ref : ndarray or None
        Reference joint angles [rad], shape (n, 3); None when no motion was given
        (the check is then "not checked").
    motion_name : str, optional
        For the report.
    pitch_range_deg : (float, float)
        The range to judge against [deg]; the paper's by default. Its ends count as
        inside (to ``PITCH_RANGE_SLACK``): at theta = 0 sin(theta) = 0 and nothing the
        range protects (Eq. 13-15) breaks.
    envelope : Envelope, optional
        The envelope the other checks used; the report says when the motion needs
        pitch angles outside it.
    """
    low, high = pitch_range_deg
    title = "Assumption 4: pitch within (-10 deg, 0) (Eq. 11)"
    if q_ref is None:
        return Check(
            key="assumption_4", title=title, status=NOT_CHECKED, margin=None, margin_unit="deg",
            limit=f"reference pitch within [{low:g}, {high:g}] deg",
            summary="not checked: it is about the base motion; give one with --motion",
            notes=["the sign and size checks below use the paper's pitch range itself"])
    pitch = np.rad2deg(np.asarray(q_ref, float)[:, 1])
    p_min, p_max = float(pitch.min()), float(pitch.max())
    slack = np.rad2deg(PITCH_RANGE_SLACK)
    margin = min(p_min - low, high - p_max)
    holds = margin >= -slack
    notes = ["reference: dq_ref from the generated los_rates, integrated along the base "
             "motion from the camera level on the horizon at t = 0 (from zero when the "
             "motion has no attitude, i.e. a log of rates)",
             "a reference pitch of both signs means the base pitches both ways through the "
             "horizon; the paper's range assumes it pitches bow-up by 0-10 deg (a trim)"]
    if envelope is not None:
        e_low, e_high = envelope.pitch_deg
        if p_min < e_low - slack or p_max > e_high + slack:
            notes.append(f"the other checks used pitch {e_low:g}..{e_high:g} deg; to check the "
                         f"models where this motion flies, add --pitch-range "
                         f"{math.floor(min(p_min, e_low) + 1e-6)} "
                         f"{math.ceil(max(p_max, e_high) - 1e-6)}")
    return Check(
        key="assumption_4",
        title=title,
        status=HOLDS if holds else FAILS,
        margin=float(margin),
        margin_unit="deg (distance of the reference pitch from the nearer end of the range)",
        value=[p_min, p_max],
        limit=f"reference pitch within [{low:g}, {high:g}] deg",
        summary=(f"motion {motion_name or '?'}: the line-of-sight reference needs pitch from "
                 f"{p_min:.3g} to {p_max:.3g} deg; the paper assumes {low:g} to {high:g} deg"),
        figures={
            "motion": motion_name,
            "reference_pitch_min_deg": p_min,
            "reference_pitch_max_deg": p_max,
            "reference_roll_range_deg": [float(v) for v in np.rad2deg(
                [q_ref[:, 0].min(), q_ref[:, 0].max()])],
            "reference_yaw_range_deg": [float(v) for v in np.rad2deg(
                [q_ref[:, 2].min(), q_ref[:, 2].max()])],
            "range_deg": [low, high],
        },
        notes=notes,
    )


# --- Section 2-5: the control-coefficient signs ------------------------------------------

def check_control_coefficient(gimbal: Gimbal, envelope: Envelope) -> Check:
    """A_Ypsi - I_Rx sin^2(theta) > 0 over the range (Eq. 13-14), with the derived A_Ypsi."""
    inertia = gimbal.inertia
    grid, terms = _grid_terms(inertia, envelope)
    a_ypsi = terms["A_Ypsi"]
    coefficient = a_ypsi - inertia[0] * np.sin(grid.theta) ** 2
    k = int(np.argmin(coefficient))
    return Check(
        key="control_coefficient",
        title="Section 2-5: A_Ypsi - I_Rx sin^2(theta) > 0 (Eq. 13-14)",
        status=HOLDS if coefficient[k] > 0 else FAILS,
        margin=float(coefficient[k]),
        margin_unit="kg m^2 (smallest value)",
        value=float(coefficient[k]),
        limit="smallest value > 0 [kg m^2]",
        summary=f"smallest value {coefficient[k]:.4g} kg m^2 over the range",
        figures={"min": float(coefficient[k]), "min_at": _where(grid, k)},
        notes=["over the pitch range, every roll angle; the mass matrix does not depend on yaw"],
    )


def check_det_f(gimbal: Gimbal, envelope: Envelope) -> Check:
    """det F > 0 over the pitch range, F the paper's Eq. (22) (its Eq. 23 is det F)."""
    grid, terms = _grid_terms(gimbal.inertia, envelope)
    theta = np.unique(grid.theta)
    det = np.linalg.det(eq22_f_matrix(theta, gimbal.inertia))
    k = int(np.argmin(det))
    # F ddq-model error: F b - M^-1 b = (F M - I) ddq, so ||F M - I||_2 is its worst case.
    mass = terms["M"]
    f_error = np.linalg.norm(eq22_f_matrix(grid.theta, gimbal.inertia) @ mass - np.eye(3),
                             ord=2, axis=(1, 2))
    worst = int(np.argmax(f_error))
    return Check(
        key="det_f",
        title="Section 2-5: det F > 0 (Eq. 22-23)",
        status=HOLDS if det[k] > 0 else FAILS,
        margin=float(det[k]),
        margin_unit="1/(kg m^2)^3 (smallest value)",
        value=float(det[k]),
        limit="smallest value > 0 [(kg m^2)^-3]",
        summary=f"smallest det F {det[k]:.4g} (kg m^2)^-3 at pitch {np.rad2deg(theta[k]):.3g} deg",
        figures={"min": float(det[k]), "min_at_pitch_deg": float(np.rad2deg(theta[k])),
                 "max": float(det.max()),
                 "ddq_worst_case_relative_error": float(f_error[worst]),
                 "ddq_worst_case_at": _where(grid, worst)},
        notes=["F depends on the pitch only; det F = (K - I_Rx sin^2) / (I_Rx (I_Py + I_Ry) "
               "K^2), K = I_Yz + I_Pz + I_Rz, positive while K > I_Rx sin^2(theta)",
               f"as a model, F [MXR, MYP, MZY] is within {f_error[worst]:.3g} (relative) of the "
               "exact ddq for every torque and base motion: max over angles of ||F M - I||_2"],
    )


# --- Envelope sweep ----------------------------------------------------------------------

def sample_envelope(envelope: Envelope, samples: int, seed: int) -> dict[str, np.ndarray]:
    """Seeded uniform samples of the envelope, in the contract's input names.

    Returns q, dq, w, dw, tau, each shape (samples, 3) [rad, rad/s, rad/s, rad/s^2, N m].
    """
    if samples < 1:
        raise UserError(f"--samples must be at least 1, got {samples}")
    rng = np.random.default_rng(seed)
    lows = np.deg2rad([envelope.roll_deg[0], envelope.pitch_deg[0], envelope.yaw_deg[0]])
    highs = np.deg2rad([envelope.roll_deg[1], envelope.pitch_deg[1], envelope.yaw_deg[1]])

    def box(limit):
        return rng.uniform(-limit, limit, (samples, 3))

    return {"q": rng.uniform(lows, highs, (samples, 3)), "dq": box(envelope.joint_rate),
            "w": box(envelope.base_rate), "dw": box(envelope.base_accel),
            "tau": box(envelope.torque)}


def model_errors(gimbal: Gimbal, states: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Relative errors of the simplified models against the full one at given states.

    Parameters
    ----------
    gimbal : Gimbal
    states : dict
        q, dq, w, dw, tau, each shape (n, 3) (the contract's names and units).

    Returns
    -------
    dict of ndarray, each shape (n,)
        ``ddq_simplified``: ||ddq_simplified - ddq_full|| / ||ddq_full|| (Eq. 12 vs 7);
        ``ddq_eq22``: the same for F [MXR, MYP, MZY], F of Eq. (22) (Eq. 19);
        ``inverse_mass_eq22``: ||F - M^-1||_F / ||M^-1||_F, Frobenius norms.
    """
    n = states["q"].shape[0]
    inputs = {k: states[k] for k in ("q", "dq", "w", "dw", "tau")}
    inputs.update(inertia=gimbal.inertia, viscous=gimbal.viscous, coulomb=gimbal.coulomb)
    full = evaluate("dynamics_full", n, **inputs)["ddq"]
    simple = evaluate("dynamics_simplified", n, **inputs)["ddq"]
    torques = evaluate("generalized_torques", n, **inputs)
    rhs = np.column_stack([torques[k][:, 0] for k in ("MXR", "MYP", "MZY")])
    f = eq22_f_matrix(states["q"][:, 1], gimbal.inertia)
    ddq_f = np.einsum("nij,nj->ni", f, rhs)
    inverse = np.linalg.inv(evaluate("mass_matrix", n, q=states["q"], inertia=gimbal.inertia)["M"])
    return {
        "ddq_simplified": _relative(simple - full, full),
        "ddq_eq22": _relative(ddq_f - full, full),
        "inverse_mass_eq22": (np.linalg.norm(f - inverse, axis=(1, 2))
                              / np.linalg.norm(inverse, axis=(1, 2))),
    }


def envelope_errors(gimbal: Gimbal, envelope: Envelope, samples: int,
                    seed: int) -> dict[str, ErrorStats]:
    """Max and percentiles of :func:`model_errors` over seeded envelope samples."""
    errors = model_errors(gimbal, sample_envelope(envelope, samples, seed))
    return {key: ErrorStats.of(value) for key, value in errors.items()}


# --- Closed loop -------------------------------------------------------------------------

#: Most states of a closed-loop run the flown-state errors are evaluated at; a
#: run logs thousands of states a second and neighbours say nothing new.
CLOSED_LOOP_MAX_STATES = 20000


def closed_loop_comparison(run: Callable[..., Any], gimbal: Gimbal) -> dict[str, Any]:
    """The model errors on the states flown and the MAE on each plant.

    Parameters
    ----------
    run : callable
        ``run(plant)`` -> a simulation result with arrays q, dq, w, dw, tau, e,
        each shape (n, 3), for plant "full" and "simplified".
    gimbal : Gimbal
        The gimbal the runs used.

    Returns
    -------
    dict
        ``errors_on_flown_states``: :class:`ErrorStats` (as dicts) of
        :func:`model_errors` on the full-plant run's states; ``mae`` per plant
        and axis [rad]; ``mae_difference`` simplified minus full [rad] and relative
        to the full plant's [-].
    """
    results = {plant: run(plant) for plant in ("full", "simplified")}
    flown = results["full"]
    n = np.asarray(flown.q).shape[0]
    pick = np.unique(np.linspace(0, n - 1, min(n, CLOSED_LOOP_MAX_STATES)).astype(int))
    states = {k: np.asarray(getattr(flown, k), float)[pick] for k in ("q", "dq", "w", "dw", "tau")}
    errors = {k: asdict(ErrorStats.of(v)) for k, v in model_errors(gimbal, states).items()}
    axes = ("roll", "pitch", "yaw")
    mae = {plant: dict(zip(axes, np.mean(np.abs(np.asarray(r.e, float)), axis=0).tolist()))
           for plant, r in results.items()}
    diff = {a: mae["simplified"][a] - mae["full"][a] for a in axes}
    rel = {a: diff[a] / mae["full"][a] if mae["full"][a] > 0 else None for a in axes}
    return {"states": int(pick.size), "errors_on_flown_states": errors, "mae": mae,
            "mae_difference": diff, "mae_difference_relative": rel}


# --- The whole report --------------------------------------------------------------------

def simulation_runner(controller: str, motion: Motion, duration: float,
                      config: Any = None) -> Callable[[str, np.ndarray], Any]:
    """``run(plant, q0)`` flying ``controller`` on ``motion`` with the simulator.

    ``config`` is a ``config.Config`` (gimbal, controller, step) or None for the
    paper's values.
    """
    from .simulate import simulate  # the compiled closed loop; only needed here

    def run(plant: str, q0: np.ndarray):
        return simulate(controller, motion, duration, config=config, plant=plant, q0=q0)

    return run


def verify(gimbal: Gimbal | None = None, envelope: Envelope | None = None, samples: int = 20000,
           seed: int = 0, motion: Motion | None = None, motion_name: str | None = None,
           duration: float = DEFAULT_DURATION,
           closed_loop: Callable[[str, np.ndarray], Any] | None = None,
           controller: str | None = None) -> VerifyReport:
    """Run every check for one gimbal.

    Parameters
    ----------
    gimbal : Gimbal, optional
        The paper's (Table 2) when not given.
    envelope : Envelope, optional
        The operating envelope; :class:`Envelope`'s defaults when not given.
    samples, seed : int
        Size and seed of the envelope sample.
    motion : Motion, optional
        Base motion for Assumption 4; without one it is "not checked".
    motion_name : str, optional
        The motion's name, for the report.
    duration : float
        Time span of the line-of-sight reference and of the closed-loop runs [s].
    closed_loop : callable, optional
        ``closed_loop(plant, q0)`` -> simulation result (see :func:`simulation_runner`
        and :func:`closed_loop_comparison`); needs ``motion``. Left out without it.
    controller : str, optional
        The controller ``closed_loop`` flies, for the report.
    """
    gimbal = gimbal or Gimbal()
    envelope = envelope or Envelope()
    if closed_loop is not None and motion is None:
        raise UserError("the closed-loop comparison needs a motion (--motion)")
    motion_info = None
    q_ref = None
    q0 = None
    if motion is not None:
        q0 = initial_reference(motion)
        t, q_ref = reference_trajectory(motion, duration, q0=q0)
        motion_info = {"name": motion_name, "duration_s": float(duration),
                       "reference_step_s": float(t[1] - t[0]),
                       "initial_reference_deg": np.rad2deg(q0).tolist()}
    checks = [
        check_assumption_1(gimbal, envelope),
        check_assumption_2(gimbal, envelope),
        check_assumption_3(gimbal, envelope),
        check_assumption_4(q_ref, motion_name, envelope=envelope),
        check_control_coefficient(gimbal, envelope),
        check_det_f(gimbal, envelope),
    ]
    comparison = None
    if closed_loop is not None:
        comparison = closed_loop_comparison(lambda plant: closed_loop(plant, q0), gimbal)
        comparison["controller"] = controller
    return VerifyReport(
        inertia=dict(zip(INERTIA_NAMES, gimbal.inertia.tolist())),
        envelope=envelope,
        samples=samples,
        seed=seed,
        checks=checks,
        envelope_errors=envelope_errors(gimbal, envelope, samples, seed),
        motion=motion_info,
        closed_loop=comparison,
        crosscheck=_crosscheck_summary(),
    )


def _crosscheck_summary() -> list[str]:
    try:
        return crosscheck_report.summary_lines()
    except FileNotFoundError as exc:
        return [f"Paper cross-check: not available ({exc})"]


# --- Markdown ----------------------------------------------------------------------------

_ERROR_LABELS = {
    "ddq_simplified": "ddq, simplified (Eq. 12) vs full (Eq. 7)",
    "ddq_eq22": "ddq, F [MXR, MYP, MZY] (Eq. 19, 22) vs full",
    "inverse_mass_eq22": "F (Eq. 22) vs exact M^-1 (Frobenius)",
}


def _error_table(errors: dict[str, dict[str, float] | ErrorStats]) -> list[str]:
    lines = ["| relative error | p50 | p95 | p99 | max |", "|---|---:|---:|---:|---:|"]
    for key, stats in errors.items():
        s = asdict(stats) if isinstance(stats, ErrorStats) else stats
        lines.append(f"| {_ERROR_LABELS.get(key, key)} | {s['p50']:.3g} | {s['p95']:.3g} | "
                     f"{s['p99']:.3g} | {s['max']:.3g} |")
    return lines


def to_markdown(report: VerifyReport) -> str:
    """The report for people: a verdict table, the figures, the error distributions."""
    env = report.envelope
    verdict = "every check holds" if report.all_hold else "at least one check fails"
    lines = [
        "# isp verify: the simplifying assumptions, checked numerically",
        "",
        f"**Verdict: {verdict}** (exit status {report.exit_status}).",
        "",
        "Gimbal inertia [kg m^2]: " + ", ".join(f"{k} = {v:.4g}" for k, v in report.inertia.items()),
        "",
        f"Envelope: pitch {env.pitch_deg[0]:g}..{env.pitch_deg[1]:g} deg, roll "
        f"{env.roll_deg[0]:g}..{env.roll_deg[1]:g} deg, yaw {env.yaw_deg[0]:g}..{env.yaw_deg[1]:g}"
        f" deg; |dq| <= {env.joint_rate:g} rad/s, |w| <= {env.base_rate:g} rad/s, "
        f"|dw| <= {env.base_accel:g} rad/s^2, |tau| <= {env.torque:g} N m.",
        "",
        "| check | status | measured | needs |",
        "|---|---|---:|---|",
    ]
    for c in report.checks:
        if c.value is None:
            value = "-"
        elif isinstance(c.value, list):
            value = " .. ".join(f"{x:.3g}" for x in c.value)
        else:
            value = f"{c.value:.4g}"
        lines.append(f"| {c.title} | **{c.status}** | {value} | {c.limit} |")
    lines.append("")
    for c in report.checks:
        lines += [f"## {c.title}: {c.status}", "", c.summary + ".", ""]
        lines += [f"- {note}" for note in c.notes]
        lines.append("")
    if report.crosscheck:
        lines += ["## The paper's equations against the derivation", "", "```",
                  *report.crosscheck, "```", ""]
    lines += [f"## Envelope sweep ({report.samples} samples, seed {report.seed})", ""]
    lines += _error_table(report.envelope_errors)
    lines.append("")
    if report.closed_loop is not None:
        cl = report.closed_loop
        name = (report.motion or {}).get("name")
        duration = (report.motion or {}).get("duration_s")
        lines += [f"## Closed loop: {cl.get('controller') or 'controller'} on motion {name}, "
                  f"{duration:g} s", "",
                  f"Model errors on {cl['states']} states flown on the full plant:", ""]
        lines += _error_table(cl["errors_on_flown_states"])
        lines += ["", "| MAE [rad] | roll | pitch | yaw |", "|---|---:|---:|---:|"]
        for plant in ("full", "simplified"):
            m = cl["mae"][plant]
            lines.append(f"| {plant} plant | {m['roll']:.4g} | {m['pitch']:.4g} | {m['yaw']:.4g} |")
        d = cl["mae_difference"]
        lines.append(f"| simplified - full | {d['roll']:.3g} | {d['pitch']:.3g} | {d['yaw']:.3g} |")
        lines.append("")
    lines += [
        "Tolerances: a simplification holds when its model error is at most "
        f"{MODEL_ERROR_TOLERANCE:.0%} (ASSUMPTION_1_TOLERANCE on the worst-case relative ddq "
        "error, ASSUMPTION_3_TOLERANCE on I_Rx sin^2(theta) / A_Ypsi): an order of magnitude "
        "below how well gimbal inertias are usually known.",
        "",
    ]
    return "\n".join(lines)
