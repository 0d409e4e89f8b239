"""`isp bench`: the approaches integrate the same model (times are reported, never asserted)."""
from __future__ import annotations

import pytest

from isp_codegen.bench import agreement, run_bench

CONTRACT_KEYS = ("compiled_steps_per_s", "casadi_steps_per_s", "python_steps_per_s",
                 "compiled_vs_python", "compiled_vs_casadi", "compile_s_cold",
                 "compile_s_cached", "end_to_end_steps_per_s")

#: The RK4 ways evaluate one step three ways (C, CasADi's VM, lambdify'd NumPy);
#: after 200 steps only rounding differs.
RK4_RTOL = 1e-12
#: solve_ivp (RK45, rtol 1e-10) against RK4 at h = 1e-4 s: RK4's own truncation on
#: the fastest closed-loop pole (h |lambda| ~ 0.5, error ~ (h lambda)^5 / 120 of that
#: mode per step) leaves ~1e-6 of the state; a different model would differ by ~1e-2.
IVP_RTOL = 1e-5


@pytest.fixture(scope="module")
def short_agreement():
    return agreement(n_steps=200, scipy_budget_s=120.0)


def test_the_rk4_ways_integrate_the_same_model(short_agreement):
    assert short_agreement["casadi_vs_compiled"] < RK4_RTOL
    assert short_agreement["python_vs_compiled"] < RK4_RTOL


def test_scipy_finishes_a_short_horizon_and_agrees(short_agreement):
    assert short_agreement["scipy_finished"]
    for block, difference in short_agreement["scipy_vs_compiled"].items():
        assert difference < IVP_RTOL, block


def test_bench_reports_every_figure_of_the_contract():
    figures = run_bench(compiled_steps=2000, casadi_steps=20, python_steps=5, repeats=1,
                        with_memory=False, with_end_to_end=True, with_agreement=False,
                        scipy_horizon_s=0.01, scipy_budget_s=0.05)
    for key in CONTRACT_KEYS:
        assert figures[key] > 0, key
    assert figures["step_ops"] > 1000 and figures["ns_per_op"] > 0
    assert set(figures["end_to_end"]) == {"boat", "sine", "csv"}
    scipy = figures["scipy"]
    # A bound far too short for the horizon: reported as not finished, with how far it got.
    assert scipy["finished"] is False and 0 <= scipy["simulated_s"] < scipy["horizon_s"]
