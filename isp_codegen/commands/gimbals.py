"""`isp gimbals`: the gimbal presets shipped with the package, one line each.

Each line: the preset's name (what ``--gimbal NAME`` and
``model.load(..., gimbal=NAME)`` take), its chain from the base outward with each
joint's axis, what it stabilizes, and its description. ``--path`` adds the file,
a starting point for your own gimbal file.
"""
from __future__ import annotations

import argparse

from ..gimbal.gimbal_file import PRESET_DIR, preset_names, read_preset


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("gimbals", help="list the gimbal presets, one line each")
    p.add_argument("--path", action="store_true", help="also print each preset's TOML file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    gimbals = [read_preset(name) for name in preset_names()]
    name_width = max(len(g.name) for g in gimbals)
    chain_width = max(len(g.chain_text()) for g in gimbals)
    for g in gimbals:
        line = f"{g.name:<{name_width}}  {g.chain_text():<{chain_width}}  {g.stabilize:<9}  {g.description}"
        if args.path:
            line += f"  [{PRESET_DIR / (g.name + '.toml')}]"
        print(line.rstrip())
    return 0
