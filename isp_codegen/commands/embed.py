"""`isp embed`: copy one controller's standalone C (isp_<ctrl>.h, isp_<ctrl>.c) into a folder.

The files are the ones `isp derive` wrote into generated/embedded/; copying needs
neither SymPy nor CasADi. How to drop them into firmware: the README, "On your board".
"""
from __future__ import annotations

import argparse
from pathlib import Path

from ..embedded import CONTROLLERS, copy_sources


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "embed", help="write a controller's standalone C99 (isp_<ctrl>.h/.c) into a folder")
    p.add_argument("--controller", required=True, choices=CONTROLLERS)
    p.add_argument("--out", required=True, type=Path, help="folder to write into")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    for path in copy_sources(args.controller, args.out):
        print(path)
    return 0
