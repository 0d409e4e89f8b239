"""`isp isolation`: disturbance rejection against frequency, nonlinear beside linear.

``--out DIR`` writes isolation.json and isolation.png, both carrying the record of what
produced them (``isp isolation --from-record DIR/isolation.png`` reruns it)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import UserError
from ..files import write_text_atomic
from ..params import CONTROLLERS
from .controller_option import add_controller_argument
from .gimbal_option import DEFAULT_GIMBAL, add_gimbal_argument, gimbal_and_config

#: The flags that define the sweep (the record's), and their defaults.
RUN_FLAGS = {"controller": None, "config": None, "per_decade": None, "periods": None,
             "amplitude": None, "gimbal": DEFAULT_GIMBAL, "min_frequency": None,
             "max_frequency": None}


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "isolation", help="camera rate over base rate against frequency (sine sweeps, linear model)")
    add_controller_argument(p, "controllers to sweep (repeatable; default: afsmc, pid, smc)",
                            action="extend", nargs="+", default=None)
    p.add_argument("--config", type=Path, default=None, help="TOML file (see `isp config`)")
    p.add_argument("--per-decade", type=int, default=None,
                   help="frequencies per decade over the band (default 3)")
    p.add_argument("--min-frequency", type=float, default=None, metavar="HZ",
                   help="lowest frequency of the sweep [Hz] (default 0.05)")
    p.add_argument("--max-frequency", type=float, default=None, metavar="HZ",
                   help="highest frequency of the sweep [Hz] (default 50; below the step's "
                        "Nyquist frequency)")
    p.add_argument("--periods", type=int, default=None,
                   help="periods fitted at each frequency (default 2)")
    p.add_argument("--amplitude", type=float, default=None,
                   help="base rate amplitude [rad/s] (default 0.05)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", type=Path, default=None,
                   help="folder for isolation.json and isolation.png")
    p.add_argument("--from-record", type=Path, default=None, metavar="FILE",
                   help="rerun what FILE records (an isolation.json or isolation.png)")
    add_gimbal_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from types import SimpleNamespace

    from ..analysis import isolation
    from ..progress import Progress
    from ..results import record as records

    if args.from_record is not None:
        recorded = records.apply(args, "isolation", RUN_FLAGS)
    gimbal, config = gimbal_and_config(args)
    if args.from_record is not None:
        config = recorded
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
    low = args.min_frequency if args.min_frequency is not None else isolation.LOW_HZ
    high = args.max_frequency if args.max_frequency is not None else isolation.HIGH_HZ
    isolation.check_band(low, high, config.simulation.step)
    controllers = args.controller or list(CONTROLLERS)
    frequencies = isolation.default_frequencies(per_decade, low, high)
    arguments = {"controller": controllers, "per_decade": per_decade, "periods": periods,
                 "amplitude": amplitude, "gimbal": args.gimbal}
    # recorded only when given, so a record of the default band reads as before
    arguments.update({key: value for key, value in (("min_frequency", args.min_frequency),
                                                    ("max_frequency", args.max_frequency))
                      if value is not None})
    sweep = SimpleNamespace(describe=lambda: {
        "name": "sine sweep", "frequencies_hz": [float(f) for f in frequencies],
        "base_rate_amplitude_rad_s": amplitude, "periods": periods})
    record = records.build("isolation", arguments, config, sweep, args.config,
                           getattr(args, "record_source", None), gimbal)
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
        from ..results.plots import FigureOptions
        from .common import footer

        args.out.mkdir(parents=True, exist_ok=True)
        saved = json.dumps({**payload, "record": record}, indent=2, allow_nan=False) + "\n"
        options = FigureOptions(footer=footer(record), record=record)
        for path in (write_text_atomic(args.out / "isolation.json", saved),
                     plot_isolation(payload, args.out / "isolation.png", options)):
            print(f"wrote {path}", file=sys.stderr)
    for problem in payload.get("problems", []):   # figures not converged in the step
        print(f"isp: warning: {problem}", file=sys.stderr)
    sys.stdout.write(text if args.json else isolation.format_isolation(payload))
    return 0
