"""`isp analyze`: the closed loop linearized at a stated operating point (see the contract)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..params import CONTROLLERS, PLANTS
from .controller_option import add_controller_argument
from .gimbal_option import add_gimbal_argument, gimbal_and_config


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "analyze", help="poles, stable step, margins and equivalent gains of the linearized loop")
    add_controller_argument(p, "one controller (default: afsmc, pid and smc)", default=None)
    p.add_argument("--plant", choices=tuple(PLANTS), default=None,
                   help="full (default) or simplified plant")
    p.add_argument("--config", type=Path, default=None, help="TOML file (see `isp config`)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--hardware", action="store_true",
                   help="also the margins with the config's [hardware] board in the loop: its "
                        "sample rate and computation delay, sensor lags and the controller's "
                        "filters")
    add_gimbal_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..analysis.report import analyze

    gimbal, config = gimbal_and_config(args)
    controllers = [args.controller] if args.controller else list(CONTROLLERS)
    analysis = analyze(controllers, config, args.plant, gimbal, hardware=args.hardware)
    if args.json:
        sys.stdout.write(json.dumps(analysis.to_json(), indent=2, allow_nan=False) + "\n")
    else:
        sys.stdout.write(analysis.to_table())
    return 0
