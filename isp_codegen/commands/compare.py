"""`isp compare`: every controller on the same base motion; the paper's Table 1 beside ours.

Every controller that can complete does: one that diverges gets a row that says
when and how, and the exit status is 1. So is it when a ``--require`` is not met
(0: every controller ran and every requirement holds; 2: bad input), and when a figure
could not be drawn: the tables and the JSON are written before any figure, and a figure
that fails is left out with a warning that says why, the others drawn. Each run's
health (:mod:`isp_codegen.results.health`) and the base motion's statistics are printed
and stored in the JSON, with the record of what produced it
(:mod:`isp_codegen.results.record`), from which ``--from-record`` reruns it.

``--gimbal G`` flies any gimbal (default the paper's): every per-joint figure is
keyed by its joints' names; the paper's Table 1 is printed beside ours for the
paper's chain (yaw -> pitch -> roll) only. ``--beside G2`` flies the same
controllers, with the same parameters, on a second gimbal of the same joints (the
main job puts the paper's imbalanced gimbal beside the balanced one): the JSON's
``beside`` holds its figures and their ``difference`` (G2's minus the main gimbal's,
absolute and in percent of the main one's), the table prints both gimbals' MAE,
torque RMS and pointing figures with that difference, and ``gimbal_beside.png``
compares the two, with the torque the specific force on each gimbal's off-centre
masses asks of each joint along the run (``GimbalModel.load_torque``).
"""
from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from pathlib import Path
from typing import Any

from ..errors import UserError
from ..files import ensure_folder, write_text_atomic
from ..params import CONTROLLERS
from .controller_option import controller_list
from .gimbal_option import DEFAULT_GIMBAL, add_gimbal_argument, gimbal_and_config

#: The flags that define the run (the record's), and their defaults.
RUN_FLAGS = {"motion": None, "duration": None, "step": None, "config": None, "skip": None,
             "controllers": None, "log_rate": None, "window": None, "require": None,
             "hardware": False, "gimbal": DEFAULT_GIMBAL, "beside": None}


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "compare", help="every controller on the same motion: the paper's Table 1 beside ours")
    p.add_argument("--motion", default=None, help="sine, boat or csv:PATH (required unless "
                                                  "--from-record)")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time [s] (default: the config's, 60 s)")
    p.add_argument("--step", type=float, default=None, help="RK4 step [s] (default 1e-4)")
    p.add_argument("--config", type=Path, default=None, help="TOML file (see `isp config`)")
    p.add_argument("--skip", type=float, default=None,
                   help="leave the first SKIP seconds out of the metrics (default 0, as the paper)")
    p.add_argument("--controllers", default=None, type=controller_list,
                   help="comma-separated controllers to fly and show (default: "
                        f"{','.join(CONTROLLERS)}; also none and law files PATH.py:FUNCTION)")
    p.add_argument("--log-rate", type=float, default=None, metavar="HZ",
                   help="log this many samples a second (default: every 10th step, 1 kHz)")
    p.add_argument("--require", action="append", default=None, metavar="NAME=VALUE",
                   help="an upper bound on a figure (pointing_max=1e-3, pointing_rms=2e-4, "
                        "mae_roll=2e-4, afsmc:torque_rms_max=0.5; repeatable): exit 1 when one "
                        "is not met")
    p.add_argument("--window", type=float, nargs=2, default=None, metavar=("T0", "T1"),
                   help="draw only this part of the run in the figures [s]")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--out", type=Path, default=None,
                   help="folder for compare.json, compare.txt, metrics.csv and (with --plots) "
                        "the figures")
    p.add_argument("--plots", action="store_true",
                   help="write the figures as PNG into --out (default folder: out)")
    p.add_argument("--report", type=Path, default=None, metavar="FILE.html",
                   help="write a self-contained HTML report: table, health, motion, figures, record")
    p.add_argument("--hardware", action="store_true",
                   help="also fly each controller's embedded C, sampled, through the config's "
                        "[hardware] sensors and motor: rows C@hardware")
    add_gimbal_argument(p)
    p.add_argument("--beside", default=None, metavar="NAME|FILE",
                   help="also fly every controller, with the same parameters, on this gimbal "
                        "(same joints): its figures beside, and what its imbalance costs")
    p.add_argument("--against", type=Path, default=None, metavar="COMPARE.json",
                   help="set this comparison against an earlier one (its compare.json or "
                        "--json output): every figure's difference, absolute and in percent")
    p.add_argument("--tuned", type=Path, nargs="?", const=Path("out"), default=None,
                   metavar="DIR",
                   help="add rows tuned_pid and tuned_afsmc, flown with the gains of "
                        "DIR/tuned_pid.toml and DIR/tuned_afsmc.toml (written by `isp tune`; "
                        "default DIR: out)")
    p.add_argument("--from-record", type=Path, default=None, metavar="FILE",
                   help="rerun what FILE records (a compare.json, figure or report)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    # Heavy imports only when a comparison is asked for (`isp --help` stays quick).
    from ..progress import Progress
    from ..results import record as records
    from ..studies.comparison import ComparisonPlan, against_payload, motion_name, read_against
    from .common import check_report_path, check_window, motion_argument, warn_problems

    if args.from_record is not None:
        config = records.apply(args, "compare", RUN_FLAGS)
    if args.motion is None:
        raise UserError("--motion is required (sine, boat or csv:PATH), or --from-record FILE")
    gimbal, loaded = gimbal_and_config(args)
    if args.from_record is None:
        config = loaded
    # Every run is specified and checked before the first one flies, and before any output.
    plan = ComparisonPlan.build(args.motion, args.duration, gimbal=gimbal, config=config,
                                controllers=args.controllers, step=args.step, skip=args.skip,
                                log_rate=args.log_rate, require=args.require,
                                hardware=args.hardware, beside=args.beside, tuned=args.tuned)
    duration, skip, beside = plan.duration, plan.skip, plan.beside
    earlier = read_against(args.against, gimbal.joints) if args.against is not None else None
    window = check_window(args.window, duration)
    out_dir = args.out if args.out is not None else (Path("out") if args.plots else None)
    if out_dir is not None and out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"{out_dir}: --out must be a folder, and this is a file")
    check_report_path(args.report, out_dir)
    arguments = {"motion": motion_argument(args.motion), "duration": duration,
                 "step": plan.first.step, "skip": skip,
                 "controllers": ",".join(plan.controllers), "log_rate": args.log_rate,
                 "window": None if window is None else list(window),
                 "require": [r.text for r in plan.requirements] or None,
                 "hardware": args.hardware, "gimbal": args.gimbal, "beside": args.beside}
    record = records.build("compare", arguments, config, plan.motion, args.config,
                           getattr(args, "record_source", None), gimbal)
    comparison = plan.fly(record=record, progress=Progress)
    payload, results, usages = comparison.payload, comparison.results, comparison.usages
    beside_results, problems, status = (comparison.beside_results, comparison.problems,
                                        comparison.status)
    motion = plan.motion
    if earlier is not None:
        payload["against"] = against_payload(payload, earlier, str(args.against))
    try:
        text_json = json.dumps(payload, indent=2, allow_nan=False) + "\n"
    except ValueError:
        raise UserError("a figure came out non-finite (a run that blew up without diverging?); "
                        "try a smaller --step") from None
    table = comparison.to_table()

    written = []
    if out_dir is not None:
        # The tables and the JSON first: a figure that fails to draw cannot lose them.
        ensure_folder(out_dir)
        written += [write_text_atomic(out_dir / "compare.json", text_json),
                    write_text_atomic(out_dir / "compare.txt", table),
                    *write_metrics_csv(out_dir / "metrics.csv", payload)]
    pictures: dict[str, bytes] = {}
    not_drawn: dict[str, str] = {}   # figure -> why it could not be drawn
    if (args.plots or args.report is not None) and results:
        from ..results.plots import (
            DEFAULT_STARTUP_S,
            FigureOptions,
            figure_beside,
            guarded,
            png,
            render_figures,
        )
        from .common import footer
        options = FigureOptions(window=window, startup=max(skip, DEFAULT_STARTUP_S),
                                footer=footer(record), record=record,
                                paper_values=gimbal.paper_chain)
        pictures = render_figures(results, motion, options, motion_name=motion_name(args.motion),
                                  failures=not_drawn)
        # The figures beside the comparison's: with the record, in the report and --plots.
        extra = {}
        if usages:
            from ..analysis.figures import figure_fuzzy_usage
            health = {name: payload["controllers"].get(name, {}).get("health")
                      for name in usages}
            extra["fuzzy_usage.png"] = lambda: figure_fuzzy_usage(results, usages, health,
                                                                  options)
        if beside_results:
            extra["gimbal_beside.png"] = lambda: figure_beside(
                gimbal, beside, results, beside_results, config.gimbal, options)
        for file, draw in extra.items():
            data, why = guarded(lambda draw=draw: png(draw(), options))
            if why is None:
                pictures[file] = data
            else:
                not_drawn[file] = why
    if args.plots and out_dir is not None:
        from ..results.plots import write_figures
        written += write_figures(pictures, out_dir)
    if args.report is not None:
        from ..results.report import html_report
        written.append(write_text_atomic(args.report, html_report(payload, table, pictures,
                                                                  record, not_drawn)))
    for path in written:
        print(f"wrote {path}", file=sys.stderr)
    if not_drawn:
        status = max(status, 1)
        problems = [*problems, *(f"{file} not drawn ({why}); the tables and the JSON are "
                                 f"complete" for file, why in not_drawn.items())]
    warn_problems(problems)
    sys.stdout.write(text_json if args.json else table)
    return status


def write_metrics_csv(path: Path, payload: dict[str, Any]) -> list[Path]:
    """metrics.csv (one row per controller and joint) and its sidecar metrics.csv.json
    (the columns' meanings and the record)."""
    from ..loop.simulate import sidecar_path
    from ..studies.comparison import METRICS_COLUMNS, metrics_rows

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([c[0] for c in METRICS_COLUMNS])
    for row in metrics_rows(payload):
        writer.writerow([f"{v:.8g}" if isinstance(v, float) else v for v in row])
    side = {"file": path.name,
            "columns": [{"name": c, "unit": u or "-", "description": d}
                        for c, u, d, _ in METRICS_COLUMNS],
            "record": payload.get("record")}
    written = [write_text_atomic(path, buffer.getvalue())]
    written.append(write_text_atomic(sidecar_path(path), json.dumps(side, indent=1) + "\n"))
    return written
