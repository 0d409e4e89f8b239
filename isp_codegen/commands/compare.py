"""`isp compare`: every controller on the same base motion; the paper's Table 1 beside ours.

Every controller that can complete does: one that diverges gets a row that says
when and how, and the exit status is 1. So is it when a ``--require`` is not met
(0: every controller ran and every requirement holds; 2: bad input), and when a figure
could not be drawn: the tables and the JSON are written before any figure, and a figure
that fails is left out with a warning that says why, the others drawn. Each run's
health (:mod:`isp_codegen.health`) and the base motion's statistics are printed
and stored in the JSON, with the record of what produced it
(:mod:`isp_codegen.record`), from which ``--from-record`` reruns it.

``--gimbal G`` flies any gimbal (default the paper's): every per-joint figure is
keyed by its joints' names; the paper's Table 1 is printed beside ours for the
paper's chain (yaw -> pitch -> roll) only. ``--beside G2`` flies the same
controllers, with the same parameters, on a second gimbal of the same joints (the
main job puts the paper's imbalanced gimbal beside the balanced one): the JSON's
``beside`` holds its figures, the table and ``gimbal_beside.png`` compare the two,
with the torque the specific force on each gimbal's off-centre masses asks of each
joint along the run (``GimbalModel.load_torque``).
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Config, load_config
from ..errors import SimulationDiverged, UserError
from ..files import ensure_folder, write_text_atomic
from ..paper_values import REDUCTION_PERCENT_EXPERIMENT, REDUCTION_PERCENT_SIMULATION, TABLE1_MAE, paper_row
from ..params import AXES, CONTROLLERS
from ..run_spec import RunSpec, SettingError
from .common import grid as _grid
from .gimbal_option import DEFAULT_GIMBAL, add_gimbal_argument, gimbal_and_config

#: Table 1 prints its columns in this order; we keep it for the paper-shaped table.
PAPER_COLUMNS = ("yaw", "pitch", "roll")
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
    p.add_argument("--controllers", default=None,
                   help="comma-separated controllers to fly and show (default: "
                        f"{','.join(CONTROLLERS)})")
    p.add_argument("--log-rate", type=float, default=None, metavar="HZ",
                   help="log this many samples a second (default: every 10th step, 1 kHz)")
    p.add_argument("--require", action="append", default=None, metavar="NAME=VALUE",
                   help="an upper bound on a figure (pointing_max=1e-3, mae_roll=2e-4, "
                        "afsmc:torque_rms_max=0.5; repeatable): exit 1 when one is not met")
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
    p.add_argument("--tuned", type=Path, nargs="?", const=Path("out"), default=None,
                   metavar="DIR",
                   help="add rows tuned_pid and tuned_afsmc, flown with the gains of "
                        "DIR/tuned_pid.toml and DIR/tuned_afsmc.toml (written by `isp tune`; "
                        "default DIR: out)")
    p.add_argument("--from-record", type=Path, default=None, metavar="FILE",
                   help="rerun what FILE records (a compare.json, figure or report)")
    p.set_defaults(run=run)


def parse_controllers(text: str | None) -> tuple[str, ...]:
    """--controllers a,b: known names, in the order of every table."""
    if text is None:
        return CONTROLLERS
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in CONTROLLERS]
    if unknown or not names:
        raise UserError(f"--controllers {text!r}: use names among {', '.join(CONTROLLERS)}")
    return tuple(n for n in CONTROLLERS if n in names)


def run(args: argparse.Namespace) -> int:
    # Heavy imports only when a comparison is asked for (`isp --help` stays quick).
    from .. import record as records
    from ..health import assess, problem_lines
    from ..metrics import compute_metrics
    from ..motion import RatesMemo, motion_from_spec
    from ..progress import Progress
    from ..requirements import check, parse_all
    from ..simulate import fly
    from .common import base_motion, check_report_path, check_window, motion_argument, warn_problems

    if args.from_record is not None:
        config = records.apply(args, "compare", RUN_FLAGS)
    if args.motion is None:
        raise UserError("--motion is required (sine, boat or csv:PATH), or --from-record FILE")
    gimbal, loaded = gimbal_and_config(args)
    if args.from_record is None:
        config = loaded
    beside = _beside_gimbal(args.beside, gimbal)
    controllers = parse_controllers(args.controllers)
    runs = [(name, name, config) for name in controllers]
    if args.tuned is not None:
        runs += tuned_runs(args.tuned, config, gimbal)
    rows = tuple(name for name, _, _ in runs) + tuple(f"{name}@hardware" for name in controllers
                                                      if args.hardware)
    requirements = parse_all(args.require, rows, gimbal.joints)
    motion = motion_from_spec(args.motion, config)
    # Every run is specified and checked before the first one flies.
    specs = {name: RunSpec.build(controller, run_config, duration=args.duration, step=args.step,
                                 motion=motion, log_rate=args.log_rate, gimbal=gimbal)
             for name, controller, run_config in runs}
    first = specs[controllers[0]]
    hardware_specs = _hardware_specs(controllers, config, specs, motion, gimbal) \
        if args.hardware else {}
    if beside is not None and first.plant != "full":
        raise UserError("--beside flies the full plant; the simplified one (the paper's Eq. 12) "
                        "has no second gimbal")
    beside_specs = {name: dataclasses.replace(specs[name], gimbal_model=beside,
                                              bodies=beside.body_parameters(config.gimbal))
                    for name in controllers} if beside is not None else {}
    duration = first.duration
    skip = args.skip if args.skip is not None else config.metrics.skip
    if not 0 <= skip < duration:
        raise SettingError("metrics.skip", f"must be in [0, duration), got {skip:g}")
    window = check_window(args.window, duration)
    out_dir = args.out if args.out is not None else (Path("out") if args.plots else None)
    if out_dir is not None and out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"{out_dir}: --out must be a folder, and this is a file")
    check_report_path(args.report, out_dir)
    arguments = {"motion": motion_argument(args.motion), "duration": duration, "step": first.step,
                 "skip": float(skip), "controllers": ",".join(controllers),
                 "log_rate": args.log_rate, "window": None if window is None else list(window),
                 "require": [r.text for r in requirements] or None, "hardware": args.hardware,
                 "gimbal": args.gimbal, "beside": args.beside}
    record = records.build("compare", arguments, config, motion, args.config,
                           getattr(args, "record_source", None), gimbal)
    motion = RatesMemo(motion)  # the same grid for every controller: evaluate it once

    results, diverged = {}, {}
    for index, (name, _, _) in enumerate(runs, start=1):
        progress = Progress(f"compare {name} ({index}/{len(runs)})")
        try:
            results[name] = fly(specs[name], motion, progress=progress)
        except SimulationDiverged as exc:
            diverged[name] = exc
        finally:
            progress.close()
    # The second gimbal flies the controllers that completed on the first.
    beside_results, beside_diverged = {}, {}
    flown = [name for name in beside_specs if name in results]
    for index, name in enumerate(flown, start=1):
        progress = Progress(f"compare {name} on {beside.name} ({index}/{len(flown)})")
        try:
            beside_results[name] = fly(beside_specs[name], motion, progress=progress)
        except SimulationDiverged as exc:
            beside_diverged[name] = exc
        finally:
            progress.close()
    if args.hardware:
        diverged.update(_hardware_rows(results, motion, config, hardware_specs, gimbal))
    figures: dict[str, dict] = {}
    for name in rows:
        spec = specs[name.partition("@")[0]]
        if name in results:
            f = compute_metrics(results[name], skip=skip, hf_cutoff=config.metrics.hf_cutoff,
                                gimbal=gimbal)
            f["health"] = assess(results[name], config.health, figures=f, skip=skip,
                                 hf_cutoff=config.metrics.hf_cutoff,
                                 torque_limit=spec.options.torque_limit,
                                 law_params=spec.law_params, name=name, gimbal=gimbal)
            figures[name] = {"status": "ok", **f}
        else:
            exc = diverged[name]
            figures[name] = {"status": "diverged", "diverged_at_s": exc.t, "message": str(exc),
                             "non_finite": list(exc.states)}
    from ..analysis.fuzzy_usage import fuzzy_usage
    usages = {name: fuzzy_usage(results[name], specs[name].law_params)
              for name, controller, _ in runs if controller == "afsmc" and name in results}
    for name, usage in usages.items():
        figures[name]["fuzzy_usage"] = usage
    problems = problem_lines({n: f.get("health") for n, f in figures.items()})
    problems += [f"{name} on {beside.name}: {exc}" for name, exc in beside_diverged.items()]
    checked = check(requirements, {n: (f if f["status"] == "ok" else None)
                                   for n, f in figures.items()},
                    {n: str(e) for n, e in diverged.items()})
    status = 1 if diverged or beside_diverged or any(not r["met"] for r in checked) else 0
    payload = comparison_payload(
        args.motion, duration, figures, results, motion, config,
        settings=_settings(first, results), diverged={n: str(e) for n, e in diverged.items()},
        base=(base_motion(next(iter(results.values())), motion, config) if results else None),
        requirements=checked, problems=problems, record=record, status=status, gimbal=gimbal)
    if beside is not None:
        payload["beside"] = beside_payload(gimbal, beside, results, beside_results, skip, config,
                                           beside_diverged)
    if args.hardware:
        payload["hardware"] = config.to_dict()["hardware"]
    try:
        text_json = json.dumps(payload, indent=2, allow_nan=False) + "\n"
    except ValueError:
        raise UserError("a figure came out non-finite (a run that blew up without diverging?); "
                        "try a smaller --step") from None
    table = format_table(payload)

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
        from ..plots import DEFAULT_STARTUP_S, FigureOptions, render_figures
        from .common import footer
        options = FigureOptions(window=window, startup=max(skip, DEFAULT_STARTUP_S),
                                footer=footer(record), record=record,
                                paper_values=gimbal.paper_chain)
        pictures = render_figures(results, motion, options, motion_name=_motion_name(args.motion),
                                  failures=not_drawn)
    if args.plots and out_dir is not None:
        from ..plots import guarded, plot_beside, write_figures
        written += write_figures(pictures, out_dir)
        extra = {}
        if usages:
            from ..analysis.figures import plot_fuzzy_usage
            extra["fuzzy_usage.png"] = lambda: plot_fuzzy_usage(results, usages,
                                                                out_dir / "fuzzy_usage.png")
        if beside_results:
            extra["gimbal_beside.png"] = lambda: plot_beside(
                gimbal, beside, results, beside_results, config.gimbal,
                out_dir / "gimbal_beside.png")
        for file, draw in extra.items():
            path, why = guarded(draw)
            if why is None:
                written.append(path)
            else:
                not_drawn[file] = why
    if args.report is not None:
        from ..report import html_report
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


def _hardware_specs(controllers, config: Config, specs: dict[str, RunSpec], motion,
                    gimbal) -> dict[str, RunSpec]:
    """Each controller's hardware run, checked (``hardware.hardware_spec``) before any
    run flies: the step and log period of its simulated row, [hardware]'s sample rate."""
    from ..hardware import hardware_spec

    return {name: hardware_spec(name, config, specs[name].duration, step=specs[name].step,
                                log_every=specs[name].log_every, plant=specs[name].plant,
                                motion=motion, gimbal=gimbal) for name in controllers}


def _hardware_rows(results: dict, motion, config: Config, specs: dict[str, RunSpec],
                   gimbal) -> dict[str, SimulationDiverged]:
    """Add ``C@hardware`` to ``results`` for each controller: the embedded C of ``gimbal``
    through the [hardware] sensors and motor. A row that diverges is left out and
    returned, with why."""
    from ..hardware import fly_hardware
    from ..progress import Progress

    diverged = {}
    for index, (name, spec) in enumerate(specs.items(), start=1):
        row = f"{name}@hardware"
        progress = Progress(f"compare {row} ({index}/{len(specs)})")
        try:
            results[row] = fly_hardware(spec, config.hardware, motion, progress=progress,
                                        gimbal=gimbal)
        except SimulationDiverged as exc:
            diverged[row] = exc
        finally:
            progress.close()
    return diverged


def _beside_gimbal(spec: str | None, gimbal):
    """The ``--beside`` gimbal, checked: the same joints as ``gimbal``, so that the same
    controllers fly it."""
    if spec is None:
        return None
    from ..gimbal_model import gimbal_model

    beside = gimbal_model(spec)
    if beside.joints != gimbal.joints:
        raise UserError(f"--beside {spec}: its joints ({', '.join(beside.joints)}) are not those "
                        f"of the gimbal {gimbal.name} ({', '.join(gimbal.joints)}); the same "
                        f"controllers fly both only on the same joints")
    if beside.key == gimbal.key:
        raise UserError(f"--beside {spec}: that is the gimbal --gimbal flies already")
    return beside


def beside_payload(gimbal, beside, results: dict, beside_results: dict, skip: float,
                   config: Config, diverged: dict | None = None) -> dict[str, Any]:
    """The ``beside`` object: the second gimbal, its figures, and per controller and joint
    the RMS of the load torque the specific force puts on each gimbal along its run;
    ``diverged``: controller -> why, for those that diverged on the second gimbal."""
    from ..metrics import compute_metrics

    def load_rms(model, result) -> dict[str, float]:
        load = model.load_torque(result.q, result.specific_force,
                                 model.body_parameters(config.gimbal))
        return {j: float(v) for j, v in zip(model.joints, np.sqrt(np.mean(load ** 2, axis=0)))}

    load = {name: {gimbal.name: load_rms(gimbal, results[name]),
                   beside.name: load_rms(beside, beside_results[name])}
            for name in beside_results}
    return {
        "gimbal": beside.describe(),
        "controller_params": "the same as the main gimbal's (its defaults or the config's)",
        "controllers": {name: compute_metrics(result, skip=skip,
                                              hf_cutoff=config.metrics.hf_cutoff, gimbal=beside)
                        for name, result in beside_results.items()},
        "load_torque_rms": load,
        "diverged": {name: str(exc) for name, exc in (diverged or {}).items()},
    }


#: Controllers `--tuned` adds, each flown with the gains of DIR/tuned_<controller>.toml.
TUNED = ("pid", "afsmc")


def tuned_runs(folder: Path, config: Config, gimbal=None) -> list[tuple[str, str, Config]]:
    """(row name, controller, config) of each tuned row: the tuned file's gains, else ``config``
    (both for ``gimbal``'s joints, a ``GimbalModel``; None: the paper's)."""
    from dataclasses import replace

    runs = []
    for controller in TUNED:
        path = folder / f"tuned_{controller}.toml"
        if not path.is_file():
            raise UserError(f"{path}: no tuned gains; run `isp tune --controller {controller} "
                            f"--motion M --duration S --out {path}` first")
        tuned = getattr(load_config(path, gimbal=gimbal), controller)
        runs.append((f"tuned_{controller}", controller, replace(config, **{controller: tuned})))
    return runs


def _settings(spec: RunSpec, results: dict) -> dict[str, Any]:
    first = next(iter(results.values()), None)
    meta = first.metadata if first is not None else {}
    return {"step_s": spec.step, "log_every": spec.log_every, "plant": spec.plant,
            "backend": meta.get("backend"),
            "controller_rate_hz": spec.controller_rate if spec.sampled else "continuous"}


def _motion_name(spec: str) -> str:
    return spec if spec in ("sine", "boat") else "csv"


def comparison_payload(motion_spec: str, duration: float, figures: dict[str, dict],
                       results: dict, motion, config: Config, *,
                       settings: dict[str, Any] | None = None,
                       diverged: dict[str, str] | None = None, base: dict | None = None,
                       requirements: list | None = None, problems: list | None = None,
                       record: dict | None = None, status: int = 0,
                       gimbal=None) -> dict[str, Any]:
    """The contract's object, with the paper's values (on the paper's chain), the settings,
    the health, the base motion's statistics, the requirements and the record beside it;
    ``gimbal`` (a ``GimbalModel``, None: the paper's) is described."""
    from ..files import json_safe
    from ..metrics import reduction_percent

    payload: dict[str, Any] = {
        "motion": motion_spec,
        "duration_s": float(duration),
        "controllers": figures,
    }
    if gimbal is not None:
        payload["gimbal"] = gimbal.describe()
    ok = {n: f for n, f in figures.items() if f.get("status", "ok") == "ok"}
    if "afsmc" in ok and "pid" in ok:
        payload["reduction_percent_afsmc_vs_pid"] = reduction_percent(
            ok["pid"]["mae"], ok["afsmc"]["mae"])
    if "tuned_afsmc" in ok and "tuned_pid" in ok:
        payload["reduction_percent_tuned_afsmc_vs_tuned_pid"] = reduction_percent(
            ok["tuned_pid"]["mae"], ok["tuned_afsmc"]["mae"])
    if gimbal is None or gimbal.paper_chain:
        payload["paper"] = {
            "table1_mae": {row: dict(values) for row, values in TABLE1_MAE.items()},
            "reduction_percent_simulation": dict(REDUCTION_PERCENT_SIMULATION),
            "reduction_percent_experiment": dict(REDUCTION_PERCENT_EXPERIMENT),
        }
    if settings is None:
        first = next(iter(results.values()))
        settings = {key: first.metadata.get(key) for key in ("step_s", "log_every", "plant",
                                                              "backend")}
    payload["settings"] = {**settings, "motion": motion.describe()}
    payload["exit_status"] = status
    payload["diverged"] = diverged or {}
    payload["requirements"] = requirements or []
    payload["problems"] = problems or []
    payload["base_motion"] = base
    if record is not None:
        payload["record"] = record
    return json_safe(payload)


def _e(value: float | None) -> str:
    return "-" if value is None else f"{value:.2e}"


def format_table(payload: dict[str, Any]) -> str:
    """The paper's Table 1 (columns Yaw, Pitch, Roll) with our rows beside its rows (on the
    paper's chain; on any other gimbal our rows alone, a column per joint in state order),
    then the per-joint figures, the diverged runs, the requirements, the health and the
    motion."""
    from ..requirements import summary_lines
    from .common import base_motion_lines, health_lines

    every = payload["controllers"]
    figures = {n: f for n, f in every.items() if f.get("status", "ok") == "ok"}
    motion = payload["motion"]
    motion_name = _motion_name(motion)
    paper = "paper" in payload
    joints = tuple(payload.get("gimbal", {}).get("joints", AXES))
    columns = PAPER_COLUMNS if paper else joints
    head = ["Algorithm", *(c.capitalize() + " [rad]" for c in columns)]
    rows: list[list[str]] = []
    for name, f in every.items():
        base, _, variant = name.partition("@")
        label = base.upper() + (f"@{variant}" if variant else "") + f" (ours, {motion_name})"
        if name in figures:
            rows.append([label, *(_e(f["mae"][c]) for c in columns)])
        else:
            when = "" if f["diverged_at_s"] is None else f" at t = {f['diverged_at_s']:.4g} s"
            rows.append([label, f"diverged{when}", *([""] * (len(columns) - 1))])
        row = paper_row(name, motion_name) if paper else None
        if row is not None:
            rows.append([f"  paper: {row}", *(_e(TABLE1_MAE[row][c]) for c in PAPER_COLUMNS)])
    gimbal = payload.get("gimbal")
    on = f", gimbal {gimbal['name']} ({gimbal['chain']})" if gimbal else ""
    shape = " (shaped as the paper's Table 1)" if paper else ""
    lines = [f"Mean absolute error, Eq. (43): {motion}, {payload['duration_s']:g} s{on}{shape}",
             *_grid(head, rows), ""]

    if "reduction_percent_afsmc_vs_pid" in payload and paper:
        ours = payload["reduction_percent_afsmc_vs_pid"]
        head = ["Error reduction, AFSMC vs PID", *(c.capitalize() + " [%]" for c in PAPER_COLUMNS)]
        rows = [[f"ours ({motion_name})", *("-" if ours[c] is None else f"{ours[c]:.0f}"
                                            for c in PAPER_COLUMNS)],
                *([[f"ours, both tuned ({motion_name})",
                    *("-" if tuned[c] is None else f"{tuned[c]:.0f}" for c in PAPER_COLUMNS)]]
                  if (tuned := payload.get("reduction_percent_tuned_afsmc_vs_tuned_pid"))
                  else []),
                ["paper, simulation (boat)", *(f"{REDUCTION_PERCENT_SIMULATION[c]:.0f}"
                                        for c in PAPER_COLUMNS)],
                ["paper, experiments (boat)", *(f"{REDUCTION_PERCENT_EXPERIMENT[c]:.0f}"
                                         for c in PAPER_COLUMNS)]]
        lines += [*_grid(head, rows), ""]

    if figures:
        head = [f"Ours, per joint [{', '.join(joints)}]", "RMSE [rad]", "max |e| [rad]",
                "torque RMS [N m]", "peak [N m]", "TV [N m/s]"]
        rows = []
        for name, f in figures.items():
            for axis in joints:
                rows.append([f"{name} {axis}", _e(f["rmse"][axis]),
                             _e(f["max_abs"][axis]), _e(f["torque_rms"][axis]),
                             _e(f["torque_peak"][axis]), _e(f["chattering"][axis])])
        lines += [*_grid(head, rows), ""]
        initials = "/".join(j[0] for j in joints) if len({j[0] for j in joints}) == len(joints) \
            else "/".join(joints)
        head = ["Ours", "pointing mean [rad]", "pointing max [rad]",
                f"torque power > {next(iter(figures.values()))['hf_cutoff_hz']:g} Hz [%] "
                f"({initials})"]
        rows = []
        for name, f in figures.items():
            share = "/".join("-" if f["torque_hf_share"][a] is None
                             else f"{100 * f['torque_hf_share'][a]:.2g}" for a in joints)
            rows.append([name, _e(f["pointing_error_mean"]), _e(f["pointing_error_max"]), share])
        lines += [*_grid(head, rows), ""]
        for name, f in figures.items():
            if "fuzzy_usage" in f:
                from ..analysis.fuzzy_usage import format_usage
                lines += [*format_usage(name, f["fuzzy_usage"]), ""]
    if "beside" in payload:
        lines += _beside_table(payload, joints)
    for name, why in payload.get("diverged", {}).items():
        lines.append(f"{name}: diverged: {why}")
    if payload.get("diverged"):
        lines.append("")
    if "hardware" in payload:
        lines.append("C@hardware: the embedded C controller, sampled, through the [hardware] sensors "
                     "and motor; errors against the true line of sight.")
    if payload.get("requirements"):
        lines += ["Requirements:", *(f"  {line}" for line in summary_lines(payload["requirements"])),
                  ""]
    health = {n: f.get("health") for n, f in figures.items() if f.get("health")}
    if health:
        lines += [*health_lines(health), ""]
    if payload.get("base_motion"):
        lines += [*base_motion_lines(payload["base_motion"]), ""]
    if paper:
        lines.append("Paper values: Table 1 and Section 4 of the paper, whose simulation is driven "
                     "by a measured boat motion that is not published; ours are synthetic or your "
                     "log.")
    record = payload.get("record")
    if record is not None:
        lines.append(f"Produced by {record['tool']['name']} {record['tool']['version']} (generated "
                     f"code {record['generated']['stamp']}): {record['command_line']}; the whole "
                     f"record is in the JSON (`isp compare --from-record compare.json` reruns it).")
    return "\n".join(lines) + "\n"


def _beside_table(payload: dict[str, Any], joints: tuple[str, ...]) -> list[str]:
    """MAE and torque RMS of both gimbals per controller and joint, and the load torque."""
    main, beside = payload["gimbal"]["name"], payload["beside"]["gimbal"]["name"]
    head = [f"{beside} beside {main}", "MAE [rad]", f"MAE {beside} [rad]",
            "torque RMS [N m]", f"torque RMS {beside} [N m]", f"load RMS {beside} [N m]"]
    rows = []
    for name, theirs in payload["beside"]["controllers"].items():
        ours = payload["controllers"][name]
        load = payload["beside"]["load_torque_rms"][name][beside]
        for j in joints:
            rows.append([f"{name} {j}", _e(ours["mae"][j]), _e(theirs["mae"][j]),
                         _e(ours["torque_rms"][j]), _e(theirs["torque_rms"][j]), _e(load[j])])
    return [*_grid(head, rows),
            f"Load: the joint torque that holds {beside} against the specific force on its "
            f"off-centre masses at the angles flown (gravity, the base's heave, sway and surge, "
            f"the swing of O); the same controllers fly both gimbals.", ""]


#: Stands for the row's joint in a METRICS_COLUMNS path.
_JOINT = object()
#: metrics.csv: (column, unit or "", what it is, the keys that lead to it in a
#: controller's figures, _JOINT standing for the row's joint).
METRICS_COLUMNS = (
    ("controller", "", "controller flown", None),
    ("joint", "", "joint, by the gimbal's names (roll, pitch, yaw on the paper's)", None),
    ("status", "", "ok, or diverged (the other columns then empty)", None),
    ("mae_rad", "rad", "mean absolute tracking error, Eq. (43)", ("mae", _JOINT)),
    ("rmse_rad", "rad", "root mean square tracking error", ("rmse", _JOINT)),
    ("max_abs_error_rad", "rad", "largest |tracking error|", ("max_abs", _JOINT)),
    ("torque_rms_Nm", "N m", "RMS of the torque over every step", ("torque_rms", _JOINT)),
    ("torque_peak_Nm", "N m", "largest |torque| over every step", ("torque_peak", _JOINT)),
    ("torque_tv_Nm_s", "N m/s", "total variation of the torque per second", ("chattering", _JOINT)),
    ("torque_hf_share", "-", "share of the torque's power above metrics.hf_cutoff",
     ("torque_hf_share", _JOINT)),
    ("at_limit_share", "-", "share of the time at the torque limit (empty: no limit)",
     ("health", "joints", _JOINT, "at_limit_share")),
    ("switching_rate_hz", "1/s", "torque swings per second (health)",
     ("health", "joints", _JOINT, "switching_rate_hz")),
    ("oscillation", "", "limit_cycle, chattering or empty (health)",
     ("health", "joints", _JOINT, "oscillation")),
    ("pointing_mean_rad", "rad", "mean line-of-sight pointing error (per controller)",
     ("pointing_error_mean",)),
    ("pointing_max_rad", "rad", "largest line-of-sight pointing error (per controller)",
     ("pointing_error_max",)),
    ("problems", "", "kinds of health problem on this joint, ';'-separated", None),
)


def metrics_rows(payload: dict[str, Any]) -> list[list[Any]]:
    """One row per controller and joint (see :data:`METRICS_COLUMNS`)."""
    rows = []
    joints = tuple(payload.get("gimbal", {}).get("joints", AXES))
    for name, f in payload["controllers"].items():
        for axis in joints:
            row: list[Any] = []
            for column, _, _, path in METRICS_COLUMNS:
                if column == "controller":
                    row.append(name)
                elif column == "joint":
                    row.append(axis)
                elif column == "status":
                    row.append(f.get("status", "ok"))
                elif column == "problems":
                    kinds = [p["kind"] for p in (f.get("health") or {}).get("problems", [])
                             if axis in p["where"]]
                    row.append(";".join(kinds))
                elif f.get("status", "ok") != "ok":
                    row.append("")
                else:
                    value: Any = f
                    for key in path:
                        value = value[axis if key is _JOINT else key]
                    row.append("" if value is None else value)
            rows.append(row)
    return rows


def write_metrics_csv(path: Path, payload: dict[str, Any]) -> list[Path]:
    """metrics.csv (one row per controller and joint) and its sidecar metrics.csv.json
    (the columns' meanings and the record)."""
    from ..simulate import sidecar_path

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
