"""The generated functions evaluated over many points, and the grid of the deterministic checks.

Every model quantity the checks use comes from the generated functions
(:mod:`isp_codegen.model`), and so do the two printed formulas being judged:
Eq. (22)'s F (``paper_eq22_F``) and App. A1 Eq. (9)'s A_Ypsi (``paper_a_ypsi``),
exported by ``make derive`` from the one transcription of the paper (derive/paper.py).

The simplified model's mass matrix M_s is the generated ``mass_matrix`` at the
inertia with I_Rz replaced by I_Ry (:func:`simplified_inertia`): that is how the
derivation defines Eq. (12) (it keeps MXR, MYP, MZY exact), and the tests check
that ``dynamics_simplified = M_s^-1 [MXR, MYP, MZY]``.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .. import model
from .envelope import Envelope

#: Grid of the deterministic checks: pitch samples over the range (ends included)
#: and roll samples over the roll range; a 1 deg roll step puts samples on the
#: multiples of 45 deg where sin(phi) cos(phi) and sin^2(phi) have their extremes.
GRID_PITCH_POINTS = 201
GRID_ROLL_STEP_DEG = 1.0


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


def _pitch_points(theta: np.ndarray) -> np.ndarray:
    theta = np.asarray(theta, float).ravel()
    return np.column_stack([np.zeros_like(theta), theta, np.zeros_like(theta)])


def eq22_f_matrix(theta: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """The paper's Eq. (22) matrix F, as printed, so that ddq ~ F [MXR, MYP, MZY].

    Evaluates the generated ``paper_eq22_F``: F = [[1/I_Rx, 0, s/K], [0, 1/(I_Py +
    I_Ry), 0], [s/K, 0, 1/K]], s = sin(theta), K = I_Yz + I_Pz + I_Rz.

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
    q = _pitch_points(theta)
    return evaluate("paper_eq22_F", q.shape[0], q=q, inertia=inertia)["F"]


def paper_coefficient(phi: np.ndarray, theta: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """A_Ypsi - I_Rx sin^2(theta) with the paper's printed A_Ypsi (App. A1 Eq. 9) [kg m^2].

    The printed A_Ypsi (the generated ``paper_a_ypsi``) = I_Yz - s^2 (I_Px - I_Rx) +
    c^2 (I_Pz + I_Rz cphi^2 + I_Ry sphi^2) makes the coefficient I_Yz - s^2 I_Px +
    c^2 (...): Eq. (13), which needs I_Yz > I_Px to stay positive at every pitch
    angle. Shapes of phi and theta broadcast; angles in [rad].
    """
    phi, theta = np.broadcast_arrays(np.asarray(phi, float), np.asarray(theta, float))
    q = np.column_stack([phi.ravel(), theta.ravel(), np.zeros(phi.size)])
    a_ypsi = evaluate("paper_a_ypsi", q.shape[0], q=q, inertia=inertia)["A_Ypsi"][:, 0]
    inertia = np.asarray(inertia, float)
    return (a_ypsi - inertia[0] * np.sin(theta.ravel()) ** 2).reshape(phi.shape)


@dataclass(frozen=True)
class Grid:
    """(phi, theta) grid of the deterministic checks; M does not depend on psi."""

    phi: np.ndarray     # (n,) [rad]
    theta: np.ndarray   # (n,) [rad]

    @property
    def q(self) -> np.ndarray:
        return np.column_stack([self.phi, self.theta, np.zeros_like(self.phi)])

    @property
    def n(self) -> int:
        return self.phi.size

    def where(self, k: int) -> dict[str, float]:
        """The grid point ``k`` in degrees, as the reports give it."""
        return {"roll_deg": float(np.rad2deg(self.phi[k])),
                "pitch_deg": float(np.rad2deg(self.theta[k]))}


def make_grid(envelope: Envelope, pitch_deg: tuple[float, float] | None = None) -> Grid:
    """The (roll, pitch) grid over the envelope (or over ``pitch_deg`` [deg] when given)."""
    low, high = pitch_deg or envelope.pitch_deg
    theta = np.deg2rad(np.linspace(low, high, GRID_PITCH_POINTS))
    r_low, r_high = envelope.roll_deg
    # M depends on phi through sin^2, cos^2 and sin cos only: period 180 deg.
    r_high = min(r_high, r_low + 180.0)
    steps = max(2, int(round((r_high - r_low) / GRID_ROLL_STEP_DEG)) + 1)
    phi = np.deg2rad(np.linspace(r_low, r_high, steps))
    pp, tt = np.meshgrid(phi, theta, indexing="ij")
    return Grid(pp.ravel(), tt.ravel())


@lru_cache(maxsize=8)
def _grid_terms_cached(inertia: tuple[float, ...], pitch_deg: tuple[float, float],
                       roll_deg: tuple[float, float]) -> tuple[Grid, dict[str, np.ndarray]]:
    grid = make_grid(Envelope(pitch_deg=pitch_deg, roll_deg=roll_deg))
    values = {k: x[:, 0] for k, x in evaluate("a_terms", grid.n, q=grid.q,
                                              inertia=np.array(inertia)).items()}
    values["M"] = evaluate("mass_matrix", grid.n, q=grid.q, inertia=np.array(inertia))["M"]
    return grid, values


def grid_terms(inertia: np.ndarray, envelope: Envelope,
               pitch_deg: tuple[float, float] | None = None) -> tuple[Grid, dict[str, np.ndarray]]:
    """The grid and the A-terms (n,) and mass matrix ``M`` (n, 3, 3) on it [kg m^2].

    Computed once per inertia and ranges (several checks need the same); the
    arrays returned are copies.
    """
    grid, values = _grid_terms_cached(tuple(float(x) for x in inertia),
                                      tuple(pitch_deg or envelope.pitch_deg), envelope.roll_deg)
    return grid, {k: x.copy() for k, x in values.items()}



def _finite_rows(a: np.ndarray) -> np.ndarray:
    return np.all(np.isfinite(a.reshape(a.shape[0], -1)), axis=1)


def spectral_norms(a: np.ndarray) -> np.ndarray:
    """||a_k||_2 of each matrix of a stack, shape (n, r, c) -> (n,); NaN where a_k is not finite.

    LAPACK's SVD refuses a non-finite matrix; a NaN here lets the check that
    uses it fail as "could not be computed" instead of raising.
    """
    out = np.full(a.shape[0], np.nan)
    ok = _finite_rows(a)
    if ok.any():
        out[ok] = np.linalg.norm(a[ok], ord=2, axis=(1, 2))
    return out


def min_eigenvalue(a: np.ndarray) -> float:
    """Smallest eigenvalue of a stack (n, 3, 3) of symmetric matrices; NaN if one is not finite."""
    if not _finite_rows(a).all():
        return float("nan")
    return float(np.linalg.eigvalsh(a).min())
