"""`isp gimbal`: a gimbal file from a CAD tool's URDF, and a gimbal as URDF.

``isp gimbal --from-urdf ROBOT.urdf [--chain BASE,LINK,...] --out G.toml`` writes the
starting gimbal file of the URDF's revolute chain (``gimbal.urdf``: the frames, the
sign of the products of inertia and which way is up are said there and in the file's
header); ``isp gimbal --to-urdf G.toml [--out ROBOT.urdf]`` writes a gimbal (a file or
a preset's name) as URDF, on stdout without ``--out``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import UserError


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("gimbal", help="a gimbal file from a URDF, or a gimbal as URDF")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--from-urdf", type=Path, metavar="ROBOT.urdf",
                      help="make a gimbal file of this URDF's revolute chain")
    what.add_argument("--to-urdf", metavar="GIMBAL", help="write this gimbal (a file or a "
                      "preset's name) as URDF")
    p.add_argument("--chain", default=None, metavar="BASE,LINK,...",
                   help="the URDF's links from the base outward (default: its one chain)")
    p.add_argument("--up", choices=("+z", "-z"), default="+z",
                   help="which way the URDF base's z points: +z up (ROS, the default) or -z "
                        "down (the gimbal file's B)")
    p.add_argument("--name", default=None, help="the gimbal's name (default: the robot's)")
    p.add_argument("--out", type=Path, default=None,
                   help="the file to write (required with --from-urdf; default stdout for "
                        "--to-urdf)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..files import write_text_atomic
    from ..gimbal import urdf

    if args.from_urdf is not None:
        if args.out is None:
            raise UserError("--from-urdf needs --out G.toml")
        if args.out.suffix.lower() != ".toml":
            raise UserError(f"{args.out}: --out must end in .toml (a gimbal file)")
        chain = [name.strip() for name in args.chain.split(",")] if args.chain else None
        gimbal = urdf.gimbal_from_urdf(args.from_urdf, chain=chain, name=args.name, up=args.up)
        write_text_atomic(args.out, urdf.gimbal_file_text(gimbal, args.from_urdf))
        print(f"wrote {args.out}: {gimbal.chain_text()} ({gimbal.stabilize})", file=sys.stderr)
        return 0
    if args.chain is not None or args.name is not None:
        raise UserError("--chain and --name belong to --from-urdf")
    from ..gimbal.gimbal_file import load_gimbal

    text = urdf.urdf_from_gimbal(load_gimbal(args.to_urdf), up=args.up)
    if args.out is None:
        sys.stdout.write(text)
    else:
        write_text_atomic(args.out, text)
        print(f"wrote {args.out}", file=sys.stderr)
    return 0
