"""`isp tune`: gains that minimize a stated objective through the compiled loop.

Writes a configuration file that `isp simulate --config` and `isp compare
--tuned` read (the tuned section with the rest of the configuration it was
tuned with), a JSON summary and a figure of the history beside it.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..config_toml import default_toml
from ..errors import UserError
from ..files import check_target, ensure_folder, write_text_atomic
from .controller_option import add_controller_argument
from .gimbal_option import add_gimbal_argument, gimbal_and_config


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("tune", help="tune a controller's gains on a motion (scipy.optimize)")
    add_controller_argument(p, "the controller whose gains to tune", required=True)
    p.add_argument("--motion", required=True, help="sine, boat or csv:PATH")
    p.add_argument("--duration", type=float, required=True, help="simulated time of each run [s]")
    p.add_argument("--config", type=Path, default=None,
                   help="TOML file: gimbal, starting gains, simulation settings")
    p.add_argument("--out", type=Path, default=None,
                   help="the tuned configuration (default out/tuned_CONTROLLER.toml); "
                        "its .json summary and _history.png figure go beside it")
    p.add_argument("--method", choices=("nelder-mead", "de"), default="nelder-mead",
                   help="bounded Nelder-Mead from the starting gains (default) or seeded "
                        "differential evolution")
    p.add_argument("--budget", type=int, default=None, help="closed-loop runs (default 120)")
    p.add_argument("--seed", type=int, default=1, help="seed of differential evolution")
    p.add_argument("--torque-limit", type=float, default=None,
                   help="saturate every axis's torque at this [N m] in every run")
    p.add_argument("--skip", type=float, default=None,
                   help="leave the first SKIP seconds out of the metrics (default: the config's)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_gimbal_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..analysis.tune import BUDGET, tune, tune_payload
    from ..motion import RatesMemo, motion_from_spec, require_duration
    from ..progress import Progress

    gimbal, config = gimbal_and_config(args)
    if not args.duration > 0:
        raise UserError(f"--duration must be positive, got {args.duration:g}")
    budget = args.budget if args.budget is not None else BUDGET
    skip = args.skip if args.skip is not None else config.metrics.skip
    if not 0 <= skip < args.duration:
        raise UserError(f"--skip must be in [0, duration), got {skip:g}")
    if args.torque_limit is not None:
        if not args.torque_limit > 0:
            raise UserError(f"--torque-limit must be positive, got {args.torque_limit:g}")
        limit = np.full_like(config.simulation.torque_limit, args.torque_limit)
        config = replace(config, simulation=replace(config.simulation, torque_limit=limit))
    out = args.out if args.out is not None else Path("out") / f"tuned_{args.controller}.toml"
    if out.suffix.lower() != ".toml":
        raise UserError(f"{out}: --out must end in .toml")
    # Refuse an unwritable output before the runs, not after them (the folder made, as
    # compare's --out is).
    ensure_folder(out.parent)
    for path in (out, out.with_suffix(".json"), out.with_name(out.stem + "_history.png")):
        check_target(path)
    motion = motion_from_spec(args.motion, config)
    require_duration(motion, args.duration)
    motion = RatesMemo(motion)  # every run flies the same grid

    progress = Progress(f"tune {args.controller}", unit="runs")
    try:
        result = tune(args.controller, motion, args.duration, config, method=args.method,
                      budget=budget, seed=args.seed, skip=skip,
                      progress=lambda done, best: progress(done, budget), gimbal=gimbal)
    finally:
        progress.close()
    payload = tune_payload(result, list(gimbal.joints), args.motion, args.duration)
    payload["gimbal"] = gimbal.describe()
    tuned = config.with_params(args.controller, result.best_params)
    on = "" if gimbal.is_paper else f" --gimbal {args.gimbal}"
    header = [f"# Tuned by `isp tune --controller {args.controller} --motion {args.motion} "
              f"--duration {args.duration:g} --method {args.method} --budget {budget}{on}`.",
              f"# Objective: {payload['objective']}.",
              f"# J: {result.start_score:.6g} with the starting gains, {result.best_score:.6g} "
              f"tuned ({result.evaluations} runs).", ""]
    from ..analysis.figures import plot_tune_history

    toml = default_toml(tuned, None if gimbal.is_paper else gimbal)
    written = [write_text_atomic(out, "\n".join(header) + toml),
               write_text_atomic(out.with_suffix(".json"),
                                 json.dumps(payload, indent=2, allow_nan=False) + "\n"),
               plot_tune_history(payload, out.with_name(out.stem + "_history.png"))]
    for path in written:
        print(f"wrote {path}", file=sys.stderr)
    if args.json:
        sys.stdout.write(json.dumps(payload, indent=2, allow_nan=False) + "\n")
    else:
        sys.stdout.write(format_tune(payload))
    if result.convergence is not None:
        from ..studies.convergence import counted_problem
        from .common import warn_problems

        found = counted_problem(f"{args.controller} tuned", result.convergence)
        warn_problems([found["message"]] if found is not None else [])
    return 0


def format_tune(payload: dict) -> str:
    """Start and tuned gains, figures and J, for people."""
    lines = [f"isp tune {payload['controller']} on {payload['motion']}, "
             f"{payload['duration_s']:g} s: {payload['evaluations']} runs ({payload['method']})",
             f"objective: {payload['objective']}",
             f"J: {payload['start']['score']:.4g} (start) -> {payload['best']['score']:.4g} (tuned)",
             ""]
    for which in ("start", "best"):
        part = payload[which]
        lines.append(f"{'tuned' if which == 'best' else 'start'}:")
        for name, per_joint in part["gains"].items():
            lines.append(f"  {name:16s} " + "  ".join(f"{j} {v:.4g}" for j, v in per_joint.items()))
        for key, per_joint in part["figures"].items():
            lines.append(f"  {key:16s} " + "  ".join(f"{j} {v:.3e}" for j, v in per_joint.items()))
    from ..studies.convergence import convergence_lines

    convergence = payload["best"].get("convergence")
    if convergence:
        lines += ["", *convergence_lines({"tuned": {"convergence": convergence}})]
    return "\n".join(lines) + "\n"
