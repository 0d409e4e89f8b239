"""`isp derive`: regenerate generated/ from the SymPy derivation (needs SymPy)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import UserError
from ..files import ensure_folder
from ..model import generated_dir


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("derive", help="regenerate generated/ from derive/ (needs SymPy)")
    p.add_argument("--out", type=Path, default=None,
                   help="folder to write into (default: the package's generated/)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--check", action="store_true",
                       help="regenerate into a temporary folder and diff; exit 1 when stale")
    group.add_argument("--if-stale", action="store_true",
                       help="regenerate only when derive/ or the tool versions changed")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    try:
        # Build time only: the derivation needs SymPy, run time never does.
        from ..derive import export
    except ImportError as exc:
        raise UserError(f"`isp derive` needs SymPy ({exc}); install with `pip install sympy==1.14.0`")
    folder = ensure_folder(args.out) if args.out is not None else generated_dir()
    if args.check:
        diff = export.diff_generated(folder)
        if diff:
            sys.stdout.write(diff)
            sys.stderr.write(f"isp: {folder} is stale; run `make derive`\n")
            return 1
        print(f"{folder} is fresh")
        return 0
    if args.if_stale and export.is_fresh(folder):
        print(f"{folder} is up to date (stamp {export.source_stamp()[:12]})")
        return 0
    for path in export.write_generated(folder):
        print(path)
    return 0
