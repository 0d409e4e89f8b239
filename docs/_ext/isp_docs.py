"""The pages written at build time, from the tool itself (a Sphinx extension).

- ``_generated/cli.md``: the command-line reference, from the argparse parsers that
  ``isp`` runs (``isp_codegen.cli.build_parser``): every command, flag, metavar, default
  and help line, so that no flag lacks a page and none is documented that the tool does
  not have.
- ``configuration.md`` is not written here: it is ``isp config --reference``'s output,
  committed; the build warns (an error under -W) when it is not what the settings
  declare today.
- ``_generated/tutorials/NAME.md``: each tutorial script (``tutorials/NAME.py``, jupytext's
  percent format) run cell by cell by ``tutorial_runner``, with its printed output and its
  figures.
"""
from __future__ import annotations

import argparse
import os
import re
from pathlib import Path

from sphinx.util import logging

from isp_codegen.cli import COMMANDS, build_parser

logger = logging.getLogger(__name__)

GENERATED = "_generated"


def _flag_line(action: argparse.Action) -> str:
    """The flag as `isp CMD --help` shows it: its names and metavar."""
    if not action.option_strings:
        return f"`{action.metavar or action.dest}`"
    if action.nargs == 0:
        return ", ".join(f"`{o}`" for o in action.option_strings)
    metavar = action.metavar or action.dest.upper()
    if isinstance(metavar, tuple):
        metavar = " ".join(metavar)
    elif action.nargs == "?":
        metavar = f"[{metavar}]"
    elif isinstance(action.nargs, int) and action.nargs > 1:
        metavar = " ".join([metavar] * action.nargs)
    return ", ".join(f"`{o} {metavar}`" for o in action.option_strings)


def _cell(text) -> str:
    """``text`` as one table cell: its pipes escaped (in code spans too, as a table's cell
    needs), Markdown's other marks escaped outside code spans, on one line."""
    parts = str(text).replace("\n", " ").split("`")
    for i in range(0, len(parts), 2):  # outside code spans
        parts[i] = re.sub(r"([\\*_<>\[\]$])", r"\\\1", parts[i])
    return "`".join(parts).replace("|", "\\|")


def cli_markdown() -> str:
    """The command-line reference, one section per command in `isp --help`'s order."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    lines = ["# Command-line reference", "",
             "Written at build time from the parsers `isp` itself runs "
             "(`isp_codegen/cli.py`'s `COMMANDS`, each module's `add_parser`): what `isp CMD "
             "--help` prints, as a table. Every command exits 0 on success, 1 when a run "
             "diverged, a check failed or a requirement was not met (where the command has "
             "them), and 2 on bad input, with one `isp: error: ...` line.", ""]
    for name, _module, help_line in COMMANDS:
        lines += [f"- [`isp {name}`](#isp-{name}): {_cell(help_line)}"]
    lines.append("")
    for name, _module, help_line in COMMANDS:
        cmd = sub.choices[name]
        usage = cmd.format_usage().replace("usage: ", "").strip()
        lines += [f"(isp-{name})=", f"## `isp {name}`", "", _cell(help_line[0].upper() + help_line[1:]) + ".",
                  "", "```text", usage, "```", ""]
        rows = [a for a in cmd._actions if not isinstance(a, argparse._HelpAction)]
        if rows:
            lines += ["| argument | default | help |", "|---|---|---|"]
            for action in rows:
                default = action.default
                shown = "" if default in (None, False, argparse.SUPPRESS) else f"`{default}`"
                text = action.help or ""
                if action.choices and not isinstance(action, argparse._SubParsersAction):
                    text += f" (one of: {', '.join(str(c) for c in action.choices)})"
                lines.append(f"| {_cell(_flag_line(action))} | {_cell(shown)} | {_cell(text)} |")
            lines.append("")
    return "\n".join(lines) + "\n"


def _write_if_changed(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def check_configuration_reference(src: Path) -> None:
    """``configuration.md`` is ``isp config --reference``'s output, committed so that it
    reads on its own: the site shows it only as the settings declare it today."""
    from isp_codegen.config_toml import reference_markdown

    page = src / "configuration.md"
    if page.read_text(encoding="utf-8") != reference_markdown():
        logger.warning("docs/configuration.md is stale: run `isp config --reference --out "
                       "docs/configuration.md`")


def write_pages(app) -> None:
    src = Path(app.srcdir)
    _write_if_changed(src / GENERATED / "cli.md", cli_markdown())
    check_configuration_reference(src)
    if os.environ.get("ISP_DOCS_SKIP_TUTORIALS"):
        return
    from tutorial_runner import render_tutorial

    for script in sorted((src / "tutorials").glob("*.py")):
        page = src / GENERATED / "tutorials" / f"{script.stem}.md"
        figures = page.parent / script.stem
        _write_if_changed(page, render_tutorial(script, figures, page.parent))


def setup(app):
    app.connect("builder-inited", write_pages)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
