"""`isp compare`: every controller on the same base motion; the paper's Table 1 beside ours.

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
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Config
from ..errors import SimulationDiverged, UserError
from ..files import ensure_folder, write_text_atomic
from ..paper_values import REDUCTION_PERCENT_EXPERIMENT, REDUCTION_PERCENT_SIMULATION, TABLE1_MAE, paper_row
from ..params import AXES, CONTROLLERS
from ..run_spec import RunSpec, SettingError
from .gimbal_option import add_gimbal_argument, gimbal_and_config

#: Table 1 prints its columns in this order; we keep it for the paper-shaped table.
PAPER_COLUMNS = ("yaw", "pitch", "roll")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "compare", help="every controller on the same motion: the paper's Table 1 beside ours")
    p.add_argument("--motion", required=True, help="sine, boat or csv:PATH")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time [s] (default: the config's, 60 s)")
    p.add_argument("--step", type=float, default=None, help="RK4 step [s] (default 1e-4)")
    p.add_argument("--config", type=Path, default=None, help="TOML file (see `isp config`)")
    p.add_argument("--skip", type=float, default=None,
                   help="leave the first SKIP seconds out of the metrics (default 0, as the paper)")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--out", type=Path, default=None,
                   help="folder for compare.json, compare.txt and (with --plots) the figures")
    p.add_argument("--plots", action="store_true",
                   help="write the figures as PNG into --out (default folder: out)")
    p.add_argument("--hardware", action="store_true",
                   help="also fly each controller's embedded C, sampled, through the config's "
                        "[hardware] sensors and motor: rows C@hardware")
    add_gimbal_argument(p)
    p.add_argument("--beside", default=None, metavar="NAME|FILE",
                   help="also fly every controller, with the same parameters, on this gimbal "
                        "(same joints): its figures beside, and what its imbalance costs")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    # Heavy imports only when a comparison is asked for (`isp --help` stays quick).
    from ..metrics import compute_metrics
    from ..motion import RatesMemo, motion_from_spec
    from ..progress import Progress
    from ..simulate import fly

    gimbal, config = gimbal_and_config(args)
    if args.hardware and not gimbal.is_paper:
        raise UserError(f"--hardware flies the paper's gimbal only, not {gimbal.name}")
    beside = _beside_gimbal(args.beside, gimbal)
    motion = motion_from_spec(args.motion, config)
    # Every run is specified and checked before the first one flies.
    specs = {name: RunSpec.build(name, config, duration=args.duration, step=args.step,
                                 motion=motion, gimbal=gimbal) for name in CONTROLLERS}
    if beside is not None and specs[CONTROLLERS[0]].plant != "full":
        raise UserError("--beside flies the full plant; the simplified one (the paper's Eq. 12) "
                        "has no second gimbal")
    beside_specs = {name: dataclasses.replace(spec, gimbal_model=beside)
                    for name, spec in specs.items()} if beside is not None else {}
    duration = specs[CONTROLLERS[0]].duration
    skip = args.skip if args.skip is not None else config.metrics.skip
    if not 0 <= skip < duration:
        raise SettingError("metrics.skip", f"must be in [0, duration), got {skip:g}")
    out_dir = args.out if args.out is not None else (Path("out") if args.plots else None)
    if out_dir is not None and out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"{out_dir}: --out must be a folder, and this is a file")
    motion = RatesMemo(motion)  # the same grid for every controller: evaluate it once

    results = {}
    for index, name in enumerate(CONTROLLERS, start=1):
        progress = Progress(f"compare {name} ({index}/{len(CONTROLLERS)})")
        try:
            results[name] = fly(specs[name], motion, progress=progress)
        except SimulationDiverged as exc:
            raise SimulationDiverged(f"{name}: {exc}") from None
        finally:
            progress.close()
    beside_results = {}
    for index, name in enumerate(beside_specs, start=1):
        progress = Progress(f"compare {name} on {beside.name} ({index}/{len(beside_specs)})")
        try:
            beside_results[name] = fly(beside_specs[name], motion, progress=progress)
        except SimulationDiverged as exc:
            raise SimulationDiverged(f"{name} on {beside.name}: {exc}") from None
        finally:
            progress.close()
    diverged = {}
    if args.hardware:
        diverged = _hardware_rows(results, motion, duration, config, args.step)
    figures = {name: compute_metrics(result, skip=skip, hf_cutoff=config.metrics.hf_cutoff,
                                     gimbal=gimbal)
               for name, result in results.items()}
    payload = comparison_payload(args.motion, duration, figures, results, motion, config, gimbal)
    if beside is not None:
        payload["beside"] = beside_payload(gimbal, beside, results, beside_results, skip, config)
    if args.hardware:
        payload["hardware"] = config.to_dict()["hardware"]
        payload["diverged"] = diverged
    try:
        text_json = json.dumps(payload, indent=2, allow_nan=False) + "\n"
    except ValueError:
        raise UserError("a figure came out non-finite (a run that blew up without diverging?); "
                        "try a smaller --step") from None
    table = format_table(payload)

    if out_dir is not None:
        ensure_folder(out_dir)
        written = [write_text_atomic(out_dir / "compare.json", text_json),
                   write_text_atomic(out_dir / "compare.txt", table)]
        if args.plots:
            from ..plots import plot_beside, write_plots
            written += write_plots(results, motion, out_dir, paper_values=gimbal.paper_chain)
            if beside is not None:
                written.append(plot_beside(gimbal, beside, results, beside_results,
                                           config.gimbal, out_dir / "gimbal_beside.png"))
        for path in written:
            print(f"wrote {path}", file=sys.stderr)
    sys.stdout.write(text_json if args.json else table)
    return 1 if diverged else 0


def _hardware_rows(results: dict, motion, duration: float, config: Config,
                   step: float | None) -> dict[str, str]:
    """Add ``C@hardware`` to ``results`` for each controller: the embedded C through the
    [hardware] sensors and motor. A row that diverges is left out and returned, with why."""
    from ..hardware import simulate_hardware
    from ..progress import Progress

    diverged = {}
    for index, name in enumerate(CONTROLLERS, start=1):
        row = f"{name}@hardware"
        progress = Progress(f"compare {row} ({index}/{len(CONTROLLERS)})")
        try:
            results[row] = simulate_hardware(name, motion, duration, config, step=step,
                                              progress=progress)
        except SimulationDiverged as exc:
            diverged[row] = str(exc)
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
                   config: Config) -> dict[str, Any]:
    """The ``beside`` object: the second gimbal, its figures, and per controller and joint
    the RMS of the load torque the specific force puts on each gimbal along its run."""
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
    }


def comparison_payload(motion_spec: str, duration: float, figures: dict[str, dict],
                       results: dict, motion, config: Config, gimbal=None) -> dict[str, Any]:
    """The contract's object, with the paper's values (on the paper's chain) and the
    settings beside it; ``gimbal`` (a ``GimbalModel``, None: the paper's) is described."""
    from ..metrics import reduction_percent

    first = next(iter(results.values()))
    payload: dict[str, Any] = {
        "motion": motion_spec,
        "duration_s": float(duration),
        "controllers": figures,
    }
    if gimbal is not None:
        payload["gimbal"] = gimbal.describe()
    if "afsmc" in figures and "pid" in figures:
        payload["reduction_percent_afsmc_vs_pid"] = reduction_percent(
            figures["pid"]["mae"], figures["afsmc"]["mae"])
    if gimbal is None or gimbal.paper_chain:
        payload["paper"] = {
            "table1_mae": {row: dict(values) for row, values in TABLE1_MAE.items()},
            "reduction_percent_simulation": dict(REDUCTION_PERCENT_SIMULATION),
            "reduction_percent_experiment": dict(REDUCTION_PERCENT_EXPERIMENT),
        }
    payload["settings"] = {
        "step_s": first.metadata.get("step_s"),
        "log_every": first.metadata.get("log_every"),
        "plant": first.metadata.get("plant"),
        "backend": first.metadata.get("backend"),
        "motion": motion.describe(),
    }
    return payload


def _e(value: float | None) -> str:
    return "-" if value is None else f"{value:.2e}"


def format_table(payload: dict[str, Any]) -> str:
    """The paper's Table 1 (columns Yaw, Pitch, Roll) with our rows beside its rows, on the
    paper's chain; on any other gimbal our rows alone, a column per joint (state order)."""
    figures = payload["controllers"]
    motion = payload["motion"]
    motion_name = "sine" if motion == "sine" else ("boat" if motion == "boat" else "csv")
    paper = "paper" in payload
    joints = tuple(payload.get("gimbal", {}).get("joints", AXES))
    columns = PAPER_COLUMNS if paper else joints
    head = ["Algorithm", *(c.capitalize() + " [rad]" for c in columns)]
    rows: list[list[str]] = []
    for name in figures:
        base, _, variant = name.partition("@")
        label = base.upper() + (f"@{variant}" if variant else "")
        rows.append([f"{label} (ours, {motion_name})",
                     *(_e(figures[name]["mae"][c]) for c in columns)])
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
                ["paper, simulation (boat)", *(f"{REDUCTION_PERCENT_SIMULATION[c]:.0f}"
                                        for c in PAPER_COLUMNS)],
                ["paper, experiments (boat)", *(f"{REDUCTION_PERCENT_EXPERIMENT[c]:.0f}"
                                         for c in PAPER_COLUMNS)]]
        lines += [*_grid(head, rows), ""]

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
            f"torque power > {next(iter(figures.values()))['hf_cutoff_hz']:g} Hz [%] ({initials})"]
    rows = []
    for name, f in figures.items():
        share = "/".join("-" if f["torque_hf_share"][a] is None
                         else f"{100 * f['torque_hf_share'][a]:.2g}" for a in joints)
        rows.append([name, _e(f["pointing_error_mean"]), _e(f["pointing_error_max"]), share])
    lines += [*_grid(head, rows), ""]
    if "beside" in payload:
        lines += _beside_table(payload, joints)
    for name, why in payload.get("diverged", {}).items():
        lines.append(f"{name}: diverged: {why}")
    if "hardware" in payload:
        lines.append("C@hardware: the embedded C controller, sampled, through the [hardware] sensors "
                     "and motor; errors against the true line of sight.")
    if paper:
        lines.append("Paper values: Table 1 and Section 4 of the paper, whose simulation is driven "
                     "by a measured boat motion that is not published; ours are synthetic or your "
                     "log.")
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


def _grid(head: list[str], rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]

    def fmt(cells):
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    return [fmt(head), "  ".join("-" * w for w in widths), *(fmt(r) for r in rows)]
