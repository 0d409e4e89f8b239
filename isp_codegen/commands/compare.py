"""`isp compare`: every controller on the same base motion; the paper's Table 1 beside ours."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ..config import Config, load_config
from ..errors import SimulationDiverged, UserError
from ..files import ensure_folder, write_text_atomic
from ..paper_values import REDUCTION_PERCENT_EXPERIMENT, REDUCTION_PERCENT_SIMULATION, TABLE1_MAE, paper_row
from ..params import AXES, CONTROLLERS
from ..run_spec import RunSpec, SettingError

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
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    # Heavy imports only when a comparison is asked for (`isp --help` stays quick).
    from ..metrics import compute_metrics
    from ..motion import RatesMemo, motion_from_spec
    from ..progress import Progress
    from ..simulate import fly

    config = load_config(args.config)
    motion = motion_from_spec(args.motion, config)
    # Every run is specified and checked before the first one flies.
    specs = {name: RunSpec.build(name, config, duration=args.duration, step=args.step,
                                 motion=motion) for name in CONTROLLERS}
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
    figures = {name: compute_metrics(result, skip=skip, hf_cutoff=config.metrics.hf_cutoff)
               for name, result in results.items()}
    payload = comparison_payload(args.motion, duration, figures, results, motion, config)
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
            from ..plots import write_plots
            written += write_plots(results, motion, out_dir)
        for path in written:
            print(f"wrote {path}", file=sys.stderr)
    sys.stdout.write(text_json if args.json else table)
    return 0


def comparison_payload(motion_spec: str, duration: float, figures: dict[str, dict],
                       results: dict, motion, config: Config) -> dict[str, Any]:
    """The contract's object, with the paper's values and the settings beside it."""
    from ..metrics import reduction_percent

    first = next(iter(results.values()))
    payload: dict[str, Any] = {
        "motion": motion_spec,
        "duration_s": float(duration),
        "controllers": figures,
    }
    if "afsmc" in figures and "pid" in figures:
        payload["reduction_percent_afsmc_vs_pid"] = reduction_percent(
            figures["pid"]["mae"], figures["afsmc"]["mae"])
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
    """The paper's Table 1 (columns Yaw, Pitch, Roll) with our rows beside its rows."""
    figures = payload["controllers"]
    motion = payload["motion"]
    motion_name = "sine" if motion == "sine" else ("boat" if motion == "boat" else "csv")
    head = ["Algorithm", *(c.capitalize() + " [rad]" for c in PAPER_COLUMNS)]
    rows: list[list[str]] = []
    for name in figures:
        rows.append([f"{name.upper()} (ours, {motion_name})",
                     *(_e(figures[name]["mae"][c]) for c in PAPER_COLUMNS)])
        row = paper_row(name, motion_name)
        if row is not None:
            rows.append([f"  paper: {row}", *(_e(TABLE1_MAE[row][c]) for c in PAPER_COLUMNS)])
    lines = [f"Mean absolute error, Eq. (43): {motion}, {payload['duration_s']:g} s "
             f"(shaped as the paper's Table 1)", *_grid(head, rows), ""]

    if "reduction_percent_afsmc_vs_pid" in payload:
        ours = payload["reduction_percent_afsmc_vs_pid"]
        head = ["Error reduction, AFSMC vs PID", *(c.capitalize() + " [%]" for c in PAPER_COLUMNS)]
        rows = [[f"ours ({motion_name})", *("-" if ours[c] is None else f"{ours[c]:.0f}"
                                            for c in PAPER_COLUMNS)],
                ["paper, simulation (boat)", *(f"{REDUCTION_PERCENT_SIMULATION[c]:.0f}"
                                        for c in PAPER_COLUMNS)],
                ["paper, experiments (boat)", *(f"{REDUCTION_PERCENT_EXPERIMENT[c]:.0f}"
                                         for c in PAPER_COLUMNS)]]
        lines += [*_grid(head, rows), ""]

    head = ["Ours, per axis [roll, pitch, yaw]", "RMSE [rad]", "max |e| [rad]",
            "torque RMS [N m]", "peak [N m]", "TV [N m/s]"]
    rows = []
    for name, f in figures.items():
        for axis in AXES:
            rows.append([f"{name} {axis}", _e(f["rmse"][axis]),
                         _e(f["max_abs"][axis]), _e(f["torque_rms"][axis]),
                         _e(f["torque_peak"][axis]), _e(f["chattering"][axis])])
    lines += [*_grid(head, rows), ""]
    head = ["Ours", "pointing mean [rad]", "pointing max [rad]",
            f"torque power > {next(iter(figures.values()))['hf_cutoff_hz']:g} Hz [%] (r/p/y)"]
    rows = []
    for name, f in figures.items():
        share = "/".join("-" if f["torque_hf_share"][a] is None
                         else f"{100 * f['torque_hf_share'][a]:.2g}" for a in AXES)
        rows.append([name, _e(f["pointing_error_mean"]), _e(f["pointing_error_max"]), share])
    lines += [*_grid(head, rows), ""]
    lines.append("Paper values: Table 1 and Section 4 of the paper, whose simulation is driven by a "
                 "measured boat motion that is not published; ours are synthetic or your log.")
    return "\n".join(lines) + "\n"


def _grid(head: list[str], rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]

    def fmt(cells):
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    return [fmt(head), "  ".join("-" * w for w in widths), *(fmt(r) for r in rows)]
