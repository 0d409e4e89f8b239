"""`isp identify`: a gimbal's joint parameters and the torque's delay, fitted to a bench log.

``isp identify LOG --gimbal G [--fit axis_inertia,viscous,coulomb,delay] [--out FITTED.toml]
[--json] [--validate LOG2] [--plot PNG]`` fits the gimbal's derived model to the log
(:mod:`isp_codegen.identify.fit`: equation error, then output error) and prints each
joint's values with 95% intervals, the delay, the residual's statistics, and a line,
instead of a number, for each parameter the log cannot identify. ``--out`` writes the
gimbal file with the identified values in place (the others kept), which every command
takes as ``--gimbal``; ``--validate`` flies the fitted model on a second log;
``--plot`` draws the logged angles against the model's.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import UserError
from .gimbal_option import add_gimbal_argument
from .number_types import positive

#: What the contract lists for ``--fit``; those not fitted yet are refused by name.
CONTRACT_PARAMETERS = ("axis_inertia", "viscous", "coulomb", "stribeck", "delay", "imbalance",
                       "mode")
#: Seconds of the log the figure shows (from its first whole segment).
PLOT_SECONDS = 2.0



def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "identify", help="fit a gimbal's inertias, friction and torque delay to a bench log")
    p.add_argument("log", type=Path, metavar="LOG", help="the bench log (CSV, see the README)")
    add_gimbal_argument(p)
    p.add_argument("--fit", default="axis_inertia,viscous,coulomb,delay", metavar="LIST",
                   help="what to fit, comma-separated: axis_inertia, viscous, coulomb, delay "
                        "(default all four)")
    p.add_argument("--out", type=Path, default=None, metavar="FITTED.toml",
                   help="write the gimbal file with the identified values in place")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--validate", type=Path, default=None, metavar="LOG2",
                   help="a second bench log to fly the fitted model on")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG",
                   help="draw the logged angles against the fitted model's")
    p.add_argument("--cutoff", type=positive, default=None, metavar="HZ",
                   help="the derivative filter's cutoff [Hz] (default from the torque's band)")
    p.add_argument("--torque-limit", type=positive, default=None, metavar="N_M",
                   help="the motor's torque limit [N m]: logged torques at it are saturated "
                        "(default: a torque held at its extreme is)")
    p.set_defaults(run=run)


def _fit_list(text: str) -> tuple[str, ...]:
    from ..identify.fit import FIT_PARAMETERS

    names = tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    if not names:
        raise UserError("--fit: empty (give e.g. axis_inertia,viscous,coulomb,delay)")
    for name in names:
        if name not in CONTRACT_PARAMETERS:
            raise UserError(f"--fit: unknown parameter {name!r} (known: "
                            f"{', '.join(FIT_PARAMETERS)})")
        if name not in FIT_PARAMETERS:
            raise UserError(f"--fit: {name} is not fitted yet (fitted: "
                            f"{', '.join(FIT_PARAMETERS)})")
    return names


def run(args: argparse.Namespace) -> int:
    from ..files import json_safe, write_text_atomic
    from ..gimbal.gimbal_model import gimbal_model
    from ..identify import fit as identification
    from ..identify.bench_log import read_bench_log

    fit_names = _fit_list(args.fit)
    if args.out is not None and args.out.suffix.lower() != ".toml":
        raise UserError(f"{args.out}: --out must end in .toml (a gimbal file)")
    if args.plot is not None and args.plot.suffix.lower() != ".png":
        raise UserError(f"{args.plot}: --plot must end in .png")
    gimbal = gimbal_model(args.gimbal)
    log = read_bench_log(args.log, gimbal.joints)
    second = read_bench_log(args.validate, gimbal.joints) if args.validate is not None else None
    result = identification.identify(log, gimbal, fit=fit_names, cutoff_hz=args.cutoff,
                                      torque_limit=args.torque_limit)
    if second is not None:
        result.validation = identification.validate(result, second, gimbal)
    text = None
    if args.out is not None:
        text = fitted_gimbal_text(result, gimbal, args)
    if args.plot is not None:
        _plot(result, gimbal, args)
    if text is not None:
        write_text_atomic(args.out, text)
    report = report_json(result, gimbal)
    if args.json:
        print(json.dumps(json_safe(report), indent=2, allow_nan=False))
    else:
        print(report_text(report))
    for path in (args.out, args.plot):
        if path is not None:
            print(f"wrote {path}", file=sys.stderr)
    return 0


def report_json(result, gimbal) -> dict:
    joints: dict[str, dict] = {j: {} for j in gimbal.joints}
    for e in result.estimates:
        entry = e.to_json()
        if e.equation_error is not None:
            entry["equation_error"] = e.equation_error
        joints[e.parameter.joint][e.parameter.name] = entry
    delay = result.delay.to_json()
    if result.delay.equation_error is not None:
        delay["equation_error"] = result.delay.equation_error
    residual = {k: v for k, v in result.residual.items() if k != "whiteness"}
    residual["whiteness"] = {j: {k: v for k, v in w.items() if k != "acf"}
                             for j, w in result.residual["whiteness"].items()}
    out = {"gimbal": gimbal.describe(), "log": str(result.log.path),
           "samples": result.log.samples, "sample_period_s": result.log.period,
           "joints": joints, "delay_s": delay, "residual": residual,
           "cutoff_hz": result.cutoff_hz, "samples_used": result.samples_used,
           "unidentified": [f"{e.parameter.joint + '.' if e.parameter.joint else ''}"
                            f"{e.parameter.name}: {e.reason}" for e in result.unidentified()]}
    if result.validation is not None:
        out["validation"] = {k: v for k, v in result.validation.items() if k != "prediction"}
    return out


def _number(value, unit) -> str:
    return f"{value:.5g} {unit}"


def report_text(report: dict) -> str:
    lines = [f"gimbal {report['gimbal']['name']}: {report['log']} ({report['samples']} samples "
             f"at {1 / report['sample_period_s']:.6g} Hz)", ""]
    lines.append(f"{'joint':<10} {'parameter':<13} {'value':>14} {'95% interval':>30} "
                 f"{'file':>12}")
    for joint, params in report["joints"].items():
        for name, e in params.items():
            if e["identifiable"]:
                lo, hi = e["ci95"]
                lines.append(f"{joint:<10} {name:<13} {e['value']:>14.5g} "
                             f"{f'[{lo:.5g}, {hi:.5g}]':>30} {e['prior']:>12.5g}  {e['unit']}")
            else:
                lines.append(f"{joint:<10} {name:<13} {'not identified':>14}  {e['reason']}")
    d = report["delay_s"]
    if d["identifiable"] and d["ci95"] is not None:
        lo, hi = (1e3 * v for v in d["ci95"])
        lines.append(f"{'delay':<24} {1e3 * d['value']:>14.5g} "
                     f"{f'[{lo:.5g}, {hi:.5g}]':>30} "
                     f"{'':>12}  ms (after the sample's hold)")
    elif d["identifiable"]:
        lines.append(f"{'delay':<24} {1e3 * d['value']:>14.5g} (held, not fitted) ms")
    else:
        lines.append(f"{'delay':<24} {'not identified':>14}  {d['reason']}")
    lines.append("")
    res = report["residual"]
    angle = res.get("angle")
    for joint in report["joints"]:
        parts = [f"{joint}: torque residual RMS {res['rms'][joint]:.3g} N m"
                 if res["rms"][joint] is not None else f"{joint}: no samples used"]
        if res["explained"][joint] is not None:
            parts.append(f"explains {100 * res['explained'][joint]:.2f}% of the torque")
        if angle is not None:
            counts = angle["rms_counts"][joint]
            parts.append(f"angle residual RMS {angle['rms_rad'][joint]:.3g} rad"
                         + (f" ({counts:.2f} encoder counts)" if counts is not None else ""))
            parts.append(f"Ljung-Box p {angle['ljung_box_p'][joint]:.3g}"
                         + (" (white)" if angle["ljung_box_p"][joint] > 0.05 else
                            " (not white: the model misses some of the motion)"))
        lines.append(", ".join(parts))
    if "validation" in report:
        v = report["validation"]
        lines.append("")
        lines.append(f"validation on {v['log']} ({v['segments']} segments):")
        for joint in report["joints"]:
            counts = v["rms_counts"][joint]
            lines.append(f"  {joint}: fit {v['fit_percent'][joint]:.2f}%, angle residual RMS "
                         f"{v['rms_rad'][joint]:.3g} rad"
                         + (f" ({counts:.2f} counts)" if counts is not None else ""))
    for line in report["unidentified"]:
        lines.append(f"not identified: {line}")
    return "\n".join(lines)


def fitted_gimbal_text(result, gimbal, args) -> str:
    """The gimbal file with the identified values in place, checked by reading it back."""
    from dataclasses import replace

    from ..gimbal.gimbal_file import gimbal_toml, parse_gimbal

    description = gimbal.description
    by_name = {j.name: j for j in description.joints}
    changed = []
    for e in result.estimates:
        if not (e.identifiable and e.value is not None):
            continue
        joint = by_name[e.parameter.joint]
        if e.parameter.name == "axis_inertia":
            inertia = list(joint.inertia)
            inertia["xyz".index(joint.axis.lstrip("-"))] = e.value
            joint = replace(joint, inertia=tuple(inertia))
        else:
            joint = replace(joint, **{e.parameter.name: e.value})
        by_name[joint.name] = joint
        lo, hi = e.ci95
        changed.append(f"#   {joint.name}.{e.parameter.name} = {e.value:.6g} {e.parameter.unit} "
                       f"(95%: {lo:.6g} to {hi:.6g}; was {e.prior:.6g})")
    fitted = replace(description, joints=tuple(by_name[j.name] for j in description.joints))
    header = [f"# Gimbal {description.name} identified from the bench log {result.log.path}",
              f"# by: isp identify {args.log} --gimbal {args.gimbal} --fit {args.fit}",
              "# Identified (the other values are the input file's):", *changed]
    for e in result.unidentified():
        header.append(f"# not identified (kept): "
                      f"{e.parameter.joint + '.' if e.parameter.joint else ''}"
                      f"{e.parameter.name}: {e.reason}")
    if result.delay.value is not None and result.delay.ci95 is not None:
        header.append(f"# torque delay {1e3 * result.delay.value:.4g} ms after the sample's hold "
                      f"(not a gimbal file's key: the controller's sample and latency)")
    text = "\n".join(header) + "\n" + gimbal_toml(fitted)
    where = str(args.out)
    try:
        parse_gimbal(text.encode(), source=where)
    except UserError as exc:
        raise UserError(f"{where}: the identified values make no valid gimbal ({exc}); "
                        f"fit fewer parameters (--fit) or check the log") from None
    return text


def _plot(result, gimbal, args) -> None:
    import numpy as np

    from ..files import atomic_write
    from ..results.plots import FigureOptions, _pyplot, png

    plt = _pyplot()
    n = gimbal.n
    refined = result.output_error
    fig, axes = plt.subplots(2, n, figsize=(4.6 * n, 5.6), squeeze=False,
                             gridspec_kw={"height_ratios": [2, 1]})
    h = result.log.period
    for k, joint in enumerate(gimbal.joints):
        top, bottom = axes[0][k], axes[1][k]
        if refined is not None:
            count = max(1, int(PLOT_SECONDS / (refined.simulated.shape[1] * h)))
            for s in range(min(count, refined.starts.size)):
                t = (refined.starts[s] + np.arange(refined.simulated.shape[1])) * h
                measured = refined.simulated[s, :, k] - refined.residual[s, :, k]
                top.plot(t, measured, color="0.2", lw=1.2, label="logged" if s == 0 else None)
                top.plot(t, refined.simulated[s, :, k], color="tab:blue", lw=0.9, ls="--",
                         label="fitted model" if s == 0 else None)
                bottom.plot(t, 1e6 * refined.residual[s, :, k], color="tab:red", lw=0.6)
            top.set_ylabel(f"{joint} angle [rad]")
            bottom.set_ylabel("model - log [urad]")
        else:
            p = result.prediction
            top.plot(p["t"], p["measured"][:, k], color="0.2", lw=0.8, label="logged torque")
            top.plot(p["t"], p["predicted"][:, k], color="tab:blue", lw=0.8, ls="--",
                     label="model")
            top.set_ylabel(f"{joint} torque [N m]")
            bottom.plot(p["t"], p["predicted"][:, k] - p["measured"][:, k], color="tab:red",
                        lw=0.6)
            bottom.set_ylabel("model - log [N m]")
        top.set_title(joint)
        top.legend(fontsize=7, loc="upper right")
        bottom.set_xlabel("t [s]")
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
    fig.suptitle(f"{gimbal.name}: the log against the fitted model (each segment from its "
                 f"fitted start)", fontsize=9)
    fig.tight_layout(rect=(0, 0.02, 1, 0.97))
    data = png(fig, FigureOptions(footer=f"isp identify {args.log} --gimbal {args.gimbal}"))
    atomic_write(args.plot, lambda tmp: tmp.write_bytes(data))
