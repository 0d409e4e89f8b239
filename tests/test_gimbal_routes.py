"""The gimbal derivation itself: its two routes, the paper's model symbolically, the
compiled C, and freshness of generated/gimbals/."""
from __future__ import annotations

import json
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

sp = pytest.importorskip("sympy")
from gimbal_helpers import random_parameters, random_state, relative_error  # noqa: E402

from isp_codegen import model  # noqa: E402
from isp_codegen.derive.functions import derive_all  # noqa: E402
from isp_codegen.derive.gimbal.export import diff_gimbal  # noqa: E402
from isp_codegen.derive.gimbal.functions import derive_gimbal  # noqa: E402
from isp_codegen.derive.gimbal.lagrange import derive_dynamics_lagrange  # noqa: E402
from isp_codegen.derive.to_casadi import SympyToCasadi  # noqa: E402
from isp_codegen.gimbal.gimbal_file import read_preset  # noqa: E402

PRESETS = ("paper", "paper-imbalanced", "pan-tilt", "yaw-roll-pitch")
#: Same model along two routes (or backends) in double precision: rounding only.
ROUTES_RTOL = 1e-12
#: Generated C against CasADi's virtual machine: the same operations, in C's order.
C_RTOL = 1e-13
STRICT_CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1", "-fPIC", "-shared"]


def _routes_function(derivation, lagrange) -> ca.Function:
    """M and h of both routes as one CasADi function of the chain's inputs."""
    inputs = derivation.chain.inputs()
    sx = {name: ca.SX.sym(name, column.shape[0]) for name, column in inputs.items()}
    translate = SympyToCasadi({s: sx[name][k] for name, column in inputs.items()
                               for k, s in enumerate(column)})
    outs = [derivation.dynamics.mass_matrix, derivation.dynamics.generalized_forces,
            lagrange.mass_matrix, lagrange.generalized_forces]
    return ca.Function("routes", list(sx.values()), [translate(o) for o in outs], list(sx),
                       ["M_ne", "h_ne", "M_lag", "h_lag"])


def _check_routes(gimbal_name: str, rng) -> None:
    gimbal = read_preset(gimbal_name)
    derivation = derive_gimbal(gimbal.to_dict())
    lagrange = derive_dynamics_lagrange(derivation.chain, derivation.bodies)
    f = _routes_function(derivation, lagrange)
    bodies = [gimbal.parameters()] + [random_parameters(rng, gimbal.n_joints) for _ in range(4)]
    for body in bodies:
        for _ in range(20):
            x = random_state(rng, gimbal, body)
            out = f(**{k: x[k] for k in f.name_in()})
            assert relative_error(out["M_lag"], out["M_ne"]) < ROUTES_RTOL
            assert relative_error(out["h_lag"], out["h_ne"]) < ROUTES_RTOL


@pytest.mark.parametrize("gimbal", PRESETS)
def test_newton_euler_and_lagrange_agree(gimbal, rng):
    """M and h of both routes at random states, for the preset's bodies and for random
    ones (full tensors, imbalance)."""
    _check_routes(gimbal, rng)


def _to_polynomial(expr, angles):
    """Expanded, with sin and cos of each angle as symbols: a polynomial to compare."""
    trig = {}
    for a in angles:
        trig[sp.sin(a)] = sp.Symbol(f"s_{a}")
        trig[sp.cos(a)] = sp.Symbol(f"c_{a}")
    return sp.expand(sp.expand(expr).xreplace(trig))


def test_paper_preset_is_the_papers_model_symbolically():
    """The general route on the paper preset, balanced and principal, gives the paper's
    A-terms (mass matrix) and MXR, MYP, MZY exactly, as polynomials in sin and cos."""
    paper = derive_all()
    s = paper.chain.syms
    general = derive_gimbal(read_preset("paper").to_dict())
    subs = {}
    for k, joint in enumerate(general.chain.state):   # [roll, pitch, yaw], as the paper's
        subs.update({joint.q: s.q[k], joint.dq: s.dq[k], joint.ddq: s.ddq[k],
                     joint.tau: s.tau[k], joint.viscous: s.viscous[k],
                     joint.coulomb: s.coulomb[k], joint.mass: 0})
        subs.update({joint.inertia[i]: s.inertia[3 * k + i] for i in range(3)})
        subs.update({joint.inertia[i]: 0 for i in range(3, 6)})
        subs.update({c: 0 for c in joint.com})
    mass = general.dynamics.mass_matrix.xreplace(subs)
    forces = general.dynamics.generalized_forces.xreplace(subs)
    for i in range(3):
        for j in range(3):
            assert _to_polynomial(mass[i, j] - paper.dynamics.mass_matrix[i, j], s.q) == 0
        assert _to_polynomial(forces[i] - paper.dynamics.generalized_torques[i], s.q) == 0


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not available")
    folder = tmp_path_factory.mktemp("gimbal_c")
    libraries = {}
    for name in PRESETS:
        source = model.generated_dir() / "gimbals" / name / "isp_gimbal.c"
        out = folder / f"lib_{name}.so"
        subprocess.run(["gcc", *STRICT_CFLAGS, str(source), "-o", str(out), "-lm"], check=True,
                       capture_output=True, text=True)
        libraries[name] = out
    return libraries


@pytest.mark.parametrize("gimbal", PRESETS)
def test_generated_c_compiles_strictly_and_agrees_with_casadi(gimbal, compiled, rng):
    g = read_preset(gimbal)
    for name in ("mass_matrix", "generalized_forces", "dynamics", "los_rates", "kinetic_energy",
                 "potential_energy", "kinematics"):
        vm = model.load(name, gimbal=gimbal)
        c = ca.external(f"isp_gimbal_{name}", str(compiled[gimbal]))
        assert list(c.name_in()) == list(vm.name_in())
        assert list(c.name_out()) == list(vm.name_out())
        for _ in range(20):
            x = random_state(rng, g, random_parameters(rng, g.n_joints), angle=1.2)
            args = [x[k] for k in vm.name_in()]
            for a, b in zip(c.call(args), vm.call(args)):
                assert relative_error(np.array(a), np.array(b)) < C_RTOL


def test_generated_gimbals_are_fresh():
    """generated/gimbals/<preset>/ is what `make derive` writes now."""
    for name in PRESETS:
        gimbal = read_preset(name)
        folder = model.generated_dir() / "gimbals" / name
        diff = diff_gimbal(gimbal.to_dict(), folder, f"isp_codegen/gimbals/{name}.toml")
        assert not diff, f"{folder} is stale; run `make derive`:\n{diff}"


def test_every_generated_gimbal_file_has_a_banner():
    for name in PRESETS:
        folder = model.generated_dir() / "gimbals" / name
        assert sorted(p.name for p in folder.iterdir()) == ["embedded", "functions.json",
                                                           "isp_gimbal.c", "isp_gimbal.h"]
        banner = " ".join(json.loads((folder / "functions.json").read_text())["banner"])
        embedded = sorted((folder / "embedded").glob("isp_*.[ch]"))
        assert [p.name for p in embedded] == [f"isp_{c}.{x}" for c in ("afsmc", "pid", "smc")
                                              for x in ("c", "h")]
        for text in (banner, (folder / "isp_gimbal.c").read_text()[:1200],
                     (folder / "isp_gimbal.h").read_text()[:1200],
                     *(p.read_text()[:2000] for p in embedded)):
            assert "Do not edit: run `make derive`" in text
            assert "SymPy" in text and "CasADi" in text and f"{name}.toml" in text
