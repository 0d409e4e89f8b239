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
    p.add_argument("--hardware", action="store_true",
                   help="also fly each controller's embedded C, sampled, through the config's "
                        "[hardware] sensors and motor: rows C@hardware")
    p.add_argument("--tuned", type=Path, nargs="?", const=Path("out"), default=None,
                   metavar="DIR",
                   help="add rows tuned_pid and tuned_afsmc, flown with the gains of "
                        "DIR/tuned_pid.toml and DIR/tuned_afsmc.toml (written by `isp tune`; "
                        "default DIR: out)")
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
    runs = [(name, name, config) for name in CONTROLLERS]
    if args.tuned is not None:
        runs += tuned_runs(args.tuned, config)
    specs = {name: RunSpec.build(controller, run_config, duration=args.duration,
                                 step=args.step, motion=motion)
             for name, controller, run_config in runs}
    duration = specs[CONTROLLERS[0]].duration
    skip = args.skip if args.skip is not None else config.metrics.skip
    if not 0 <= skip < duration:
        raise SettingError("metrics.skip", f"must be in [0, duration), got {skip:g}")
    out_dir = args.out if args.out is not None else (Path("out") if args.plots else None)
    if out_dir is not None and out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"{out_dir}: --out must be a folder, and this is a file")
    motion = RatesMemo(motion)  # the same grid for every controller: evaluate it once

    results = {}
    for index, (name, _, _) in enumerate(runs, start=1):
        progress = Progress(f"compare {name} ({index}/{len(runs)})")
        try:
            results[name] = fly(specs[name], motion, progress=progress)
        except SimulationDiverged as exc:
            raise SimulationDiverged(f"{name}: {exc}") from None
        finally:
            progress.close()
    diverged = {}
    if args.hardware:
        diverged = _hardware_rows(results, motion, duration, config, args.step)
    figures = {name: compute_metrics(result, skip=skip, hf_cutoff=config.metrics.hf_cutoff)
               for name, result in results.items()}
    from ..analysis.fuzzy_usage import fuzzy_usage
    usages = {name: fuzzy_usage(results[name], specs[name].law_params)
              for name, controller, _ in runs if controller == "afsmc"}
    for name, usage in usages.items():
        figures[name]["fuzzy_usage"] = usage
    payload = comparison_payload(args.motion, duration, figures, results, motion, config)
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
            from ..plots import write_plots
            written += write_plots(results, motion, out_dir)
            from ..analysis.figures import plot_fuzzy_usage
            written.append(plot_fuzzy_usage(results, usages, out_dir / "fuzzy_usage.png"))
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


#: Controllers `--tuned` adds, each flown with the gains of DIR/tuned_<controller>.toml.
TUNED = ("pid", "afsmc")


def tuned_runs(folder: Path, config: Config) -> list[tuple[str, str, Config]]:
    """(row name, controller, config) of each tuned row: the tuned file's gains, else ``config``."""
    from dataclasses import replace

    runs = []
    for controller in TUNED:
        path = folder / f"tuned_{controller}.toml"
        if not path.is_file():
            raise UserError(f"{path}: no tuned gains; run `isp tune --controller {controller} "
                            f"--motion M --duration S --out {path}` first")
        tuned = getattr(load_config(path), controller)
        runs.append((f"tuned_{controller}", controller, replace(config, **{controller: tuned})))
    return runs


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
    if "tuned_afsmc" in figures and "tuned_pid" in figures:
        payload["reduction_percent_tuned_afsmc_vs_tuned_pid"] = reduction_percent(
            figures["tuned_pid"]["mae"], figures["tuned_afsmc"]["mae"])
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
        base, _, variant = name.partition("@")
        label = base.upper() + (f"@{variant}" if variant else "")
        rows.append([f"{label} (ours, {motion_name})",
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
                *([[f"ours, both tuned ({motion_name})",
                    *("-" if tuned[c] is None else f"{tuned[c]:.0f}" for c in PAPER_COLUMNS)]]
                  if (tuned := payload.get("reduction_percent_tuned_afsmc_vs_tuned_pid"))
                  else []),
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
    for name, f in figures.items():
        if "fuzzy_usage" in f:
            from ..analysis.fuzzy_usage import format_usage
            lines += [*format_usage(name, f["fuzzy_usage"]), ""]
    for name, why in payload.get("diverged", {}).items():
        lines.append(f"{name}: diverged: {why}")
    if "hardware" in payload:
        lines.append("C@hardware: the embedded C controller, sampled, through the [hardware] sensors "
                     "and motor; errors against the true line of sight.")
    lines.append("Paper values: Table 1 and Section 4 of the paper, whose simulation is driven by a "
                 "measured boat motion that is not published; ours are synthetic or your log.")
    return "\n".join(lines) + "\n"


def _grid(head: list[str], rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]

    def fmt(cells):
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    return [fmt(head), "  ".join("-" * w for w in widths), *(fmt(r) for r in rows)]
