"""Run a tutorial script (jupytext's percent format) cell by cell into a MyST page.

A tutorial is a plain Python script: ``# %% [markdown]`` cells are prose (each line's
leading ``# `` removed), ``# %%`` cells are code, run in order in one namespace with the
tutorial's own folder as the working directory, their printed output kept. A Markdown
image whose path is relative (``![tracking error](out/tracking_error.png)``) names a file
the cells before it wrote in that folder: the page shows it from there. A cell that raises
stops the run with the tutorial's name and the cell's number (the docs build and the test
suite fail on it). ``python tutorials/NAME.py`` runs the same code without the page.
"""
from __future__ import annotations

import contextlib
import io
import os
import re
import shutil
from pathlib import Path

_CELL = re.compile(r"^# %%(.*)$")
_IMAGE = re.compile(r"!\[([^\]]*)\]\((?!https?:|/)([^)]+)\)")


def cells(text: str) -> list[tuple[str, str]]:
    """The script's cells, each ("markdown" | "code", its text), in order."""
    out: list[tuple[str, list[str]]] = []
    kind, lines = "code", []
    for line in text.splitlines():
        m = _CELL.match(line)
        if m:
            if any(s.strip() for s in lines):
                out.append((kind, lines))
            kind, lines = ("markdown" if "[markdown]" in m.group(1) else "code"), []
            continue
        lines.append(line)
    if any(s.strip() for s in lines):
        out.append((kind, lines))
    result = []
    for kind, body in out:
        if kind == "markdown":
            body = [s[2:] if s.startswith("# ") else s.lstrip("#") for s in body]
        result.append((kind, "\n".join(body).strip("\n")))
    return result


def run_tutorial(script: Path, workdir: Path) -> list[tuple[str, str, str]]:
    """Run ``script`` in ``workdir`` (emptied first, as a new user's folder): its cells,
    each (kind, text, output)."""
    if workdir.exists():
        shutil.rmtree(workdir)
    workdir.mkdir(parents=True)
    script = script.resolve()
    namespace = {"__name__": "__main__", "__file__": str(script)}
    results = []
    previous = Path.cwd()
    os.chdir(workdir)
    try:
        for number, (kind, text) in enumerate(cells(script.read_text(encoding="utf-8")), 1):
            if kind == "markdown":
                results.append((kind, text, ""))
                continue
            buffer = io.StringIO()
            try:
                with contextlib.redirect_stdout(buffer):
                    exec(compile(text, f"{script.name} (cell {number})", "exec"), namespace)
            except Exception as exc:
                raise RuntimeError(f"{script.name}: cell {number} failed: {exc}\n"
                                   f"{buffer.getvalue()}") from exc
            results.append((kind, text, buffer.getvalue()))
    finally:
        os.chdir(previous)
    return results


def render_tutorial(script: Path, workdir: Path, page_dir: Path) -> str:
    """Run ``script`` in ``workdir`` and return its page (MyST Markdown) for ``page_dir``."""
    rel = os.path.relpath(workdir, page_dir)
    parts = []
    for kind, text, output in run_tutorial(script, workdir):
        if kind == "markdown":
            parts.append(_IMAGE.sub(lambda m: f"![{m.group(1)}]({rel}/{m.group(2)})", text))
            for m in _IMAGE.finditer(text):
                if not (workdir / m.group(2)).is_file():
                    raise RuntimeError(f"{script.name}: figure {m.group(2)} was not written")
            continue
        parts.append(f"```python\n{text}\n```")
        if output.strip():
            parts.append(f"```text\n{output.rstrip()}\n```")
    source = f"*This page is the output of `docs/tutorials/{script.name}`, run when the site " \
             f"was built; `python docs/tutorials/{script.name}` runs the same code.*"
    body = "\n\n".join(parts)
    first, _, rest = body.partition("\n")
    return f"{first}\n\n{source}\n{rest}\n"
