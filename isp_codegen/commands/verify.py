"""`isp verify`: the paper's simplifying assumptions, checked numerically.

Prints a Markdown report (or, with ``--json``, one JSON object) and exits 0 when
every check holds, 1 when one fails, 2 on bad input. Assumption 4 is about the
base motion: it is checked, and counted, only when ``--motion`` names one; the
closed-loop comparison (full vs simplified plant) runs on that motion too unless
``--no-closed-loop``. A violated Assumption 2 exits 1 although the derived model
does not need it: the report says both.

``--gimbal G`` (default the paper's) also checks that gimbal, any preset or file:
the coupling of its mass matrix over the envelope, the gravity and acceleration
torques of its imbalance against its friction and torque limits, and which of
the paper's simplifications stay safe, with margins (``verify.gimbal_checks``);
these count in the exit status too. The paper's own checks run on the paper's
chain only; the closed-loop comparison (the simplified plant is the paper's) on
the ``paper`` preset only.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .. import verify as checks
from ..errors import UserError
from ..params import CONTROLLERS
from ..verify.gimbal_checks import DEFAULT_MAX_LINEAR_ACCEL, DEFAULT_MAX_TILT_DEG, GimbalEnvelope
from .gimbal_option import add_gimbal_argument, gimbal_and_config
from .number_types import finite, nonnegative, positive

#: Largest envelope sample accepted: ~1 GB of intermediate arrays beyond this.
MAX_SAMPLES = 2_000_000
DEFAULT_SAMPLES = 20000
DEFAULT_SEED = 0
_ENV = checks.Envelope()


def _seed(text: str) -> int:
    """A seed for NumPy's generator: a whole number in [0, 2^63)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if not 0 <= value < 2 ** 63:
        raise argparse.ArgumentTypeError(f"must be in [0, 2^63), got {value}")
    return value


def _samples(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 1 <= value <= MAX_SAMPLES:
        raise argparse.ArgumentTypeError(f"must be 1 to {MAX_SAMPLES}: {text!r}")
    return value


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "verify", help="check the simplifying assumptions numerically (exit 1 when one fails)",
        description="Check the paper's four simplifying assumptions and its control-coefficient "
                    "signs for a gimbal, and measure what the simplified models cost over the "
                    "operating envelope. Exit status: 0 all hold, 1 one fails, 2 bad input.")
    p.add_argument("--config", type=Path, default=None, metavar="FILE.toml",
                   help="gimbal, controller and motion parameters (default: the paper's)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead")
    p.add_argument("--samples", type=_samples, default=DEFAULT_SAMPLES, metavar="N",
                   help=f"envelope samples (default {DEFAULT_SAMPLES})")
    p.add_argument("--seed", type=_seed, default=DEFAULT_SEED, metavar="S",
                   help=f"seed of the envelope samples (default {DEFAULT_SEED})")
    p.add_argument("--motion", default=None, metavar="M",
                   help="base motion for Assumption 4 and the closed loop: sine, boat or "
                        "csv:PATH (default: none; Assumption 4 is then not checked)")
    p.add_argument("--duration", type=positive, default=checks.DEFAULT_DURATION, metavar="S",
                   help=f"seconds of motion (default {checks.DEFAULT_DURATION:g})")
    p.add_argument("--controller", default="afsmc", choices=CONTROLLERS,
                   help="controller flown in the closed-loop comparison (default afsmc)")
    p.add_argument("--no-closed-loop", action="store_true",
                   help="with --motion, check Assumption 4 only, without flying the two plants")
    env = p.add_argument_group("operating envelope (angles in degrees)")
    env.add_argument("--pitch-range", type=finite, nargs=2, default=_ENV.pitch_deg,
                     metavar=("LOW", "HIGH"),
                     help="pitch joint range [deg] (default: the paper's -10 0)")
    env.add_argument("--roll-range", type=finite, nargs=2, default=_ENV.roll_deg,
                     metavar=("LOW", "HIGH"), help="roll joint range [deg] (default -180 180)")
    env.add_argument("--yaw-range", type=finite, nargs=2, default=_ENV.yaw_deg,
                     metavar=("LOW", "HIGH"), help="yaw joint range [deg] (default -180 180)")
    env.add_argument("--max-joint-rate", type=nonnegative, default=_ENV.joint_rate,
                     metavar="RAD_S", help=f"|dq| limit [rad/s] (default {_ENV.joint_rate:g})")
    env.add_argument("--max-base-rate", type=nonnegative, default=_ENV.base_rate,
                     metavar="RAD_S", help=f"|w| limit [rad/s] (default {_ENV.base_rate:g})")
    env.add_argument("--max-base-accel", type=nonnegative, default=_ENV.base_accel,
                     metavar="RAD_S2",
                     help=f"|dw| limit [rad/s^2] (default {_ENV.base_accel:g})")
    env.add_argument("--max-torque", type=nonnegative, default=_ENV.torque, metavar="NM",
                     help=f"|tau| limit [N m] (default {_ENV.torque:g}); the gimbal's checks "
                          f"use the config's simulation.torque_limit where finite")
    add_gimbal_argument(p)
    env.add_argument("--joint-range", nargs=3, action="append", default=[],
                     metavar=("JOINT", "LOW", "HIGH"),
                     help="a joint's range [deg] for the gimbal's checks (repeatable; default: "
                          "the config's [health] joint_range_deg entry where it sets one, else "
                          "the ranges above for joints named roll, pitch, yaw, else a full turn)")
    env.add_argument("--max-tilt", type=nonnegative, default=DEFAULT_MAX_TILT_DEG,
                     metavar="DEG", help=f"largest base tilt from level [deg] (default "
                                         f"{DEFAULT_MAX_TILT_DEG:g})")
    env.add_argument("--max-linear-accel", type=nonnegative, default=DEFAULT_MAX_LINEAR_ACCEL,
                     metavar="M_S2", help=f"largest linear acceleration of O [m/s^2] (default "
                                          f"{DEFAULT_MAX_LINEAR_ACCEL:g})")
    p.set_defaults(run=run)


def _joint_ranges(args: argparse.Namespace, joints: tuple[str, ...],
                  health=None) -> tuple[dict[str, tuple], dict[str, str]]:
    """The gimbal checks' joint ranges [deg] by joint name, and where each comes from:
    ``--joint-range``, else the config's ``[health] joint_range_deg`` entries that its file
    sets (``health``, a HealthSettings; None: none)."""
    ranges, sources = {}, {}
    for name in (health.joint_range_set if health is not None else ()):
        ranges[name] = tuple(health.joint_range_deg[name])
        sources[name] = "the config's health.joint_range_deg"
    for name, low, high in args.joint_range:
        if name not in joints:
            raise UserError(f"--joint-range {name}: no such joint (the gimbal's joints: "
                            f"{', '.join(joints)})")
        try:
            ranges[name] = (finite(low), finite(high))
        except argparse.ArgumentTypeError as exc:
            raise UserError(f"--joint-range {name}: {exc}") from None
        sources[name] = "--joint-range"
    return ranges, sources


def run(args: argparse.Namespace) -> int:
    from ..motion import motion_from_spec, require_duration

    gimbal, config = gimbal_and_config(args)
    ranges, sources = _joint_ranges(args, gimbal.joints, config.health)
    limits = GimbalEnvelope(joint_deg=ranges, joint_source=sources,
                            max_tilt_deg=args.max_tilt, max_linear_accel=args.max_linear_accel)
    envelope = checks.Envelope(
        pitch_deg=tuple(args.pitch_range), roll_deg=tuple(args.roll_range),
        yaw_deg=tuple(args.yaw_range), joint_rate=args.max_joint_rate,
        base_rate=args.max_base_rate, base_accel=args.max_base_accel, torque=args.max_torque)
    motion = runner = None
    if args.motion is not None:
        motion = motion_from_spec(args.motion, config)
        require_duration(motion, args.duration)
        if not args.no_closed_loop and gimbal.is_paper:
            runner = checks.simulation_runner(args.controller, motion, args.duration, config)
    elif args.no_closed_loop:
        raise UserError("--no-closed-loop needs --motion (without a motion nothing is flown)")
    report = checks.verify(
        gimbal=config.gimbal, envelope=envelope, samples=args.samples, seed=args.seed,
        motion=motion, motion_name=args.motion, duration=args.duration, closed_loop=runner,
        controller=args.controller if runner else None, gimbal_model=gimbal,
        gimbal_envelope=limits, torque_limit=config.simulation.torque_limit)
    if args.json:
        json.dump(report.to_dict(), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(checks.to_markdown(report))
    return report.exit_status
