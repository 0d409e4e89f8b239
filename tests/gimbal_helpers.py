"""Shared helpers of the gimbal tests: random states and valid random bodies."""
from __future__ import annotations

import numpy as np

from isp_codegen.gimbal.gimbal_file import GimbalDescription


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation matrix (QR of a Gaussian matrix, signs fixed)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def random_body_inertia(rng: np.random.Generator, n: int) -> np.ndarray:
    """6 n inertia components of real bodies: full tensors in random orientations.

    Principal moments from random second moments s (Ixx = s_y + s_z, ...) satisfy
    the triangle inequality by construction; 1e-5 to 1e-2 kg m^2.
    """
    out = []
    for _ in range(n):
        s = 10 ** rng.uniform(-5, -2.3, 3)
        moments = np.array([s[1] + s[2], s[0] + s[2], s[0] + s[1]])
        rot = random_rotation(rng)
        t = rot @ np.diag(moments) @ rot.T
        out += [t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2]]
    return np.array(out)


def random_parameters(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """Random valid body parameters in state order: full tensors, imbalance, friction."""
    return {
        "body_inertia": random_body_inertia(rng, n),
        "mass": rng.uniform(0.05, 2.0, n),
        "com": rng.uniform(-0.03, 0.03, 3 * n),
        "viscous": rng.uniform(0, 0.02, n),
        "coulomb": rng.uniform(0, 0.02, n),
    }


def random_state(rng: np.random.Generator, gimbal: GimbalDescription,
                 parameters: dict[str, np.ndarray] | None = None,
                 angle: float = np.pi) -> dict[str, np.ndarray]:
    """One random state, base motion and torque, with the gimbal's own parameters.

    Angles within +-angle, joint rates a few rad/s, base rates up to 2 rad/s, a
    specific force of up to 15 m/s^2 in any direction (gravity and a lively sea).
    """
    n = gimbal.n_joints
    return {
        "q": rng.uniform(-angle, angle, n),
        "dq": rng.uniform(-3, 3, n),
        "ddq": rng.uniform(-20, 20, n),
        "w": rng.uniform(-2, 2, 3),
        "dw": rng.uniform(-5, 5, 3),
        "specific_force": rng.uniform(-15, 15, 3),
        "tau": rng.uniform(-0.5, 0.5, n),
        **(parameters if parameters is not None else gimbal.parameters()),
    }


def call(f, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Call a casadi.Function with the inputs it names; outputs as NumPy arrays."""
    out = f(**{k: inputs[k] for k in f.name_in()})
    return {k: np.array(v.full()).squeeze() for k, v in out.items()}


def relative_error(actual, expected) -> float:
    """|actual - expected| / |expected| in the 2-norm (entries of any shape)."""
    actual, expected = np.ravel(actual), np.ravel(expected)
    return float(np.linalg.norm(actual - expected) / max(np.linalg.norm(expected), 1e-300))


#: A gimbal the tests do not otherwise know: two joints, the base one about -y.
NOD_SWIVEL = """
name = "nod-swivel"
description = "two axes, nod (-y) then swivel (z)"
stabilize = "direction"
los_axis = "x"
gravity = 9.81

[[joint]]
name = "nod"
axis = "-y"
inertia = [5e-4, 6e-4, 4e-4, 0.0, 0.0, 0.0]
mass = 0.3
com = [0.0, 0.0, -0.01]
viscous = 2e-3
coulomb = 4e-3

[[joint]]
name = "swivel"
axis = "z"
inertia = [2.1e-4, 3.9e-4, 4.0e-4, 1e-6, -4e-6, 0.0]
mass = 0.35
com = [5e-4, 1e-4, 2e-4]
viscous = 2e-3
coulomb = 4e-3
"""
