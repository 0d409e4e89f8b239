"""Golden closed-loop runs: short logged runs kept as CSV in tests/golden/.

`make golden` (python tests/golden_runs.py --refresh) rewrites them; nothing
else does. tests/test_golden.py flies the same runs and compares. smc is left
out on purpose: its sign(s) switches on the last bit of s, so a different libm
may flip one switch and move the trajectory by far more than rounding.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from isp_codegen.config import Config
from isp_codegen.loop.simulate import simulate
from isp_codegen.motion import motion_from_spec
from isp_codegen.params import AXES

GOLDEN_DIR = Path(__file__).resolve().parent / "golden"
#: (controller, motion, duration [s], log every k steps)
RUNS = (("afsmc", "sine", 2.0, 200), ("pid", "sine", 2.0, 200), ("afsmc", "boat", 2.0, 200))
COLUMNS = ("q", "dq", "q_ref", "tau")


def golden_path(controller: str, motion: str) -> Path:
    return GOLDEN_DIR / f"{controller}_{motion}.csv"


def fly(controller: str, motion: str, duration: float, log_every: int) -> np.ndarray:
    """The run as a table: t, then each of COLUMNS per axis."""
    config = Config()
    result = simulate(controller, motion_from_spec(motion, config), duration, config,
                      log_every=log_every)
    return np.column_stack([result.t] + [getattr(result, name) for name in COLUMNS])


def header() -> str:
    return ",".join(["t"] + [f"{name}_{axis}" for name in COLUMNS for axis in AXES])


def refresh() -> list[Path]:
    GOLDEN_DIR.mkdir(exist_ok=True)
    written = []
    for controller, motion, duration, log_every in RUNS:
        path = golden_path(controller, motion)
        np.savetxt(path, fly(controller, motion, duration, log_every), delimiter=",",
                   header=header(), comments="", fmt="%.17g")
        written.append(path)
    return written


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--refresh", action="store_true", required=True,
                        help="rewrite tests/golden/*.csv from the current code")
    parser.parse_args()
    for path in refresh():
        print(path)
