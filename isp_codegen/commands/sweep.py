"""`isp sweep SWEEP.toml`: many closed-loop runs (Monte Carlo, grids) on Dask."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import UserError


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep", help="many runs (Monte Carlo and grids over config keys) on every core or a "
                      "Dask cluster")
    p.add_argument("sweep", type=Path, help="the sweep file (TOML, see the README)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on the Dask cluster of this scheduler (tcp://host:8786) "
                        "instead of a local one")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local cluster (default: every core)")
    p.add_argument("--out", type=Path, default=Path("out/sweep"),
                   help="folder for runs.csv, summary.json and the figure (default out/sweep)")
    p.add_argument("--resume", action="store_true",
                   help="run only the runs that --out's runs.csv does not hold yet")
    p.add_argument("--config-of", type=int, default=None, metavar="RUN",
                   help="print the config that reproduces run RUN with `isp simulate`, "
                        "and the command; run nothing")
    p.add_argument("--gimbal", default=None, metavar="NAME|FILE",
                   help="fly this gimbal (a preset or a gimbal file) in place of the sweep "
                        "file's sweep.gimbal (default: the file's, else the paper's)")
    p.add_argument("--gimbal-of", type=int, default=None, metavar="RUN",
                   help="print the gimbal file of run RUN's drawn bodies (a sweep that "
                        "varies joint.* keys), for `isp simulate --gimbal`; run nothing")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..progress import Progress
    from ..studies.sweep import load_sweep, run_config, run_sweep

    sweep = load_sweep(args.sweep, gimbal=args.gimbal)
    if args.config_of is not None and args.gimbal_of is not None:
        raise UserError("give --config-of or --gimbal-of, not both")
    if args.config_of is not None:
        return _print_config_of(sweep, args.config_of, run_config, args.sweep)
    if args.gimbal_of is not None:
        return _print_gimbal_of(sweep, args.gimbal_of)
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers must be at least 1, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise UserError("--workers sizes the local cluster; with --scheduler the cluster "
                        "has the workers it has")
    progress = Progress(f"sweep {args.sweep.name}", unit="runs")
    try:
        outcome = run_sweep(sweep, args.out, scheduler=args.scheduler, workers=args.workers,
                            resume=args.resume, progress=progress)
    finally:
        progress.close()
    for path in outcome.written:
        print(f"wrote {path}", file=sys.stderr)
    t = outcome.timing
    if outcome.ran:
        print(f"{outcome.ran} runs on {t['workers']} workers in {t['wall_s']:.1f} s "
              f"({t['runs_per_s']:.2f} runs/s after {t['startup_s']:.1f} s of start-up; "
              f"{t['run_s_mean']:.3f} s a run, {t['overhead_s_per_run']:.3f} s of overhead)",
              file=sys.stderr)
    if outcome.sensitivity is not None and sweep.parameter_columns():
        from ..studies.sweep_sensitivity import sensitivity_table

        print(sensitivity_table(outcome.sensitivity))
    print(f"{outcome.done} of {outcome.total} runs in {args.out / 'runs.csv'}"
          + (f"; {outcome.failed} did not finish (see status)" if outcome.failed else ""))
    if outcome.convergence:
        _report_convergence(outcome.convergence)
    return 1 if outcome.failed else 0


def _report_convergence(convergence: dict) -> None:
    """Each controller's first run against half its step: the table's lines, and a warning
    for figures past the tolerance (``studies.convergence``)."""
    from ..studies.convergence import convergence_lines, counted_problem
    from .common import warn_problems

    flown = {f"{c} (run {v['run']})": {"convergence": v} for c, v in convergence.items()
             if v.get("status") != "not_flown"}
    for line in convergence_lines(flown):
        print(line)
    found = [counted_problem(name, row["convergence"]) for name, row in flown.items()]
    warn_problems([f["message"] for f in found if f is not None])


def _check_run(sweep, run: int, flag: str) -> None:
    if not 0 <= run < sweep.n_runs:
        raise UserError(f"{flag} {run}: the sweep has runs 0 to {sweep.n_runs - 1}")


def _print_config_of(sweep, run: int, run_config, path: Path) -> int:
    from ..config_toml import default_toml
    from ..studies.sweep import plan, run_gimbal_toml

    _check_run(sweep, run, "--config-of")
    r = plan(sweep)[run]
    config = run_config(sweep, run)   # first: an impossible draw prints nothing
    header = [f"# run {run} of {sweep.source}: {r.controller}, grid point {r.grid_point}, "
              f"draw {r.draw}. Reproduce it with"]
    gimbal = ""
    if sweep.gimbal is not None:
        gimbal = f" --gimbal {sweep.gimbal}"
        if run_gimbal_toml(sweep, run) is not None:   # its drawn bodies
            header.append(f"#   isp sweep {path} --gimbal-of {run} > run{run}_gimbal.toml")
            gimbal = f" --gimbal run{run}_gimbal.toml"
    header.append(f"#   isp simulate{gimbal} --controller {r.controller} --motion {sweep.motion} "
                  f"--duration {sweep.duration!r} --config THIS_FILE.toml")
    print("\n".join(header))
    model = sweep.model
    sys.stdout.write(default_toml(config, None if model is None or model.is_paper else model))
    return 0


def _print_gimbal_of(sweep, run: int) -> int:
    from ..studies.sweep import run_gimbal_toml

    _check_run(sweep, run, "--gimbal-of")
    if sweep.gimbal is None:
        raise UserError("--gimbal-of: the sweep flies the paper's gimbal, whose bodies are in "
                        "the config (--config-of)")
    text = run_gimbal_toml(sweep, run)
    if text is None:
        raise UserError(f"--gimbal-of: the sweep varies no body: its runs fly {sweep.gimbal} "
                        f"as it is")
    print(f"# the gimbal of run {run} of {sweep.source}: {sweep.gimbal} with the run's drawn "
          f"bodies")
    sys.stdout.write(text)
    return 0
