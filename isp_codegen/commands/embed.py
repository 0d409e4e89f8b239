"""`isp embed`: write one controller's standalone C (isp_<ctrl>.h, isp_<ctrl>.c) for a gimbal.

The files are the gimbal's (``--gimbal``, default the paper's): its joints, named in
the header, its line-of-sight rates and its default gains. A preset's were written by
`isp derive` into generated/gimbals/<preset>/embedded/ (copying needs neither SymPy
nor CasADi); a gimbal file's are derived on first use into the cache. With
``--config``, ``default_params`` fills the config's gains, sample period and torque
limit instead. How to drop them into firmware: the README, "On your board".
"""
from __future__ import annotations

import argparse
from pathlib import Path

from ..board.embedded import copy_sources
from .controller_option import add_controller_argument
from .gimbal_option import add_gimbal_argument, gimbal_and_config


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "embed", help="write a controller's standalone C99 (isp_<ctrl>.h/.c) for a gimbal into "
                      "a folder")
    add_controller_argument(p, "the controller to write", required=True)
    add_gimbal_argument(p)
    p.add_argument("--config", type=Path, default=None,
                   help="TOML config whose gains ([<controller>]), sample period ([hardware] "
                        "sample_rate, else [simulation] controller_rate, else step) and "
                        "[simulation] torque_limit become the defaults of default_params")
    p.add_argument("--out", required=True, type=Path, help="folder to write into")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..controllers import controller_info

    gimbal, config = gimbal_and_config(args)
    if controller_info(args.controller).written:  # a law written in Python: its C printed now
        from ..board.law_c import copy_law_sources

        copy = copy_law_sources
    else:
        copy = copy_sources
    written = copy(args.controller, args.out, gimbal,
                   config if args.config is not None else None, str(args.config))
    for path in written:
        print(path)
    return 0
