"""The symbolic derivation: its two routes, and SymPy vs CasADi vs compiled C."""
from __future__ import annotations

import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

sp = pytest.importorskip("sympy")
from conftest import random_inputs  # noqa: E402

from isp_codegen import model  # noqa: E402
from isp_codegen.derive.functions import derive_all  # noqa: E402
from isp_codegen.derive.lagrange import derive_dynamics_lagrange  # noqa: E402
from isp_codegen.params import AfsmcParams, PidGains  # noqa: E402

#: SymPy (NumPy), CasADi's virtual machine and gcc's C evaluate the same
#: expressions in double precision, in different orders: rounding only.
BACKEND_RTOL = 1e-12
STRICT_CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-fPIC", "-shared"]


@pytest.fixture(scope="module")
def derivation():
    return derive_all()


def test_newton_euler_and_lagrange_give_the_same_mass_matrix(derivation):
    lag = derive_dynamics_lagrange(derivation.chain, derivation.kinematics)
    difference = (lag.mass_matrix - derivation.dynamics.mass_matrix).applyfunc(sp.simplify)
    assert difference == sp.zeros(3, 3)


def test_newton_euler_and_lagrange_give_the_same_generalized_torques(derivation, rng):
    lag = derive_dynamics_lagrange(derivation.chain, derivation.kinematics)
    s = derivation.chain.syms
    args = [*s.q, *s.dq, *s.w, *s.dw, *s.tau, *s.inertia, *s.viscous, *s.coulomb]
    f_ne = sp.lambdify(args, derivation.dynamics.generalized_torques, "numpy")
    f_lag = sp.lambdify(args, lag.generalized_torques, "numpy")
    for _ in range(100):
        x = random_inputs(rng)
        values = np.concatenate([x[k] for k in ("q", "dq", "w", "dw", "tau", "inertia",
                                                 "viscous", "coulomb")])
        a, b = np.ravel(f_ne(*values)), np.ravel(f_lag(*values))
        np.testing.assert_allclose(a, b, rtol=0, atol=BACKEND_RTOL * np.linalg.norm(b))


def test_mass_matrix_has_the_papers_zero_pattern(derivation):
    """App. A1 Eq. (1)-(2): no ddtheta in the roll equation, no ddphi in the pitch one."""
    m = derivation.dynamics.mass_matrix
    assert m[0, 1] == 0 and m[1, 0] == 0
    assert sp.simplify(m - m.T) == sp.zeros(3, 3)


def test_simplified_model_is_the_full_one_under_assumption_1(derivation):
    s = derivation.chain.syms
    full = derivation.dynamics.mass_matrix.subs(s.inertia[2], s.inertia[1])
    diff = (full - derivation.simplified.mass_matrix).applyfunc(sp.simplify)
    assert diff == sp.zeros(3, 3)
    # ... and the coupling terms A_Ppsi = A_Ytheta are exactly what it drops.
    assert sp.simplify(derivation.simplified.mass_matrix[1, 2]) == 0
    # Eq. (12)'s coefficients do not depend on the roll angle: the assumption leaves phi
    # only in sin^2 + cos^2, which the derivation removes (no sin^2 + cos^2 left over).
    assert s.q[0] not in derivation.simplified.mass_matrix.free_symbols
    assert s.q[0] not in derivation.simplified.inverse_mass_matrix.free_symbols


def _sympy_function(spec):
    args = [sym for _, column in spec.inputs for sym in column]
    outs = spec.explicit_outputs()
    f = sp.lambdify(args, outs, "numpy", cse=True)
    return lambda values: [np.array(o, dtype=float) for o in f(*values)]


@pytest.fixture(scope="module")
def compiled_library(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not available")
    out = tmp_path_factory.mktemp("c") / "libisp_model.so"
    source = model.generated_dir() / "isp_model.c"
    subprocess.run(["gcc", *STRICT_CFLAGS, str(source), "-o", str(out), "-lm"], check=True,
                   capture_output=True, text=True)
    return out


def _law_inputs(rng) -> dict[str, np.ndarray]:
    """Random errors and adaptive states; Table 3's gains and fuzzy sets."""
    sliding, pid = AfsmcParams(), PidGains()
    return {
        "e": rng.uniform(-0.05, 0.05, 3), "de": rng.uniform(-2, 2, 3),
        "sigma": rng.uniform(0, 5, 3), "f": rng.uniform(-1, 2, 9),
        "integral": rng.uniform(-0.1, 0.1, 3),
        "c": sliding.c, "a": sliding.a, "gamma": sliding.gamma.ravel(), "eta": sliding.eta,
        "leak": rng.uniform(0, 1, 3), "breakpoints": sliding.breakpoints.ravel(),
        "outputs": sliding.outputs.ravel(), "kp": pid.kp, "ki": pid.ki, "kd": pid.kd,
        # The robust modifications, the projections active on some entries.
        "f0": rng.uniform(-1, 2, 9), "f_leak": rng.uniform(0, 5, 3),
        "e_mod": rng.uniform(0, 5, 3), "f_bound": rng.uniform(0.2, 1.5, 3),
        "sigma_max": rng.uniform(1, 4, 3),
    }


@pytest.mark.parametrize("name", ["kinematics", "a_terms", "mass_matrix", "generalized_torques",
                                  "dynamics_full", "dynamics_simplified", "los_rates",
                                  "kinetic_energy", "afsmc_law", "smc_law", "pid_law",
                                  "paper_eq22_F", "paper_a_ypsi"])
def test_sympy_casadi_and_c_agree(name, derivation, compiled_library, rng):
    spec = derivation.functions[name]
    sympy_f = _sympy_function(spec)
    casadi_f = model.load(name)
    c_f = ca.external(f"isp_{name}", str(compiled_library))
    assert list(c_f.name_in()) == list(casadi_f.name_in())
    for _ in range(50):
        x = {**random_inputs(rng), **_law_inputs(rng)}
        x["q"][1] = rng.uniform(-1.4, 1.4)  # los_rates is singular at theta = +-90 deg
        inputs = [x[n] for n, _ in spec.inputs]
        expected = sympy_f(np.concatenate(inputs))
        via_casadi = casadi_f.call(inputs)
        via_c = c_f.call(inputs)
        for k, ref in enumerate(expected):
            ref = ref.reshape(np.array(via_casadi[k]).shape)
            tol = BACKEND_RTOL * max(np.linalg.norm(ref), 1e-300)
            np.testing.assert_allclose(np.array(via_casadi[k]), ref, rtol=0, atol=tol)
            np.testing.assert_allclose(np.array(via_c[k]), ref, rtol=0, atol=tol)


@pytest.mark.parametrize("stale", [None, "functions.json", "gimbals/pan-tilt/functions.json"])
def test_if_stale_regenerates_only_a_stale_folder(stale, tmp_path, monkeypatch, capsys):
    """`isp derive --if-stale --out DIR` on a fresh copy of generated/ writes nothing and
    says it is up to date; when the paper's functions or one preset's are stale (another
    stamp), it regenerates the folder and every preset. The writers are replaced by
    recorders, so that no derivation runs. Catches --if-stale ignored (a full derivation
    every time) and a stale preset taken for a fresh one."""
    import json

    from isp_codegen import cli
    from isp_codegen.derive import export
    from isp_codegen.derive.gimbal import export as gimbal_export

    folder = tmp_path / "generated"
    shutil.copytree(model.generated_dir(), folder)
    if stale is not None:
        doc = json.loads((folder / stale).read_text())
        doc["stamp"] = "0" * 16
        (folder / stale).write_text(json.dumps(doc))
    written = []
    monkeypatch.setattr(export, "write_generated", lambda f: written.append(f) or [])
    monkeypatch.setattr(gimbal_export, "write_gimbal",
                        lambda d, target, *rest: written.append(target) or [])
    assert cli.main(["derive", "--if-stale", "--out", str(folder)]) == 0
    out = capsys.readouterr().out
    if stale is None:
        assert written == [] and "is up to date" in out
    else:
        from isp_codegen.gimbal.gimbal_file import preset_names

        assert written == [folder, *(folder / "gimbals" / n for n in preset_names())]


def test_the_shared_derivation_cannot_be_rebound_by_a_caller():
    """derive_all() runs once per process and every caller gets the same object: each of
    its stages is a frozen dataclass, so that no caller can rebind another's results."""
    import dataclasses
    derivation = derive_all()
    stages = [derivation, *(getattr(derivation, f.name) for f in dataclasses.fields(derivation)
                            if dataclasses.is_dataclass(getattr(derivation, f.name)))]
    assert {type(stage).__name__ for stage in stages} >= {"Derivation", "LineOfSightRates"}
    for stage in stages:
        field = dataclasses.fields(stage)[0].name
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(stage, field, None)
