"""`isp experiment`: the excitation to play on a rig to identify a gimbal's joints.

``isp experiment --gimbal G [--joint J ...] --out PLAN.csv`` writes, per joint, a torque
plan (multisine by default, or a chirp or a PRBS) over a stated band and duration,
scaled to stay within the motor's torque (``--torque-limit``, else the config's
``[simulation] torque_limit``) and the joint's range (``--range``), on top of a weak
holding PD whose gains the file's header states, with what to log
(:mod:`isp_codegen.identify.experiment`). The log then goes to ``isp identify``.
"""
from __future__ import annotations

import argparse
import math
import shlex
import sys
from pathlib import Path

from ..errors import UserError
from .gimbal_option import add_gimbal_argument
from .number_types import nonnegative, positive


def _numbers(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated list of numbers: {text!r}") \
            from None
    if not all(math.isfinite(v) and v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"every value must be finite and > 0: {text!r}")
    return values


def add_parser(subparsers) -> None:
    from ..identify import experiment as ex

    p = subparsers.add_parser("experiment", help="an excitation plan (CSV) to play on a rig for "
                              "isp identify")
    add_gimbal_argument(p)
    p.add_argument("--joint", action="append", default=None, metavar="JOINT",
                   help="a joint to excite (repeat for several; default every joint)")
    p.add_argument("--out", type=Path, required=True, help="the plan to write (CSV)")
    p.add_argument("--signal", choices=ex.SIGNALS, default="multisine",
                   help="multisine (default), chirp or prbs")
    p.add_argument("--band", type=_numbers, default=list(ex.DEFAULT_BAND), metavar="LOW,HIGH",
                   help=f"band [Hz] (default {ex.DEFAULT_BAND[0]:g},{ex.DEFAULT_BAND[1]:g})")
    p.add_argument("--duration", type=positive, default=ex.DEFAULT_DURATION,
                   help=f"[s] (default {ex.DEFAULT_DURATION:g})")
    p.add_argument("--rate", type=positive, default=ex.DEFAULT_RATE,
                   help=f"the rig's loop rate [Hz] (default {ex.DEFAULT_RATE:g})")
    p.add_argument("--torque-limit", type=_numbers, default=None, metavar="TAU[,TAU...]",
                   help="the motors' torque limit [N m], one, or one per joint (state order); "
                        "default the config's [simulation] torque_limit")
    p.add_argument("--range", type=positive, default=ex.DEFAULT_RANGE, dest="joint_range",
                   help=f"largest excursion from the joint's zero [rad] (default "
                        f"{ex.DEFAULT_RANGE:g})")
    p.add_argument("--hold-hz", type=nonnegative, default=ex.DEFAULT_HOLD_HZ,
                   help=f"bandwidth of the holding PD [Hz]; 0: none (default "
                        f"{ex.DEFAULT_HOLD_HZ:g})")
    p.add_argument("--hold-damping", type=positive, default=ex.DEFAULT_HOLD_DAMPING,
                   help=f"damping ratio of the holding PD (default {ex.DEFAULT_HOLD_DAMPING:g})")
    p.add_argument("--config", type=Path, default=None,
                   help="TOML config whose [simulation] torque_limit is the default limit")
    rehearsal = p.add_argument_group("rehearsal: the plan flown on a gimbal of known "
                                     "parameters, logged as a rig would")
    rehearsal.add_argument("--rehearse", default=None, metavar="NAME|FILE",
                           help="the gimbal to fly the plan on (its file's values are the truth)")
    rehearsal.add_argument("--log", type=Path, default=None, metavar="LOG.csv",
                           help="the bench log to write (with --rehearse)")
    rehearsal.add_argument("--delay", type=nonnegative, default=2e-3,
                           help="the torque's delay [s] (default 0.002)")
    rehearsal.add_argument("--encoder-bits", type=int, default=16,
                           help="the encoders' resolution [bits per turn] (default 16)")
    rehearsal.add_argument("--angle-noise", type=nonnegative, default=0.0,
                           help="white noise on the encoder's angle [rad] (default 0)")
    rehearsal.add_argument("--seed", type=int, default=0, help="the noise's seed (default 0)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..files import write_text_atomic
    from ..identify import experiment as ex
    from .gimbal_option import gimbal_and_config

    gimbal, config = gimbal_and_config(args)
    n = gimbal.n
    if args.torque_limit is not None:
        if len(args.torque_limit) not in (1, n):
            raise UserError(f"--torque-limit: give one value or {n} (one per joint: "
                            f"{', '.join(gimbal.joints)}), got {len(args.torque_limit)}")
        limit = np.broadcast_to(np.asarray(args.torque_limit, float), (n,)).copy()
    else:
        limit = np.asarray(config.simulation.torque_limit, float)
        if not np.all(np.isfinite(limit)):
            raise UserError("--torque-limit: needed (the motors' torque [N m]); the config's "
                            "[simulation] torque_limit is inf (none)")
    if len(args.band) != 2:
        raise UserError(f"--band: give LOW,HIGH [Hz], got {len(args.band)} values")
    bodies = gimbal.body_parameters()
    plan = ex.excitation(gimbal.joints, gimbal.effective_inertia(), bodies["viscous"], limit,
                         signal=args.signal, band=tuple(args.band), duration=args.duration,
                         rate=args.rate, hold_hz=args.hold_hz, hold_damping=args.hold_damping,
                         joint_range=args.joint_range, excite=args.joint)
    command = shlex.join(["isp", *sys.argv[1:]]) if sys.argv[1:2] == ["experiment"] else \
        f"isp experiment --gimbal {args.gimbal}"
    write_text_atomic(args.out, ex.plan_csv(plan, gimbal.name, args.hold_hz, args.hold_damping,
                                            command))
    if args.log is not None and args.rehearse is None:
        raise UserError("--log belongs to --rehearse GIMBAL (the gimbal to fly the plan on)")
    for k, joint in enumerate(gimbal.joints):
        print(f"{joint}: peak {plan.peak_angle[k]:.3g} rad, peak torque {plan.peak_torque[k]:.3g} "
              f"N m, kp {plan.kp[k]:.4g} N m/rad, kd {plan.kd[k]:.4g} N m s/rad", file=sys.stderr)
    print(f"wrote {args.out}", file=sys.stderr)
    if args.rehearse is not None:
        _rehearse(args, plan, gimbal, command)
    return 0


def _rehearse(args, plan, gimbal, command) -> None:
    from ..files import write_text_atomic
    from ..gimbal.gimbal_model import gimbal_model
    from ..identify.rehearsal import log_csv, rehearse

    if args.log is None:
        raise UserError("--rehearse needs --log LOG.csv (the bench log to write)")
    if not 8 <= args.encoder_bits <= 32:
        raise UserError(f"--encoder-bits {args.encoder_bits}: must be 8 to 32")
    if args.delay > 0.05:
        raise UserError(f"--delay {args.delay:g}: at most 0.05 s (what isp identify searches)")
    truth = gimbal_model(args.rehearse)
    if truth.joints != gimbal.joints:
        raise UserError(f"--rehearse {args.rehearse}: its joints ({', '.join(truth.joints)}) are "
                        f"not --gimbal's ({', '.join(gimbal.joints)})")
    log = rehearse(plan, truth, delay=args.delay, encoder_bits=args.encoder_bits,
                   angle_noise=args.angle_noise, seed=args.seed)
    header = [f"rehearsal of a bench: {command}",
              f"gimbal {truth.name} ({args.rehearse}), torque delay {args.delay:g} s, "
              f"{args.encoder_bits}-bit encoders, angle noise {args.angle_noise:g} rad, "
              f"seed {args.seed}"]
    write_text_atomic(args.log, log_csv(log, gimbal.joints, header))
    print(f"wrote {args.log}", file=sys.stderr)
