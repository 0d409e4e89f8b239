"""The generated printed formulas, paper_eq22_F (Eq. 22) and paper_a_ypsi (App. A1 Eq. 9),
against the SymPy transcriptions of derive/paper.py they are exported from."""
from __future__ import annotations

import json

import numpy as np
import pytest

sp = pytest.importorskip("sympy")
from isp_codegen import model  # noqa: E402
from isp_codegen.derive import paper  # noqa: E402
from isp_codegen.derive.frames import make_symbols  # noqa: E402

#: SymPy's lambdified NumPy and CasADi evaluate the same expression in different
#: orders: rounding only, relative to the output's norm.
BACKEND_RTOL = 1e-12
N_POINTS = 200


@pytest.fixture(scope="module")
def symbols():
    return make_symbols()


def _random_points(rng):
    """Angles over the whole circle (F and A_Ypsi are finite everywhere), inertias 1e-4..1e-2."""
    for _ in range(N_POINTS):
        yield rng.uniform(-np.pi, np.pi, 3), 10 ** rng.uniform(-4, -2, 9)


def _lambdified(s, expr):
    return sp.lambdify([*s.q, *s.inertia], expr, "numpy")


def test_inputs_and_outputs_are_named():
    for name, output in (("paper_eq22_F", "F"), ("paper_a_ypsi", "A_Ypsi")):
        f = model.load(name)
        assert list(f.name_in()) == ["q", "inertia"]
        assert list(f.name_out()) == [output]


def test_eq22_f_is_the_sympy_transcription(symbols, rng):
    """Eq. (22): F as derive/paper.py transcribes it."""
    expected = _lambdified(symbols, paper.eq22_matrix_f(symbols))
    f = model.load("paper_eq22_F")
    for q, inertia in _random_points(rng):
        ref = np.array(expected(*q, *inertia), dtype=float)
        got = np.array(f(q=q, inertia=inertia)["F"])
        np.testing.assert_allclose(got, ref, rtol=0, atol=BACKEND_RTOL * np.linalg.norm(ref))


def test_a_ypsi_is_the_printed_one_not_the_derived_one(symbols, rng):
    """App. A1 Eq. (9) as printed: it differs from the derived A_Ypsi by exactly the sign of
    the I_Px sin^2(theta) term, derived - printed = 2 I_Px sin^2(theta)."""
    expected = _lambdified(symbols, paper.a_terms(symbols)["A_Ypsi"])
    printed, derived = model.load("paper_a_ypsi"), model.load("a_terms")
    for q, inertia in _random_points(rng):
        ref = float(expected(*q, *inertia))
        got = float(printed(q=q, inertia=inertia)["A_Ypsi"])
        assert got == pytest.approx(ref, rel=BACKEND_RTOL)
        gap = float(derived(q=q, inertia=inertia)["A_Ypsi"]) - got
        assert gap == pytest.approx(2 * inertia[3] * np.sin(q[1]) ** 2,
                                    rel=BACKEND_RTOL, abs=BACKEND_RTOL * abs(ref))


def test_their_docs_say_they_are_not_the_derivation():
    catalog = json.loads((model.generated_dir() / "functions.json").read_text())["functions"]
    for name in ("paper_eq22_F", "paper_a_ypsi"):
        assert "not our derivation" in catalog[name]["doc"]
