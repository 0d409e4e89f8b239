"""`isp sample-rate`: the slowest sample rate at which each embedded controller holds the
line of sight, for ideal sensors, the small-gimbal preset and the config's [hardware]; each
set of sensors flies the config's controller (its filters, its notch: the
``config.CONTROLLER_HARDWARE_KEYS`` of its [hardware]).

``--gimbal G`` flies any gimbal (default the paper's), its config loaded for its joints:
every per-joint figure is keyed by its joints' names.

The criterion and the search are in isp_codegen/board/sample_rate.py. Each probe is a run of
the compiled hardware loop at a plant step of 10 us: the whole search takes minutes.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

from ..board.embedded import CONTROLLERS
from ..config import SMALL_GIMBAL, HardwareSettings, with_controller_of
from ..errors import UserError
from .controller_option import add_controller_argument
from .gimbal_option import add_gimbal_argument, gimbal_and_config


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "sample-rate", help="slowest sample rate at which each embedded controller holds the "
                            "line of sight (bisection)")
    add_controller_argument(p, "an embedded controller (repeatable; default: afsmc, pid, smc)",
                            action="append", default=None)
    p.add_argument("--motion", default="boat", help="sine, boat or csv:PATH (default boat)")
    p.add_argument("--duration", type=float, default=10.0, help="length of each run [s] (10)")
    p.add_argument("--config", type=Path, default=None, help="TOML file (see `isp config`)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    add_gimbal_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..board.sample_rate import BASE_STEP, FACTOR, LOG_EVERY, slowest_sample_rate
    from ..loop.simulate import simulate
    from ..motion import RatesMemo, motion_from_spec, require_duration
    from ..results.metrics import compute_metrics

    if not args.duration > 0:
        raise UserError(f"--duration must be positive, got {args.duration:g}")
    if args.duration < 2 * LOG_EVERY * BASE_STEP:
        raise UserError(f"--duration {args.duration:g} s is too short to measure: at least "
                        f"{2 * LOG_EVERY * BASE_STEP:g} s (two logged samples)")
    gimbal, config = gimbal_and_config(args)
    motion = motion_from_spec(args.motion, config)
    require_duration(motion, args.duration)
    motion = RatesMemo(motion)
    # The controller's own settings (its filters and notch) fly on every set of sensors.
    sensor_sets = {"ideal": with_controller_of(HardwareSettings(), config.hardware),
                   "small-gimbal": with_controller_of(SMALL_GIMBAL, config.hardware)}
    if config.to_dict()["hardware"] != config.__class__().to_dict()["hardware"]:
        sensor_sets["config"] = config.hardware
    results, continuous = [], {}
    for controller in args.controller or CONTROLLERS:
        # The continuous controller at the same plant step, for how close each rate comes
        # (smc's law is sampled at 1/step, simulate's default for it).
        figures = compute_metrics(simulate(controller, motion, args.duration, config,
                                           step=BASE_STEP, log_every=LOG_EVERY, gimbal=gimbal),
                                  gimbal=gimbal)
        continuous[controller] = {"mae": figures["mae"],
                                  "pointing_max": figures["pointing_error_max"]}
        for name, hardware in sensor_sets.items():
            def report(probe, controller=controller, name=name):
                state = "holds" if probe.holds else (probe.note or "fails")
                pointing = "-" if probe.pointing_max is None else f"{probe.pointing_max:.3e}"
                print(f"  {controller} / {name}: {probe.rate_hz:9.1f} Hz  pointing max "
                      f"{pointing} rad  {state}", file=sys.stderr, flush=True)
            results.append(slowest_sample_rate(controller, hardware, motion, args.duration,
                                               config, name, report, gimbal=gimbal))
    payload = {"motion": args.motion, "duration_s": args.duration, "plant_step_s": BASE_STEP,
               "gimbal": gimbal.describe(), "joints": list(gimbal.joints),
               "criterion": f"finite, and max pointing error <= {FACTOR:g} x the same "
                            f"controller's and sensors' at {1 / BASE_STEP:g} Hz",
               "continuous": continuous, "results": [asdict(r) for r in results]}
    if args.json:
        print(json.dumps(payload, indent=2))
        return 0
    print(f"Slowest sample rate that holds the line of sight ({payload['criterion']}); "
          f"{args.motion}, {args.duration:g} s")
    for r in results:
        slowest = "faster than the fastest tried" if r.slowest_hz is None else f"{r.slowest_hz:.0f} Hz"
        print(f"  {r.controller:5s} {r.sensors:13s} {slowest:>10s}")
    print("Each rate tried: max pointing error [rad] (x: fails), and the largest per-axis "
          "MAE relative to the continuous controller's")
    for r in results:
        reference = continuous[r.controller]["mae"]
        for p in r.probes:
            if p.mae is None:
                print(f"  {r.controller:5s} {r.sensors:13s} {p.rate_hz:9.1f} Hz  "
                      f"{p.note or 'diverged'}")
                continue
            ratio = max(p.mae[a] / reference[a] for a in reference if reference[a] > 0)
            print(f"  {r.controller:5s} {r.sensors:13s} {p.rate_hz:9.1f} Hz  "
                  f"{p.pointing_max:.3e}{'' if p.holds else ' x'}  MAE x {ratio:.4f}")
    return 0
