"""Mutation testing of chosen modules with cosmic-ray: `make mutation`.

Reads ``[tool.isp-mutation]`` in pyproject.toml: the operators left out, the seed,
and for each module its path, the fast tests that cover it and how many of its
mutants to sample. For each module it lets cosmic-ray list every mutant, keeps a
seeded sample of them, applies each in place and runs the module's tests
(``-x -m "not slow"``); a mutant the tests fail on (or time out on) is killed.

A module of the derivation (``derive = true``) is not tested against the committed
generated/: that would be stale under any mutant, and the freshness test alone would
kill it. Its tests run through ``--fresh-derivation``, which derives the mutant into a
copy of generated/ and points ``ISP_CODEGEN_GENERATED`` at it, so that the numeric
tests (the NumPy model, the laws, the closed loop) judge what the mutant derives.

Mutants listed under ``[[tool.isp-mutation.equivalent]]`` (module, operator, the
source line they change and that line mutated, with the reason) count as neither
killed nor surviving; so does a mutant of the derivation that derives every generated
file unchanged (source stamps aside), which is checked before its tests run.
The report (kill rate per module and overall, every survivor with its diff) is
printed and written to build/mutation/report.txt; the sessions (cosmic-ray's
SQLite work databases, readable with ``cr-report``) are kept beside it.

Not part of CI: a campaign takes a few tens of minutes on two cores, and runs
niced. Every mutated file is restored when a mutant's test run ends, and once more
when the campaign ends (also on Ctrl-C or SIGTERM).
"""
from __future__ import annotations

import argparse
import os
import random
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
OUT_DIR = ROOT / "build" / "mutation"
#: pytest options of every mutant's run: stop at the first failure, fast tests only.
PYTEST_OPTIONS = ["-x", "-q", "-m", "not slow", "-p", "no:cacheprovider"]


@dataclass(frozen=True)
class Module:
    path: str
    tests: tuple[str, ...]
    sample: int
    derive: bool


@dataclass(frozen=True)
class Equivalent:
    path: str
    operator: str
    line: str     # the source line the mutant changes, stripped
    mutant: str   # that line as the mutant has it, stripped
    reason: str


#: What ``--fresh-derivation`` prints when a mutant derives the committed files again.
UNCHANGED = "mutation: the mutant derives generated/ unchanged"
UNCHANGED_REASON = ("derives the same generated files as the committed ones (only the "
                    "source stamp differs): no test of the results can tell it apart")


def load_settings() -> dict:
    with open(ROOT / "pyproject.toml", "rb") as handle:
        return tomllib.load(handle)["tool"]["isp-mutation"]


def modules_of(settings: dict) -> list[Module]:
    return [Module(m["path"], tuple(m["tests"]), int(m["sample"]), bool(m.get("derive", False)))
            for m in settings["module"]]


def equivalents_of(settings: dict) -> list[Equivalent]:
    return [Equivalent(e["path"], e["operator"], e["line"].strip(), e["mutant"].strip(),
                       e["reason"]) for e in settings.get("equivalent", [])]


def test_command(module: Module) -> str:
    """The shell command cosmic-ray runs for each mutant of ``module``."""
    python = shlex.quote(sys.executable)
    tests = " ".join(shlex.quote(t) for t in module.tests)
    if module.derive:
        return f"{python} {shlex.quote(str(Path(__file__).resolve()))} --fresh-derivation {tests}"
    options = " ".join(shlex.quote(o) for o in PYTEST_OPTIONS)
    return f"{python} -m pytest {options} {tests}"


# -- the fresh derivation of one mutant ---------------------------------------------------

def fresh_derivation(tests: list[str]) -> int:
    """Derive into a copy of generated/ and run ``tests`` against it; pytest's status."""
    from isp_codegen.model import generated_dir

    committed = generated_dir()
    with tempfile.TemporaryDirectory(prefix="isp-mutant-") as tmp:
        fresh = Path(tmp) / "generated"
        shutil.copytree(committed, fresh, ignore=shutil.ignore_patterns("__pycache__"))
        # What derive/ writes for the paper's gimbal (export._write_all without the
        # cross-check report, which its own tests derive in memory).
        code = ("import sys; from pathlib import Path\n"
                "from isp_codegen.derive import export\n"
                "from isp_codegen.derive.embedded import EMBEDDED_DIR, write_embedded\n"
                "from isp_codegen.derive.functions import derive_all\n"
                "folder = Path(sys.argv[1]); functions = export.casadi_functions()\n"
                "export._write_functions_json(folder, functions)\n"
                "export._write_c(folder, functions)\n"
                "export._write_equations(folder)\n"
                "d = derive_all()\n"
                "write_embedded(folder / EMBEDDED_DIR, d.los.dq, d.chain.syms.q, d.chain.syms.w)\n")
        derived = subprocess.run([sys.executable, "-c", code, str(fresh)])
        if derived.returncode != 0:
            return 1   # the mutant breaks the derivation: `make derive` fails, killed
        if _same_derivation(committed, fresh):
            print(UNCHANGED)
            return 0
        env = dict(os.environ, ISP_CODEGEN_GENERATED=str(fresh))
        return subprocess.run([sys.executable, "-m", "pytest", *PYTEST_OPTIONS, *tests],
                              env=env, cwd=ROOT).returncode


def _same_derivation(committed: Path, fresh: Path) -> bool:
    """Whether every file of ``fresh`` equals its committed one, source stamps aside."""
    import json

    stamps = [json.loads((folder / "functions.json").read_text())["stamp"]
              for folder in (committed, fresh)]
    for path in fresh.rglob("*"):
        if path.is_dir() or "__pycache__" in path.parts:
            continue
        old = committed / path.relative_to(fresh)
        if not old.exists():
            return False
        texts = [p.read_text() for p in (old, path)]
        for stamp in stamps:
            texts = [t.replace(stamp, "STAMP") for t in texts]
        if texts[0] != texts[1]:
            return False
    return True


# -- one module's session -------------------------------------------------------------------

def _line_of(path: Path, line: int) -> str:
    lines = path.read_text().splitlines()
    return lines[line - 1].strip() if 0 < line <= len(lines) else ""


def _excluded(operator: str, patterns: list[str]) -> bool:
    name = operator.split("/")[-1]
    return any(p in name for p in patterns)


def session_path(module: Module, session_dir: Path) -> Path:
    """Where a module's cosmic-ray work database goes."""
    return session_dir / (module.path.replace("/", "_").removesuffix(".py") + ".sqlite")


def run_module(module: Module, settings: dict, equivalents: list[Equivalent],
               session_dir: Path) -> dict:
    """Sample, run and summarize the mutants of one module."""
    from cosmic_ray.commands import execute, init
    from cosmic_ray.config import ConfigDict
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    session = session_path(module, session_dir)
    session.unlink(missing_ok=True)
    config = ConfigDict({
        "module-path": module.path,
        "timeout": float(settings["timeout"]),
        "test-command": test_command(module),
        "distributor": ConfigDict({"name": "local"}),
    })
    with use_db(str(session), WorkDB.Mode.create) as db:
        init([Path(module.path)], db, {})
        items = sorted(db.work_items, key=lambda w: (w.mutations[0].start_pos,
                                                     w.mutations[0].operator_name,
                                                     w.mutations[0].occurrence))
        eligible = [w for w in items
                    if not _excluded(w.mutations[0].operator_name, settings["exclude-operators"])]
        rng = random.Random(f"{settings['seed']}:{module.path}")
        chosen = rng.sample(eligible, min(module.sample, len(eligible)))
        chosen_ids = {w.job_id for w in chosen}
        db.set_multiple_results([w.job_id for w in items if w.job_id not in chosen_ids],
                                WorkResult(worker_outcome=WorkerOutcome.SKIPPED))
        print(f"{module.path}: {len(items)} mutants, {len(eligible)} of the chosen operators, "
              f"running {len(chosen)}", flush=True)
        start = time.monotonic()
        execute(db, config)
        elapsed = time.monotonic() - start
    return summarize(module, settings, equivalents, session, elapsed)


def summarize(module: Module, settings: dict, equivalents: list[Equivalent], session: Path,
              seconds: float | None = None) -> dict | None:
    """Kill counts, survivors and equivalents of one module's session, from its work
    database: every mutant that ran (a campaign stopped inside a module counts those
    it finished); None when the session holds none."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkerOutcome

    if not session.exists():
        return None
    source = ROOT / module.path
    with use_db(str(session), WorkDB.Mode.open) as db:
        items = list(db.work_items)
        results = {job_id: result for job_id, result in db.results}
    ran = [w for w in items if w.job_id in results
           and results[w.job_id].worker_outcome != WorkerOutcome.SKIPPED]
    if not ran:
        return None
    eligible = [w for w in items
                if not _excluded(w.mutations[0].operator_name, settings["exclude-operators"])]
    summary = {"path": module.path, "total": len(items), "eligible": len(eligible),
               "run": len(ran), "killed": 0, "survived": [], "equivalent": [],
               "incompetent": 0, "seconds": seconds}
    for item in ran:
        result, spec = results[item.job_id], item.mutations[0]
        # The line as the mutant found it (its diff's), not as the source reads now.
        line = _removed_line(result.diff) or _line_of(source, spec.start_pos[0])
        operator = spec.operator_name.split("/")[-1]
        if result.worker_outcome != WorkerOutcome.NORMAL or result.test_outcome is None:
            summary["incompetent"] += 1
            continue
        if result.is_killed:
            summary["killed"] += 1
            continue
        mutant = _mutated_line(result.diff)
        match = next((e for e in equivalents if e.path == module.path and e.operator == operator
                      and e.line == line and e.mutant == mutant), None)
        reason = match.reason if match else None
        if reason is None and UNCHANGED in (result.output or ""):
            reason = UNCHANGED_REASON
        entry = {"line": spec.start_pos[0], "operator": operator, "diff": _short_diff(result.diff),
                 "reason": reason}
        summary["equivalent" if reason else "survived"].append(entry)
    return summary


def _removed_line(diff: str | None) -> str:
    removed = [ln[1:] for ln in (diff or "").splitlines()
               if ln.startswith("-") and not ln.startswith("---")]
    return removed[0].strip() if removed else ""


def _mutated_line(diff: str | None) -> str:
    added = [ln[1:] for ln in (diff or "").splitlines()
             if ln.startswith("+") and not ln.startswith("+++")]
    return added[0].strip() if added else ""


def _short_diff(diff: str | None) -> str:
    lines = [ln for ln in (diff or "").splitlines()
             if ln[:1] in "+-" and not ln.startswith(("+++", "---"))]
    return " / ".join(ln.strip() for ln in lines)


# -- the report -----------------------------------------------------------------------------

def report(summaries: list[dict]) -> str:
    out = ["Mutation testing (cosmic-ray): killed / (run - equivalent - incompetent)", ""]
    killed = counted = 0
    for s in summaries:
        n = s["run"] - len(s["equivalent"]) - s["incompetent"]
        killed, counted = killed + s["killed"], counted + n
        rate = f"{100 * s['killed'] / n:5.1f} %" if n else "    - "
        out.append(f"  {s['path']:<36} {s['killed']:3d} / {n:3d}  {rate}   "
                   f"(sampled {s['run']} of {s['eligible']}; {len(s['equivalent'])} equivalent, "
                   f"{s['incompetent']} incompetent; "
                   + ("-" if s["seconds"] is None else f"{s['seconds']:.0f} s") + ")")
    total = f"{100 * killed / counted:.1f} %" if counted else "-"
    out += ["", f"Kill rate: {killed} / {counted} = {total} of the non-equivalent mutants", ""]
    survivors = [(s["path"], e) for s in summaries for e in s["survived"]]
    out.append(f"Surviving mutants ({len(survivors)}):" if survivors else "No surviving mutants.")
    out += [f"  {path}:{e['line']} {e['operator']}: {e['diff']}" for path, e in survivors]
    equivalent = [(s["path"], e) for s in summaries for e in s["equivalent"]]
    if equivalent:
        out.append(f"Equivalent mutants ({len(equivalent)}), not counted:")
        out += [f"  {path}:{e['line']} {e['operator']}: {e['diff']}\n      {e['reason']}"
                for path, e in equivalent]
    return "\n".join(out) + "\n"


def baseline(modules: list[Module]) -> None:
    """Each module's tests must pass unmutated, or every mutant would count as killed.

    One pytest run over every listed test (and one fresh derivation), rather than one run
    per module: the modules share most of their tests.
    """
    tests = list(dict.fromkeys(t for m in modules for t in m.tests))
    commands = [test_command(Module("", tuple(tests), 0, False))]
    derived = [m for m in modules if m.derive]
    if derived:
        derive_tests = tuple(dict.fromkeys(t for m in derived for t in m.tests))
        commands.insert(0, test_command(Module("", derive_tests, 0, True)))
    for command in commands:
        print(f"baseline: {command}", flush=True)
        if subprocess.run(command, shell=True, cwd=ROOT).returncode != 0:
            sys.exit(f"mutation: the unmutated tests fail ({command}); fix them first")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fresh-derivation", nargs="+", metavar="TEST",
                        help="(internal) derive into a copy of generated/, then run TEST")
    parser.add_argument("--module", action="append", default=None,
                        help="only these modules (paths as in pyproject.toml)")
    parser.add_argument("--sample", type=int, default=None,
                        help="mutants per module (default: each module's own)")
    parser.add_argument("--report", action="store_true",
                        help="run nothing: report the sessions build/mutation holds (the last "
                             "campaign's, also one that was stopped)")
    args = parser.parse_args(argv)
    if args.fresh_derivation:
        return fresh_derivation(args.fresh_derivation)

    settings = load_settings()
    modules = modules_of(settings)
    if args.module:
        unknown = set(args.module) - {m.path for m in modules}
        if unknown:
            parser.error(f"not in [tool.isp-mutation]: {', '.join(sorted(unknown))}")
        modules = [m for m in modules if m.path in args.module]
    if args.sample is not None:
        modules = [Module(m.path, m.tests, args.sample, m.derive) for m in modules]

    os.chdir(ROOT)   # cosmic-ray mutates the modules by their paths relative to here
    equivalents = equivalents_of(settings)
    if args.report:
        summaries = [summarize(m, settings, equivalents, session_path(m, OUT_DIR)) for m in modules]
        if all(s is None for s in summaries):
            sys.exit(f"mutation: no mutant has run yet: {OUT_DIR} holds no session to report")
        return _write_report([s for s in summaries if s is not None], complete=False)
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    # A compile cache of the campaign's own: mutants of the closed loop change its C.
    os.environ.setdefault("ISP_CODEGEN_CACHE", str(OUT_DIR / "cache"))
    originals = {m.path: (ROOT / m.path).read_bytes() for m in modules}
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))   # run the finally below
    summaries: list[dict] = []
    finished = False
    try:
        baseline(modules)
        for m in modules:
            summaries.append(run_module(m, settings, equivalents, OUT_DIR))
        finished = True
    finally:
        for path, text in originals.items():
            if (ROOT / path).read_bytes() != text:
                (ROOT / path).write_bytes(text)
                print(f"mutation: restored {path}", file=sys.stderr)
        if not finished and summaries:   # stopped: what the finished modules found
            _write_report([s for s in summaries if s is not None], complete=False)
    return _write_report([s for s in summaries if s is not None], complete=True)


def _write_report(summaries: list[dict], complete: bool) -> int:
    text = report(summaries)
    if not complete:
        text = ("(a partial campaign: only the modules below ran)\n" + text)
    (OUT_DIR / "report.txt").write_text(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
