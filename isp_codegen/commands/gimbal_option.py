"""The ``--gimbal NAME|FILE`` option that every command flying a gimbal shares."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..config import Config
    from ..gimbal.gimbal_model import GimbalModel

#: What ``--gimbal`` flies when not given: the paper's gimbal, through the general route.
DEFAULT_GIMBAL = "paper"


def add_gimbal_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--gimbal", default=DEFAULT_GIMBAL, metavar="NAME|FILE",
        help="a preset (`isp gimbals`) or a gimbal file (derived on first use); "
             f"default {DEFAULT_GIMBAL}. Tables, plots, CSV columns and JSON keys are "
             "labelled by its joints' names")


def gimbal_and_config(args: argparse.Namespace) -> tuple[GimbalModel, Config]:
    """The gimbal ``--gimbal`` names and ``--config`` loaded for its joints."""
    from ..config import load_config
    from ..gimbal.gimbal_model import gimbal_model

    model = gimbal_model(args.gimbal)
    config_path: Path | None = getattr(args, "config", None)
    return model, load_config(config_path, gimbal=model)
