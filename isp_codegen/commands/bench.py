"""`isp bench`: the closed loop's speed, compiled vs CasADi vs Python, side by side."""
from __future__ import annotations

import argparse
import json

from ..bench import run_bench


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("bench", help="speed of the closed loop, side by side")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--repeats", type=int, default=3, help="best of N timings (default 3)")
    p.add_argument("--no-memory", action="store_true",
                   help="skip the 100 s run that measures peak memory")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    figures = run_bench(repeats=max(1, args.repeats), with_memory=not args.no_memory)
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    print("closed loop: afsmc on the full plant, RK4 at h = 1e-4 s")
    print(f"  compiled C      {figures['compiled_steps_per_s']:12,.0f} steps/s")
    print(f"  CasADi VM       {figures['casadi_steps_per_s']:12,.0f} steps/s   "
          f"(compiled is {figures['compiled_vs_casadi']:.0f}x faster)")
    print(f"  Python RK4      {figures['python_steps_per_s']:12,.0f} steps/s   "
          f"(compiled is {figures['compiled_vs_python']:.0f}x faster)")
    print(f"  100 s simulated: {figures['seconds_per_100s_simulated_compiled']:.2f} s in the C loop")
    print(f"  compile: {figures['compile_s_cold']:.2f} s cold, "
          f"{figures['compile_s_cached']:.3f} s from the cache")
    if "peak_rss_mb_100s" in figures:
        print(f"  100 s run in a fresh process: {figures['wall_s_100s']:.2f} s, "
              f"peak RSS {figures['peak_rss_mb_100s']:.0f} MB")
    return 0
