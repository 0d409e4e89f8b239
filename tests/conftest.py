"""Shared fixtures: seeded random inputs and the paper's parameters."""
from __future__ import annotations

import numpy as np
import pytest

from isp_codegen.params import Gimbal

#: Every random input of the suite comes from this seed (one generator per test).
SEED = 20261212


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(SEED)


@pytest.fixture
def paper_gimbal() -> Gimbal:
    return Gimbal()


def random_rigid_inertia(rng: np.random.Generator, low_exp: float = -4.0,
                         high_exp: float = -2.0) -> np.ndarray:
    """Principal moments of three random rigid bodies, (9,) [kg m^2], in the contract's order.

    From second moments a, b, c of each body along its axes (10^U(low, high)), the
    moments I_xx = b + c, I_yy = a + c, I_zz = a + b always obey I_xx <= I_yy + I_zz.
    """
    second = 10 ** rng.uniform(low_exp, high_exp, (3, 3))
    return (second.sum(axis=1, keepdims=True) - second).ravel()


def random_inputs(rng: np.random.Generator, gimbal: Gimbal | None = None) -> dict[str, np.ndarray]:
    """One random state, base motion, torque and gimbal, in the contract's names.

    Angles cover the whole circle, rates are a few rad/s, torques up to 0.5 N m;
    inertias are drawn 1e-4 to 1e-2 kg m^2 unless a gimbal is given.
    """
    gimbal = gimbal or Gimbal(inertia=random_rigid_inertia(rng),
                              viscous=rng.uniform(0, 0.05, 3), coulomb=rng.uniform(0, 0.05, 3))
    return {
        "q": rng.uniform(-np.pi, np.pi, 3),
        "dq": rng.uniform(-3, 3, 3),
        "w": rng.uniform(-2, 2, 3),
        "dw": rng.uniform(-5, 5, 3),
        "tau": rng.uniform(-0.5, 0.5, 3),
        "inertia": gimbal.inertia,
        "viscous": gimbal.viscous,
        "coulomb": gimbal.coulomb,
    }
