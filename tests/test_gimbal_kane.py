"""Gimbal files unlike the presets against Kane's method (sympy.physics.mechanics).

Each file goes the user's way: ``model.load(NAME, gimbal=FILE)`` derives it on first
use into a (temporary) cache, and its functions are compared at seeded random
states, base motion and specific force included, with an independent model built
by sympy.physics.mechanics from the same file (``kane_gimbal``).
"""
from __future__ import annotations

import pytest

pytest.importorskip("sympy")
from gimbal_helpers import call, random_state, relative_error
from kane_gimbal import kane_model

from isp_codegen import model
from isp_codegen.gimbal.gimbal_file import read_gimbal_file

#: Two exact models in double precision agree to ~1e-15; the contract asks 1e-9.
KANE_RTOL = 1e-9
N_SAMPLES = 40

GIMBALS = {
    # Another axis order, a negative axis, products of inertia and imbalance on every
    # body, and a camera looking along -y.
    "x-negz-y": """\
name = "x-negz-y"
stabilize = "attitude"
los_axis = "-y"
gravity = 9.80665
[[joint]]
name = "outer"
axis = "x"
inertia = [3e-3, 4e-3, 2.5e-3, 2e-4, -1e-4, 3e-4]
mass = 0.8
com = [0.01, -0.02, 0.005]
viscous = 0.02
coulomb = 0.005
[[joint]]
name = "middle"
axis = "-z"
inertia = [2e-3, 1.5e-3, 1.2e-3, -1e-4, 5e-5, 1e-4]
mass = 0.5
com = [-0.005, 0.01, 0.02]
viscous = 0.01
coulomb = 0.01
[[joint]]
name = "camera"
axis = "y"
inertia = [6e-4, 9e-4, 7e-4, 5e-5, -8e-5, 2e-5]
mass = 0.4
com = [0.02, 0.003, -0.004]
viscous = 0.005
coulomb = 0.002
""",
    # Two joints: tilt about -y, then a roll-like inner axis; the line of sight along z.
    "negy-x-direction": """\
name = "negy-x-direction"
stabilize = "direction"
los_axis = "z"
[[joint]]
name = "tilt"
axis = "-y"
inertia = [1.2e-3, 9e-4, 1.5e-3, 1e-4, 0.0, -2e-4]
mass = 0.6
com = [0.0, 0.015, -0.01]
viscous = 0.01
coulomb = 0.003
[[joint]]
name = "spin"
axis = "x"
inertia = [5e-4, 4e-4, 3e-4, -3e-5, 6e-5, 1e-5]
mass = 0.3
com = [0.004, -0.002, 0.03]
viscous = 0.004
coulomb = 0.001
""",
    # Euler z -> x -> z (parallel axes allowed when not in a row), a heavy arm.
    "z-x-z": """\
name = "z-x-z"
stabilize = "attitude"
los_axis = "x"
[[joint]]
name = "a"
axis = "z"
inertia = [5e-3, 5e-3, 8e-3, 0.0, 4e-4, 0.0]
mass = 1.5
com = [0.05, 0.0, -0.03]
[[joint]]
name = "b"
axis = "x"
inertia = [1e-3, 2e-3, 2.5e-3, 3e-4, 0.0, -1e-4]
mass = 0.7
com = [0.0, -0.04, 0.0]
viscous = 0.01
[[joint]]
name = "c"
axis = "-z"
inertia = [4e-4, 6e-4, 5e-4, 0.0, -5e-5, 7e-5]
mass = 0.2
com = [0.01, 0.01, 0.01]
coulomb = 0.01
""",
    # Every axis negative.
    "all-negative": """\
name = "all-negative"
[[joint]]
name = "p"
axis = "-y"
inertia = [2e-3, 3e-3, 2e-3, 1e-4, 1e-4, 1e-4]
mass = 0.4
com = [0.0, 0.0, 0.02]
viscous = 0.01
coulomb = 0.01
[[joint]]
name = "r"
axis = "-x"
inertia = [1e-3, 1.5e-3, 2e-3, -1e-4, 0.0, 0.0]
mass = 0.3
com = [0.01, 0.0, 0.0]
viscous = 0.01
coulomb = 0.01
[[joint]]
name = "y"
axis = "-z"
inertia = [5e-4, 5e-4, 8e-4, 0.0, 0.0, 5e-5]
mass = 0.2
com = [-0.01, 0.005, 0.0]
viscous = 0.01
coulomb = 0.01
""",
}


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("ISP_CODEGEN_CACHE", str(folder))
        yield folder


@pytest.mark.parametrize("name", [
    "x-negz-y",
    "negy-x-direction",
    pytest.param("z-x-z", marks=pytest.mark.slow),
    pytest.param("all-negative", marks=pytest.mark.slow),
])
def test_gimbal_file_agrees_with_kanes_method(name, cache, tmp_path, rng):
    path = tmp_path / f"{name}.toml"
    path.write_text(GIMBALS[name])
    gimbal = read_gimbal_file(path)
    kane = kane_model(gimbal)
    functions = {fn: model.load(fn, gimbal=path) for fn in
                 ("mass_matrix", "generalized_forces", "dynamics", "kinetic_energy",
                  "potential_energy")}
    for _ in range(N_SAMPLES):
        x = random_state(rng, gimbal)
        args = (x["q"], x["dq"], x["w"], x["dw"], x["specific_force"], x["tau"])
        assert relative_error(call(functions["mass_matrix"], x)["M"],
                              kane.mass_matrix(x["q"])) < KANE_RTOL
        assert relative_error(call(functions["generalized_forces"], x)["h"],
                              kane.forcing(*args)) < KANE_RTOL
        assert relative_error(call(functions["dynamics"], x)["ddq"], kane.ddq(*args)) < KANE_RTOL
        assert relative_error(call(functions["kinetic_energy"], x)["T"],
                              kane.kinetic_energy(x["q"], x["dq"], x["w"])) < KANE_RTOL
        assert relative_error(call(functions["potential_energy"], x)["V"],
                              kane.potential_energy(x["q"], x["specific_force"])) < KANE_RTOL


@pytest.mark.slow
def test_the_paper_preset_agrees_with_kanes_method(rng):
    """The same independent model on the paper's gimbal, through its preset."""
    from isp_codegen.gimbal.gimbal_file import read_preset

    gimbal = read_preset("paper-imbalanced")
    kane = kane_model(gimbal)
    dynamics = model.load("dynamics", gimbal="paper-imbalanced")
    for _ in range(N_SAMPLES):
        x = random_state(rng, gimbal)
        expected = kane.ddq(x["q"], x["dq"], x["w"], x["dw"], x["specific_force"], x["tau"])
        assert relative_error(call(dynamics, x)["ddq"], expected) < KANE_RTOL
