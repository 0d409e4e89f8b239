"""`isp config`: print the default configuration as a TOML file to start from.

``--gimbal G`` prints it for a gimbal other than the paper's: the per-joint
vectors sized by its joints and their defaults by the rule of
``isp_codegen.gimbal.gimbal_model`` (the paper's Table 3 row of the joint on the same
axis letter, scaled by the ratio of effective inertias), the ratios in a comment;
no [gimbal] section (its bodies are in its file).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..config import load_config
from ..config_toml import default_toml, reference_markdown
from ..files import ensure_folder, write_text_atomic
from .gimbal_option import DEFAULT_GIMBAL, add_gimbal_argument, gimbal_and_config


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("config", help="print the default configuration (TOML) to start from")
    p.add_argument("--out", type=Path, default=None,
                   help="write the file here instead of printing it")
    p.add_argument("--config", type=Path, default=None,
                   help="print this file's settings, defaults filled in, instead of the defaults")
    p.add_argument("--reference", action="store_true",
                   help="print the configuration reference (Markdown: every key's default, "
                        "unit, limit and description), as docs/configuration.md holds it")
    add_gimbal_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.reference:
        text = reference_markdown()
    elif args.gimbal == DEFAULT_GIMBAL:
        # The paper's preset (a preset's name is never read as a file): its defaults are
        # the config's own, and need no gimbal model (nor CasADi, which it loads).
        text = default_toml(load_config(args.config))
    else:
        gimbal, config = gimbal_and_config(args)
        text = default_toml(config, None if gimbal.is_paper else gimbal)
    if args.out is None:
        sys.stdout.write(text)
        return 0
    ensure_folder(args.out.parent)
    write_text_atomic(args.out, text)
    print(args.out)
    return 0
