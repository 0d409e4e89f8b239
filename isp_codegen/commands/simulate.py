"""`isp simulate`: one closed-loop run, optionally written to .npz or .csv."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..params import CONTROLLERS, PLANTS
from ..progress import Progress
from ..run_spec import RunSpec
from ..simulate import fly
from .gimbal_option import add_gimbal_argument, gimbal_and_config


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="one closed-loop run of a controller")
    p.add_argument("--controller", required=True, choices=CONTROLLERS)
    p.add_argument("--motion", required=True, help="sine, boat or csv:PATH")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time [s] (default: the config's, 60 s)")
    p.add_argument("--step", type=float, default=None, help="RK4 step [s] (default 1e-4)")
    p.add_argument("--log-every", type=int, default=None, help="log every k-th step (default 10)")
    p.add_argument("--plant", choices=tuple(PLANTS), default=None,
                   help="full coupled dynamics (default) or the paper's simplified Eq. 12")
    p.add_argument("--controller-rate", type=float, default=None,
                   help="sample the controller at this rate [Hz] with zero-order hold "
                        "(default: the config's; 0 = continuous)")
    p.add_argument("--config", type=Path, default=None, help="TOML file (see `isp config`)")
    add_gimbal_argument(p)
    p.add_argument("--out", type=Path, default=None, help="write the run to FILE.npz or FILE.csv")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..motion import motion_from_spec  # numpy-heavy set-up only when a run is asked for

    gimbal, config = gimbal_and_config(args)
    motion = motion_from_spec(args.motion, config)
    spec = RunSpec.build(args.controller, config, duration=args.duration, step=args.step,
                         log_every=args.log_every, plant=args.plant,
                         controller_rate=args.controller_rate, motion=motion, gimbal=gimbal)
    duration = spec.duration
    if args.out is not None:  # refuse an unwritable output before the run, not after it
        if args.out.suffix.lower() not in (".npz", ".csv"):
            raise UserError(f"{args.out}: --out must end in .npz or .csv")
        if args.out.is_dir() or not args.out.parent.is_dir():
            raise UserError(f"{args.out}: --out must be a file in an existing folder")
    progress = Progress(f"simulate {args.controller}")
    try:
        result = fly(spec, motion, progress=progress)
    finally:
        progress.close()
    mae = np.mean(np.abs(result.e), axis=0)
    print(f"{args.controller} on {args.motion}, {duration:g} s, step {result.metadata['step_s']:g} s "
          f"({result.metadata['backend']}, {result.metadata['plant']} plant, gimbal {gimbal.name})")
    width = max(5, *(len(j) for j in result.joints))
    for k, joint in enumerate(result.joints):
        print(f"  {joint:{width}s}  MAE {mae[k]:.3e} rad   max |e| "
              f"{np.max(np.abs(result.e[:, k])):.3e} rad"
              f"   torque rms {np.sqrt(np.mean(result.tau[:, k] ** 2)):.3e} N m")
    if args.out is not None:
        result.save(args.out)
        print(f"wrote {args.out}", file=sys.stderr)
    return 0
