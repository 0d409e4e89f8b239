"""The envelope sweep: what the simplified models cost, sampled over the operating envelope.

The same errors are measured on the states a closed-loop run flies
(:mod:`.closed_loop`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import Gimbal
from . import grid
from .envelope import Envelope, sample_envelope

#: Percentiles reported for every error distribution.
PERCENTILES = (50, 95, 99)

#: Floor of the norm of the exact ddq in a relative error [rad/s^2]: keeps the ratio
#: finite at a sample where the exact acceleration happens to vanish; far below any
#: acceleration the envelope produces (tens to thousands of rad/s^2).
DDQ_NORM_FLOOR = 1e-9

#: What each error of :func:`model_errors` compares, as the report labels it.
ERROR_LABELS = {
    "ddq_simplified": "ddq, simplified (Eq. 12) vs full (Eq. 7)",
    "ddq_eq22": "ddq, F [MXR, MYP, MZY] (Eq. 19, 22) vs full",
    "inverse_mass_eq22": "F (Eq. 22) vs exact M^-1 (Frobenius)",
}


@dataclass
class ErrorStats:
    """Distribution of a relative error over samples [-] (1.0 = 100 %)."""

    samples: int
    max: float
    p50: float
    p95: float
    p99: float

    @classmethod
    def of(cls, values: np.ndarray) -> ErrorStats:
        values = np.asarray(values, float).ravel()
        p50, p95, p99 = np.percentile(values, PERCENTILES)
        return cls(int(values.size), float(values.max()), float(p50), float(p95), float(p99))


def _relative(diff: np.ndarray, exact: np.ndarray) -> np.ndarray:
    """Row-wise ||diff|| / ||exact|| (2-norms), shape (n,)."""
    return np.linalg.norm(diff, axis=1) / np.maximum(np.linalg.norm(exact, axis=1), DDQ_NORM_FLOOR)


def model_errors(gimbal: Gimbal, states: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Relative errors of the simplified models against the full one at given states.

    Parameters
    ----------
    gimbal : Gimbal
    states : dict
        q, dq, w, dw, tau, each shape (n, 3) (the contract's names and units).

    Returns
    -------
    dict of ndarray, each shape (n,), keyed as :data:`ERROR_LABELS`
        ``ddq_simplified``: ||ddq_simplified - ddq_full|| / ||ddq_full|| (Eq. 12 vs 7);
        ``ddq_eq22``: the same for F [MXR, MYP, MZY], F of Eq. (22) (Eq. 19);
        ``inverse_mass_eq22``: ||F - M^-1||_F / ||M^-1||_F, Frobenius norms.
    """
    n = states["q"].shape[0]
    inputs = {k: states[k] for k in ("q", "dq", "w", "dw", "tau")}
    inputs.update(inertia=gimbal.inertia, viscous=gimbal.viscous, coulomb=gimbal.coulomb)
    full = grid.evaluate("dynamics_full", n, **inputs)["ddq"]
    simple = grid.evaluate("dynamics_simplified", n, **inputs)["ddq"]
    torques = grid.evaluate("generalized_torques", n, **inputs)
    rhs = np.column_stack([torques[k][:, 0] for k in ("MXR", "MYP", "MZY")])
    f = grid.eq22_f_matrix(states["q"][:, 1], gimbal.inertia)
    ddq_f = np.einsum("nij,nj->ni", f, rhs)
    inverse = np.linalg.inv(grid.evaluate("mass_matrix", n, q=states["q"],
                                          inertia=gimbal.inertia)["M"])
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
