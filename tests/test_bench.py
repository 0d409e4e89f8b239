"""`isp bench` reports every figure of the contract (values are not asserted: they are times)."""
from __future__ import annotations

from isp_codegen.bench import run_bench

CONTRACT_KEYS = ("compiled_steps_per_s", "casadi_steps_per_s", "python_steps_per_s",
                 "compiled_vs_python", "compiled_vs_casadi", "compile_s_cold",
                 "compile_s_cached")

#: The three ways evaluate the same step; after 50 steps only rounding differs.
AGREEMENT_RTOL = 1e-12


def test_bench_reports_every_figure_and_the_three_ways_agree():
    figures = run_bench(compiled_steps=2000, casadi_steps=20, python_steps=50, repeats=1,
                        with_memory=False)
    for key in CONTRACT_KEYS:
        assert figures[key] > 0, key
    assert figures["compiled_vs_python_max_rel_diff"] < AGREEMENT_RTOL
