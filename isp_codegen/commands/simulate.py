"""`isp simulate`: one closed-loop run, optionally written to .npz or .csv.

It prints the run's figures, its health (each problem also an ``isp: warning:``
line) and the base motion's statistics; ``--require`` makes the exit status 1
when a bound is not met. A .csv gets a sidecar FILE.csv.json with the meaning of
every column and the record of what produced it; a .npz keeps the same in its
``metadata``. ``--from-record FILE`` reruns what FILE records.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import UserError
from ..params import PLANTS
from ..progress import Progress
from .controller_option import add_controller_argument
from .gimbal_option import DEFAULT_GIMBAL, add_gimbal_argument, gimbal_and_config

#: The flags that define the run (the record's), and their defaults.
RUN_FLAGS = {"controller": None, "motion": None, "duration": None, "step": None,
             "log_every": None, "log_rate": None, "plant": None, "controller_rate": None,
             "config": None, "skip": None, "require": None, "gimbal": DEFAULT_GIMBAL}


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="one closed-loop run of a controller")
    add_controller_argument(p, "the controller (required unless --from-record)", default=None)
    p.add_argument("--motion", default=None, help="sine, boat or csv:PATH (required unless "
                                                  "--from-record)")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time [s] (default: the config's, 60 s)")
    p.add_argument("--step", type=float, default=None, help="RK4 step [s] (default 1e-4)")
    p.add_argument("--log-every", type=int, default=None, help="log every k-th step (default 10)")
    p.add_argument("--log-rate", type=float, default=None, metavar="HZ",
                   help="log this many samples a second, and write them; without it a .csv "
                        "keeps 100 rows a second of the run's 1 kHz log")
    p.add_argument("--plant", choices=tuple(PLANTS), default=None,
                   help="full coupled dynamics (default) or the paper's simplified Eq. 12")
    p.add_argument("--controller-rate", type=float, default=None,
                   help="sample the controller at this rate [Hz] with zero-order hold "
                        "(default: the config's; 0 = continuous)")
    p.add_argument("--config", type=Path, default=None, help="TOML file (see `isp config`)")
    add_gimbal_argument(p)
    p.add_argument("--skip", type=float, default=None,
                   help="leave the first SKIP seconds out of the figures (default: the config's)")
    p.add_argument("--require", action="append", default=None, metavar="NAME=VALUE",
                   help="an upper bound on a figure (pointing_max=1e-3, mae_roll=2e-4; "
                        "repeatable): exit 1 when one is not met")
    p.add_argument("--json", action="store_true",
                   help="print the figures, health, requirements and record as one JSON object")
    p.add_argument("--out", type=Path, default=None,
                   help="write the run to FILE.npz or FILE.csv (+ FILE.csv.json)")
    p.add_argument("--from-record", type=Path, default=None, metavar="FILE",
                   help="rerun what FILE records (a run's .csv.json or .npz)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    # numpy-heavy set-up only when a run is asked for
    from ..files import json_safe
    from ..loop.run_spec import RunSpec, SettingError
    from ..motion import motion_from_spec
    from ..results import record as records
    from ..results.health import assess
    from ..results.metrics import compute_metrics
    from ..results.requirements import check, parse_all, summary_lines
    from ..studies.convergence import check_rows, convergence_lines, fly_checked
    from .common import base_motion, base_motion_lines, health_lines, motion_argument, warn_problems

    if args.from_record is not None:
        config = records.apply(args, "simulate", RUN_FLAGS)
    if args.controller is None or args.motion is None:
        raise UserError("--controller and --motion are required, or --from-record FILE")
    if args.log_every is not None and args.log_rate is not None:
        raise UserError("give --log-every or --log-rate, not both")
    gimbal, loaded = gimbal_and_config(args)
    if args.from_record is None:
        config = loaded
    requirements = parse_all(args.require, (args.controller,), gimbal.joints)
    motion = motion_from_spec(args.motion, config)
    spec = RunSpec.build(args.controller, config, duration=args.duration, step=args.step,
                         log_every=args.log_every, plant=args.plant,
                         controller_rate=args.controller_rate, motion=motion,
                         log_rate=args.log_rate, gimbal=gimbal)
    skip = args.skip if args.skip is not None else config.metrics.skip
    if not 0 <= skip < spec.duration:
        raise SettingError("metrics.skip", f"must be in [0, duration), got {skip:g}")
    if args.out is not None:  # refuse an unwritable output before the run, not after it
        if args.out.suffix.lower() not in (".npz", ".csv"):
            raise UserError(f"{args.out}: --out must end in .npz or .csv")
        if args.out.is_dir() or not args.out.parent.is_dir():
            raise UserError(f"{args.out}: --out must be a file in an existing folder")
    arguments = {"controller": spec.controller, "motion": motion_argument(args.motion),
                 "duration": spec.duration, "step": spec.step,
                 "log_every": spec.log_every if args.log_rate is None else None,
                 "log_rate": args.log_rate, "plant": spec.plant,
                 "controller_rate": spec.controller_rate if args.controller_rate is not None
                 else None, "skip": float(skip), "require": [r.text for r in requirements] or None,
                 "gimbal": args.gimbal}
    record = records.build("simulate", arguments, config, motion, args.config,
                           getattr(args, "record_source", None), gimbal)
    progress = Progress(f"simulate {args.controller}")
    try:
        # A run that only the integrator fails is flown at half the step, saying so.
        result, spec, divergence = fly_checked(spec, motion, progress=progress,
                                               check=config.health.step_convergence)
    finally:
        progress.close()
    figures = compute_metrics(result, skip=skip, hf_cutoff=config.metrics.hf_cutoff,
                              gimbal=gimbal)
    health = assess(result, config.health, figures=figures, skip=skip,
                    hf_cutoff=config.metrics.hf_cutoff, torque_limit=spec.options.torque_limit,
                    law_params=spec.law_params, gimbal=gimbal)
    row = {spec.controller: {"health": health}}
    if config.health.step_convergence:
        # Every figure with its change at half the step, as compare's rows carry it.
        check_rows({spec.controller: spec}, motion, {spec.controller: result}, row,
                   config.health, skip=skip, hf_cutoff=config.metrics.hf_cutoff, gimbal=gimbal)
        figures["convergence"] = row[spec.controller]["convergence"]
    problems = [p["message"] for p in health["problems"]]
    if divergence is not None:
        figures["divergence"] = divergence
        problems.append(divergence["message"])
    checked = check(requirements, {spec.controller: figures})
    stats = base_motion(result, motion, config)
    status = 1 if any(not r["met"] for r in checked) else 0
    summary = {"controller": spec.controller, "motion": args.motion, "gimbal": gimbal.name,
               "joints": list(result.joints), "duration_s": spec.duration,
               "exit_status": status, "metrics": figures, "health": health,
               "requirements": checked, "problems": problems,
               "base_motion": stats, "record": record}
    result.metadata.update(record=record, health=health, requirements=checked,
                           base_motion=stats)
    if args.json:
        sys.stdout.write(json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n")
    else:
        meta = result.metadata
        print(f"{args.controller} on {args.motion}, {spec.duration:g} s, step {meta['step_s']:g} s "
              f"({meta['backend']}, {meta['plant']} plant, gimbal {gimbal.name})")
        width = max(5, *(len(j) for j in result.joints))
        for axis in result.joints:
            print(f"  {axis:{width}s}  MAE {figures['mae'][axis]:.3e} rad   max |e| "
                  f"{figures['max_abs'][axis]:.3e} rad   torque rms "
                  f"{figures['torque_rms'][axis]:.3e} N m")
        print(f"  pointing error mean {figures['pointing_error_mean']:.3e} rad, RMS "
              f"{figures['pointing_error_rms']:.3e} rad, max "
              f"{figures['pointing_error_max']:.3e} rad")
        for line in summary_lines(checked):
            print(f"  requirement: {line}")
        print()
        print("\n".join(health_lines({spec.controller: health})))
        print()
        for line in convergence_lines(row):
            print(line)
        print("\n".join(base_motion_lines(stats)))
    if args.out is not None:
        result.save(args.out, log_rate=args.log_rate)
        print(f"wrote {args.out}", file=sys.stderr)
    warn_problems(problems)
    return status
