"""`isp sensitivity`: the AFSMC-vs-PID comparison for other initial adaptive gains f0, sigma0."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import UserError
from .gimbal_option import add_gimbal_argument, gimbal_and_config


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "sensitivity", help="the afsmc-vs-pid comparison for other initial f0 and sigma0")
    p.add_argument("--motion", required=True, help="sine, boat or csv:PATH")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time [s] (default: the config's, 60 s)")
    p.add_argument("--config", type=Path, default=None, help="TOML file (see `isp config`)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_gimbal_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..analysis.sensitivity import format_sensitivity, sensitivity
    from ..motion import RatesMemo, motion_from_spec, require_duration

    gimbal, config = gimbal_and_config(args)
    duration = args.duration if args.duration is not None else config.simulation.duration
    if not duration > 0:
        raise UserError(f"--duration must be positive, got {duration:g}")
    motion = motion_from_spec(args.motion, config)
    require_duration(motion, duration)
    payload = sensitivity(RatesMemo(motion), duration, config,
                          progress=lambda label: print(f"sensitivity: {label} flown",
                                                       file=sys.stderr),
                          gimbal=gimbal)
    payload.update(motion=args.motion, duration_s=duration)
    if args.json:
        sys.stdout.write(json.dumps(payload, indent=2, allow_nan=False) + "\n")
    else:
        sys.stdout.write(format_sensitivity(payload, args.motion, duration))
    return 0
