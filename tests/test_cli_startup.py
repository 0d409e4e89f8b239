"""The command line starts at once: `isp --help`, `isp gimbals` and `isp config` import
none of the heavy libraries; each command imports what it needs when it runs.

Checked by what a fresh interpreter has in ``sys.modules`` after the command, never by
timing it (`isp --help` takes about 0.05 s of CPU here: docs/guide/sweeps.md, "Speed").
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from isp_codegen import cli

#: Libraries that take a tenth of a second or more to import, each needed by some
#: commands only (CasADi by every run, SciPy and python-control by the analyses,
#: Matplotlib by the figures, SymPy by the derivation, Dask by the sweep).
HEAVY = ("scipy", "casadi", "matplotlib", "sympy", "dask", "distributed", "control")

_PROBE = """
import contextlib, io, json, sys
from isp_codegen import cli
with contextlib.redirect_stdout(io.StringIO()):
    try:
        status = cli.main({argv!r})
    except SystemExit as stop:
        status = stop.code
heavy = {heavy!r}
print(json.dumps({{"status": status, "heavy": sorted(
    name for name in sys.modules if name.split(".")[0] in heavy)}}))
"""


def _imports_of(argv: list[str]) -> dict:
    code = _PROBE.format(argv=argv, heavy=HEAVY)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("argv", [["--help"], ["gimbals"], ["config"], ["config", "--reference"]])
def test_the_light_commands_import_no_heavy_library(argv):
    seen = _imports_of(argv)
    assert seen["status"] == 0
    assert seen["heavy"] == [], f"isp {' '.join(argv)} imported {seen['heavy'][:8]}"


def test_a_command_that_runs_the_loop_still_imports_what_it_needs():
    """The probe sees imports at all: `isp simulate --help` builds simulate's parser, and
    `isp bench --help` too, neither runs; a command's run imports CasADi (here analyze,
    which linearizes the loop, imports python-control as it runs)."""
    assert _imports_of(["simulate", "--help"])["status"] == 0
    ran = _imports_of(["analyze", "--controller", "pid", "--json"])
    assert ran["status"] == 0
    assert "casadi" in ran["heavy"] and "control" in ran["heavy"]


def _subcommands(parser):
    action = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return action


def test_the_listing_is_what_the_modules_give():
    """`isp --help` lists each command by the registry's name and help line, without its
    module: both must be what the module's own add_parser says, in the same order."""
    built = _subcommands(cli.build_parser())
    listed = _subcommands(cli.build_parser(()))
    own = [(a.dest, a.help) for a in built._choices_actions]
    assert own == [(a.dest, a.help) for a in listed._choices_actions]
    assert own == [(name, help_line) for name, _, help_line in cli.COMMANDS]


def test_only_the_command_that_runs_is_built_by_its_module():
    parser = cli.build_parser(("simulate",))
    args = parser.parse_args(["simulate", "--controller", "pid", "--duration", "0.1"])
    assert args.controller == "pid" and args.duration == 0.1 and callable(args.run)
    # Another command is only listed: it takes no arguments of its own.
    with pytest.raises(SystemExit):
        parser.parse_args(["bench", "--json"])
    assert cli._command_named(["simulate", "--help"]) == ("simulate",)
    assert cli._command_named(["--help"]) == () and cli._command_named([]) == ()


def test_isp_config_prints_the_paper_presets_defaults_without_its_model(capsys):
    """`isp config` takes the paper's defaults from the config alone: the same text as
    through the paper preset's model, which `--gimbal paper` would load."""
    from isp_codegen.config import load_config
    from isp_codegen.config_toml import default_toml
    from isp_codegen.gimbal.gimbal_model import gimbal_model

    assert cli.main(["config"]) == 0
    through_model = default_toml(load_config(None, gimbal=gimbal_model("paper")), None)
    assert capsys.readouterr().out == through_model
