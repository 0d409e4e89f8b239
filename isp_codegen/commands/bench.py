"""`isp bench`: the closed loop's speed, compiled vs CasADi vs Python vs SciPy, side by side."""
from __future__ import annotations

import argparse
import json


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("bench", help="speed of the closed loop, side by side")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--repeats", type=int, default=5, help="median of N timings (default 5)")
    p.add_argument("--no-memory", action="store_true",
                   help="skip the 100 s and 1000 s runs that measure peak memory")
    p.add_argument("--scipy-budget", type=float, default=20.0,
                   help="wall time [s] SciPy's solve_ivp may take (default 20)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..studies.bench import run_bench

    figures = run_bench(repeats=max(1, args.repeats), with_memory=not args.no_memory,
                        scipy_budget_s=max(0.1, args.scipy_budget))
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    f = figures
    print(f"closed loop: afsmc on the full plant, boat motion, RK4 at h = {f['step_s']:g} s "
          f"(medians of {f['repeats']})")
    print(f"  compiled C         {f['compiled_steps_per_s']:12,.0f} steps/s   "
          f"{f['step_ops']} ops/step, {f['ns_per_op']:.2f} ns/op")
    print(f"  compiled, as composed {f['compiled_composed_steps_per_s']:9,.0f} steps/s   "
          f"({f['step_ops_composed']} ops; the rewrite gains {f['rewrite_speedup']:.2f}x)")
    print(f"  CasADi mapaccum    {f['casadi_steps_per_s']:12,.0f} steps/s   "
          f"(compiled is {f['compiled_vs_casadi']:.0f}x faster)")
    print(f"  Python RK4         {f['python_steps_per_s']:12,.0f} steps/s   "
          f"(compiled is {f['compiled_vs_python']:.0f}x faster; lambdify took "
          f"{f['python_setup_s']:.1f} s)")
    ivp = f["scipy"]
    done = "finished" if ivp["finished"] else \
        f"NOT finished: {ivp['simulated_s']:.3g} of {ivp['horizon_s']:g} s in {ivp['budget_s']:g} s"
    print(f"  SciPy solve_ivp    {ivp['equivalent_steps_per_s']:12,.0f} steps/s equivalent "
          f"({done}; compiled is {f['compiled_vs_scipy']:.0f}x faster)")
    if "batch_steps_per_s" in f:
        print(f"  batched, {f['batch_lanes']} runs at a time {f['batch_steps_per_s']:9,.0f} steps/s   "
              f"({f['batch_vs_single']:.2f}x one run at a time, "
              f"{f['batch_single_steps_per_s']:,.0f} steps/s, one core)")
        print(f"  batched, libm's sin/cos/tanh {f['batch_exact_steps_per_s']:9,.0f} steps/s   "
              f"({f['batch_exact_vs_single']:.2f}x; bit for bit the runs alone)")
        for gimbal, b in list(f.get("batch_by_gimbal", {}).items())[1:]:
            print(f"    on the {gimbal}: {b['batch_steps_per_s']:,.0f} steps/s batched, "
                  f"{b['batch_vs_single']:.2f}x ({b['batch_exact_vs_single']:.2f}x exact) "
                  f"one run at a time's {b['batch_single_steps_per_s']:,.0f}")
    if "end_to_end" in f:
        print("  simulate, whole runs (afsmc, 1 kHz log) against the bare loop on the same gimbal:")
        for gimbal, motions in f["end_to_end"].items():
            for name, e in motions.items():
                print(f"    {gimbal:17s} {name:5s} {e['steps_per_s']:12,.0f} steps/s   "
                      f"({e['vs_bare_loop']:.3f}x the bare loop's "
                      f"{e['bare_loop_steps_per_s']:,.0f} steps/s)")
    print(f"  compile: {f['compile_s_cold']:.2f} s cold, {f['compile_s_cached']:.3f} s from the cache")
    if "memory" in f:
        for name, m in f["memory"].items():
            print(f"  {name} run, 1 kHz log, fresh process: peak RSS {m['peak_rss_mb']:.0f} MB "
                  f"(log {m['log_mb']:.0f} MB), {m['wall_s']:.1f} s")
        print(f"  memory grows {f['rss_growth_per_log_mb']:.2f} MB per MB of log")
    if "agreement" in f:
        a = f["agreement"]
        print(f"  agreement after {a['steps']} steps: CasADi {a['casadi_vs_compiled']:.1e}, "
              f"Python {a['python_vs_compiled']:.1e}"
              + (f", SciPy q {a['scipy_vs_compiled']['q']:.1e}" if a["scipy_finished"] else ""))
    return 0
