"""`isp isolation`: disturbance rejection against frequency, nonlinear beside linear."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import UserError
from ..files import write_text_atomic
from ..params import CONTROLLERS
from .gimbal_option import add_gimbal_argument, gimbal_and_config


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "isolation", help="camera rate over base rate against frequency (sine sweeps, linear model)")
    p.add_argument("--controller", choices=CONTROLLERS, action="append", default=None,
                   help="a controller to sweep (repeatable; default: all)")
    p.add_argument("--config", type=Path, default=None, help="TOML file (see `isp config`)")
    p.add_argument("--per-decade", type=int, default=None,
                   help="frequencies per decade from 0.05 to 50 Hz (default 3)")
    p.add_argument("--periods", type=int, default=None,
                   help="periods fitted at each frequency (default 2)")
    p.add_argument("--amplitude", type=float, default=None,
                   help="base rate amplitude [rad/s] (default 0.05)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", type=Path, default=None,
                   help="folder for isolation.json and isolation.png")
    add_gimbal_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..analysis import isolation
    from ..progress import Progress

    gimbal, config = gimbal_and_config(args)
    per_decade = args.per_decade if args.per_decade is not None else isolation.PER_DECADE
    periods = args.periods if args.periods is not None else isolation.PERIODS
    amplitude = args.amplitude if args.amplitude is not None else isolation.AMPLITUDE
    if per_decade < 1:
        raise UserError(f"--per-decade must be at least 1, got {per_decade}")
    if periods < 1:
        raise UserError(f"--periods must be at least 1, got {periods}")
    if not 0 < amplitude < 10:
        raise UserError(f"--amplitude must be in (0, 10) rad/s, got {amplitude:g}")
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        raise UserError(f"{args.out}: --out must be a folder, and this is a file")
    controllers = args.controller or list(CONTROLLERS)
    frequencies = isolation.default_frequencies(per_decade)
    progress = Progress("isolation")
    try:
        payload = isolation.isolation_payload(
            controllers, config, frequencies, amplitude, periods,
            progress=lambda what: progress.note(f"isolation: {what} swept"), gimbal=gimbal)
    finally:
        progress.close()
    text = json.dumps(payload, indent=2, allow_nan=False) + "\n"
    if args.out is not None:
        from ..analysis.figures import plot_isolation

        args.out.mkdir(parents=True, exist_ok=True)
        for path in (write_text_atomic(args.out / "isolation.json", text),
                     plot_isolation(payload, args.out / "isolation.png")):
            print(f"wrote {path}", file=sys.stderr)
    sys.stdout.write(text if args.json else isolation.format_isolation(payload))
    return 0
