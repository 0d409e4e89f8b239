"""The `isp` command line (see the contract).

Each sub-command lives in its own module with ``add_parser(subparsers)`` and
``run(args) -> int``. Bad input raises ``UserError``; it is printed as a single
``isp: error: ...`` line on stderr and the exit status is 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from .errors import UserError

#: Sub-command modules, in the order `isp --help` lists them.
COMMAND_MODULES = (
    "isp_codegen.commands.derive",
    "isp_codegen.commands.gimbals",
    "isp_codegen.commands.config",
    "isp_codegen.commands.simulate",
    "isp_codegen.commands.compare",
    "isp_codegen.commands.bench",
    "isp_codegen.commands.verify",
)


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit status 2."""

    def error(self, message: str):  # noqa: D102 - argparse's hook
        sys.stderr.write(f"isp: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="isp", description="Inertially stabilized platform toolchain.")
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module_name in COMMAND_MODULES:
        importlib.import_module(module_name).add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except UserError as exc:
        sys.stderr.write(f"isp: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("isp: interrupted\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
