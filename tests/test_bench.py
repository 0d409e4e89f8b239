"""`isp bench`: the approaches integrate the same model (times are reported, never asserted)."""
from __future__ import annotations

import pytest

from isp_codegen.studies.bench import agreement, run_bench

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
                        scipy_horizon_s=0.01, scipy_budget_s=0.05, end_to_end_s=0.05)
    for key in CONTRACT_KEYS:
        assert figures[key] > 0, key
    assert figures["step_ops"] > 1000 and figures["ns_per_op"] > 0
    assert set(figures["end_to_end"]) == {"paper", "paper-imbalanced", "pan-tilt"}
    for gimbal, motions in figures["end_to_end"].items():
        assert set(motions) == {"boat", "sine", "csv"}, gimbal
        for e in motions.values():
            # The ratio is the two speeds' quotient (the whole run's time over the loop's).
            assert e["vs_bare_loop"] == pytest.approx(e["bare_loop_steps_per_s"] / e["steps_per_s"])
    scipy = figures["scipy"]
    # A bound far too short for the horizon: reported as not finished, with how far it got.
    assert scipy["finished"] is False and 0 <= scipy["simulated_s"] < scipy["horizon_s"]


def test_each_time_is_the_median_of_repeats_calls_on_the_threads_cpu_clock(monkeypatch):
    """_median_time calls fn ``repeats`` times and takes the median of the thread-CPU
    durations: with a clock that advances 5, 1 and 6 s over the three calls, 5 s. Catches
    the mean for the median, a call dropped, and the wall clock for the CPU one."""
    from isp_codegen.studies import bench

    durations = iter([5.0, 1.0, 6.0])
    now = [0.0]
    calls = []

    def fn():
        calls.append(1)
        now[0] += next(durations)

    monkeypatch.setattr(bench.time, "thread_time", lambda: now[0])
    monkeypatch.setattr(bench.time, "perf_counter", lambda: 1e9)   # must not be used
    assert bench._median_time(fn, 3) == 5.0   # the mean would be 4
    assert len(calls) == 3


def test_the_flags_set_the_benchs_repeats_memory_and_scipy_budget(monkeypatch, capsys):
    """`isp bench --repeats 3 --no-memory --scipy-budget 2.5` asks run_bench for medians of
    3, no memory runs and a 2.5 s budget for SciPy; repeats below 1 and budgets below
    0.1 s are raised to those. Catches a flag parsed but not passed on."""
    import json

    from isp_codegen import cli
    from isp_codegen.studies import bench as study  # the command imports it as it runs

    asked = []

    def fake_bench(**kwargs):
        asked.append(kwargs)
        return {"repeats": kwargs["repeats"]}

    monkeypatch.setattr(study, "run_bench", fake_bench)
    assert cli.main(["bench", "--json", "--repeats", "3", "--no-memory", "--scipy-budget",
                     "2.5"]) == 0
    assert json.loads(capsys.readouterr().out) == {"repeats": 3}
    assert cli.main(["bench", "--json", "--repeats", "0", "--scipy-budget", "0"]) == 0
    capsys.readouterr()
    assert asked == [{"repeats": 3, "with_memory": False, "scipy_budget_s": 2.5},
                     {"repeats": 1, "with_memory": True, "scipy_budget_s": 0.1}]
