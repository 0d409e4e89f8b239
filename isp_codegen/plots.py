"""Figures of a comparison: base motion, tracking errors, torques, MAE bars, chattering.

matplotlib with the Agg backend (no display needed), PNG files, every axis
labelled with its unit. The figures follow the paper's: Fig. 4 (base motion),
Fig. 5 (tracking error), Fig. 6a (control torques); the MAE bars put the
paper's Table 1 beside ours (on the paper's chain). Rows of the per-joint
figures are the gimbal's joints, named as in its file (``Result.joints``);
:func:`plot_beside` sets a second gimbal's torques beside the first's.

Each file is drawn into a temporary file in the output folder and moved into
place (``os.replace``), so an interrupted run leaves no half-written PNG.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .files import atomic_write
from .paper_values import TABLE1_MAE, paper_row
from .params import AXES

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from .motion import Motion

#: Colours per controller, the same in every figure.
COLORS = {"afsmc": "tab:blue", "pid": "tab:red", "smc": "tab:green"}
LABELS = {"afsmc": "AFSMC (adaptive fuzzy sliding mode)", "pid": "PID", "smc": "SMC"}
AXIS_LABELS = {"roll": "roll (phi)", "pitch": "pitch (theta)", "yaw": "yaw (psi)"}
#: Length of the chattering zoom window [s], and the start-up it avoids [s].
ZOOM_WINDOW = 0.2
ZOOM_AVOID_START = 1.0
#: Averaging window of the torque difference in :func:`plot_beside` [s]: many switching
#: periods of smc (a step each), a small fraction of the sea's periods (seconds).
BESIDE_SMOOTHING = 0.02
#: A torque difference this many times the load's range gets its axis clipped to the load.
BESIDE_CLIP = 5.0
DPI = 120


def _pyplot():
    import matplotlib
    matplotlib.use("Agg", force=True)   # headless: never try to open a window
    import matplotlib.pyplot as plt
    return plt


def _save(fig: Figure, path: Path) -> Path:
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=DPI, format="png"))
    finally:
        _pyplot().close(fig)


def _label(name: str) -> str:
    return LABELS.get(name, name)


def plot_base_motion(results: dict, motion: Motion, path: Path) -> Path:
    """Base attitude [deg] and body rates [deg/s] (the paper's Fig. 4)."""
    plt = _pyplot()
    result = next(iter(results.values()))
    t = result.t
    attitude = motion.attitude(t)
    rows = 2 if attitude is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(10, 3.2 * rows + 0.6), sharex=True, squeeze=False)
    axes = axes[:, 0]
    if attitude is not None:
        for k, axis in enumerate(AXES):
            axes[0].plot(t, np.degrees(attitude[:, k]), label=AXIS_LABELS[axis], lw=1)
        axes[0].set_ylabel("base attitude [deg]")
        axes[0].set_title("Base attitude (ZYX Euler angles of B)")
        axes[0].legend(loc="upper right", ncol=3, fontsize="small")
    for k, name in enumerate(("p", "q", "r")):
        axes[-1].plot(t, np.degrees(result.w[:, k]), label=f"{name} (about {'xyz'[k]} of B)", lw=1)
    axes[-1].set_ylabel("base body rate [deg/s]")
    axes[-1].set_title("Base body rates w = [p, q, r] in B")
    axes[-1].legend(loc="upper right", ncol=3, fontsize="small")
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"Base motion: {motion.name}")
    fig.tight_layout()
    return _save(fig, path)


def _joints(results: dict) -> tuple[str, ...]:
    return tuple(getattr(next(iter(results.values())), "joints", AXES))


def _controller_grid(names: list[str], sharex: bool = True, rows: int = 3):
    """A figure with one row per joint and one column per controller."""
    plt = _pyplot()
    return plt.subplots(rows, len(names), figsize=(4.2 * len(names) + 1, 2.5 * rows),
                        sharex=sharex, squeeze=False)


def _finish_grid(fig: Figure, axes, quantity: str, title: str,
                 joints: tuple[str, ...] = AXES) -> None:
    """Grid lines, "<joint> <quantity>" on the first column, time on the bottom row, title."""
    for k, axis in enumerate(joints):
        axes[k, 0].set_ylabel(f"{axis} {quantity}")
        for ax in axes[k]:
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()


def plot_tracking_error(results: dict, path: Path) -> Path:
    """Tracking error e = q - q_ref per axis (rows) for each controller (columns), in mrad.

    Each panel has its own scale: the controllers' errors differ by an order of
    magnitude, and a shared scale would flatten the best one (the paper's Fig. 5
    shows one controller).
    """
    joints = _joints(results)
    fig, axes = _controller_grid(list(results), rows=len(joints))
    for j, (name, result) in enumerate(results.items()):
        for k, axis in enumerate(joints):
            ax = axes[k, j]
            ax.plot(result.t, 1e3 * result.e[:, k], color=COLORS.get(name), lw=0.8)
            mae = np.mean(np.abs(result.e[:, k]))
            ax.set_title(f"{name}: {axis}, MAE {mae:.2e} rad", fontsize="small")
    _finish_grid(fig, axes, "error [mrad]", "Tracking error e = q - q_ref (cf. the paper's Fig. 5)",
                 joints)
    return _save(fig, path)


def torque_band(result) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Torque to draw: (t, mean, spread) per log interval [s, N m, N m], shapes (n,), (n, 3).

    With the simulator's per-step statistics, the mean is what the plant
    integrated over each interval and the spread the standard deviation of the
    torque inside it, so a torque that switches every step shows as a band rather
    than aliasing into a misleading line. Without them, the logged samples and
    no spread.
    """
    extras = getattr(result, "extras", None) or {}
    if "tau_step_mean" in extras:
        mean, ms = np.asarray(extras["tau_step_mean"]), np.asarray(extras["tau_step_ms"])
        rows = np.all(np.isfinite(mean), axis=1)
        if np.count_nonzero(rows) >= 2:
            spread = np.sqrt(np.maximum(ms[rows] - mean[rows] ** 2, 0.0))
            return np.asarray(result.t)[rows], mean[rows], spread
    tau = np.asarray(result.tau)
    return np.asarray(result.t), tau, np.zeros_like(tau)


def _draw_torque(ax, t, mean, spread, color, **line):
    ax.plot(t, mean, color=color, **line)
    if np.any(spread > 0):
        ax.fill_between(t, mean - spread, mean + spread, color=color, alpha=0.3, lw=0,
                        label="±1 std inside each log interval")


def plot_torques(results: dict, path: Path) -> Path:
    """Control torque per axis (rows) for each controller (columns) [N m] (the paper's Fig. 6a).

    Each panel has its own scale, for the same reason as the tracking errors. The
    line is the torque averaged over each log interval, the band its spread inside
    the interval (see :func:`torque_band`).
    """
    joints = _joints(results)
    fig, axes = _controller_grid(list(results), rows=len(joints))
    for j, (name, result) in enumerate(results.items()):
        t, mean, spread = torque_band(result)
        for k, axis in enumerate(joints):
            _draw_torque(axes[k, j], t, mean[:, k], spread[:, k], COLORS.get(name), lw=0.7)
            rms = np.sqrt(np.mean(mean[:, k] ** 2 + spread[:, k] ** 2))
            axes[k, j].set_title(f"{name}: {axis}, RMS {rms:.2e} N m", fontsize="small")
    _finish_grid(fig, axes, "torque [N m]", "Control torques (cf. the paper's Fig. 6a): mean "
                 "over each log interval, band ±1 std inside it", joints)
    return _save(fig, path)


def plot_mae_bars(results: dict, motion_name: str, path: Path,
                  paper_values: bool = True) -> Path:
    """MAE per joint per controller, ours solid and the paper's Table 1 hatched (on the
    paper's chain, ``paper_values``), log scale."""
    plt = _pyplot()
    joints = _joints(results)
    bars: list[tuple[str, dict[str, float], dict]] = []
    for name, result in results.items():
        mae = np.mean(np.abs(result.e), axis=0)
        bars.append((f"{name} (ours)", dict(zip(joints, mae)),
                     {"color": COLORS.get(name)}))
    for name in results if paper_values else ():
        row = paper_row(name, motion_name)
        if row is not None:
            bars.append((f"{name}: paper, {row}", TABLE1_MAE[row],
                         {"color": COLORS.get(name), "alpha": 0.45, "hatch": "//",
                          "edgecolor": "black"}))
    fig, ax = plt.subplots(figsize=(10, 5.8))
    width = 0.8 / len(bars)
    x = np.arange(len(joints))
    for i, (label, values, style) in enumerate(bars):
        heights = [values[axis] for axis in joints]
        ax.bar(x + (i - (len(bars) - 1) / 2) * width, heights, width, label=label, **style)
    ax.set_yscale("log")
    ax.set_xticks(x, [AXIS_LABELS.get(a, a) for a in joints])
    ax.set_ylabel("mean absolute error [rad] (log scale)")
    ax.set_title(f"MAE per joint (Eq. 43), {motion_name} motion"
                 + ("; hatched: the paper's Table 1" if paper_values else ""))
    ax.grid(True, axis="y", which="both", alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", ncol=3, fontsize="small")
    fig.tight_layout(rect=(0, 0.12, 1, 1))   # room below the axes for the legend
    return _save(fig, path)


def zoom_window(t: np.ndarray, tau: np.ndarray, window: float = ZOOM_WINDOW,
                avoid_start: float = ZOOM_AVOID_START) -> tuple[float, float]:
    """The ``window`` [s] of one run where its torque varies most (sum of |d tau| over axes).

    The first ``avoid_start`` seconds are passed over (the start-up transient is
    not chattering) when the run is long enough.
    """
    dt = (t[-1] - t[0]) / max(t.size - 1, 1)
    width = max(2, int(round(window / dt)))
    if t.size <= width + 1:
        return float(t[0]), float(t[-1])
    variation = np.abs(np.diff(tau, axis=0)).sum(axis=1)
    running = np.convolve(variation, np.ones(width), mode="valid")
    first = int(np.searchsorted(t, t[0] + avoid_start)) if t[-1] - t[0] > 2 * avoid_start else 0
    first = min(first, running.size - 1)
    start = first + int(np.argmax(running[first:]))
    return float(t[start]), float(t[min(start + width, t.size - 1)])


def plot_chattering_zoom(results: dict, path: Path) -> Path:
    """A short window of each controller's torque (columns), each logged sample marked.

    The window is, for each controller, where its torque varies most: if it
    chatters anywhere, it shows there.
    """
    joints = _joints(results)
    fig, axes = _controller_grid(list(results), sharex=False, rows=len(joints))
    for j, (name, result) in enumerate(results.items()):
        t, mean, spread = torque_band(result)
        start, end = zoom_window(t, mean + spread)
        keep = (t >= start) & (t <= end)
        for k, axis in enumerate(joints):
            _draw_torque(axes[k, j], t[keep], mean[keep, k], spread[keep, k], COLORS.get(name),
                         lw=0.8, marker=".", ms=2.5)
            axes[k, j].set_title(f"{name}: {axis}, {start:.2f}-{end:.2f} s", fontsize="small")
    t = next(iter(results.values())).t
    dt_ms = 1e3 * (t[1] - t[0]) if t.size > 1 else float("nan")
    _finish_grid(fig, axes, "torque [N m]",
                 f"Torque zoom: {ZOOM_WINDOW:g} s where each controller's torque varies most "
                 f"(dots: means over each {dt_ms:.3g} ms log interval; band: ±1 std inside it)",
                 joints)
    return _save(fig, path)


def plot_beside(gimbal, beside, results: dict, beside_results: dict, paper_bodies,
                path: Path) -> Path:
    """Each controller's torque on ``beside`` minus its torque on ``gimbal`` (columns), per
    joint (rows), against the load each gimbal's imbalance puts on the joint.

    The load (``GimbalModel.load_torque``) is the torque that holds a gimbal still against
    the specific force on its off-centre masses at the angles flown. When the two gimbals
    differ only in their balance, the difference of the torques follows the difference
    of the loads: the controller supplies the imbalance's torque. The torque difference
    is averaged over :data:`BESIDE_SMOOTHING` so that a switching law's chattering, which
    falls at other instants on each gimbal, does not hide it.

    Parameters
    ----------
    gimbal, beside : GimbalModel
        The two gimbals, of the same joints.
    results, beside_results : dict[str, Result]
        The runs of the same controllers on each, on the same motion and time grid.
    paper_bodies : Gimbal
        The config's [gimbal] (the bodies of the ``paper`` preset).
    """
    joints = gimbal.joints
    names = [name for name in beside_results if name in results]
    fig, axes = _controller_grid(names, rows=len(joints))
    for j, name in enumerate(names):
        ours, theirs = results[name], beside_results[name]
        _, mean_ours, _ = torque_band(ours)
        t, mean_theirs, _ = torque_band(theirs)
        n = min(len(mean_ours), len(mean_theirs))
        dt = (t[-1] - t[0]) / max(t.size - 1, 1)
        window = np.ones(max(1, int(round(BESIDE_SMOOTHING / dt)))) if dt > 0 else np.ones(1)
        # Each sample's count of neighbours: the mean stays a mean at both ends.
        counts = np.convolve(np.ones(n), window, mode="same")
        load = (beside.load_torque(theirs.q, theirs.specific_force,
                                   beside.body_parameters(paper_bodies))
                - gimbal.load_torque(ours.q, ours.specific_force,
                                     gimbal.body_parameters(paper_bodies)))
        for k, joint in enumerate(joints):
            ax = axes[k, j]
            difference = np.convolve(mean_theirs[:n, k] - mean_ours[:n, k], window,
                                     mode="same") / counts
            ax.plot(t[:n], difference, color=COLORS.get(name), lw=0.8,
                    label=f"torque difference ({1e3 * BESIDE_SMOOTHING:g} ms mean)")
            ax.plot(theirs.t, load[:, k], color="black", lw=0.8, ls="--",
                    label="load difference (imbalance)")
            title = f"{name}: {joint}"
            low, high = float(np.min(load[:, k])), float(np.max(load[:, k]))
            span = max(high - low, 0.1 * max(abs(low), abs(high)), 1e-12)
            if np.ptp(difference) > BESIDE_CLIP * span:
                # A switching law's chattering would flatten the load into a line.
                ax.set_ylim(low - span, high + span)
                title += " (axis clipped to the load: chattering beyond)"
            ax.set_title(title, fontsize="small")
        axes[0, j].legend(loc="upper right", fontsize="x-small")
    _finish_grid(fig, axes, "torque [N m]",
                 f"Torque on {beside.name} minus torque on {gimbal.name}, same controllers, "
                 f"beside the difference of their imbalance loads", joints)
    return _save(fig, path)


def write_plots(results: dict, motion: Motion, out_dir: Path,
                paper_values: bool = True) -> list[Path]:
    """Write every figure of a comparison as PNG into ``out_dir``.

    Parameters
    ----------
    results : dict[str, Result]
        Controller name -> its run, all on the same motion and time grid.
    motion : Motion
        The base motion of the runs (its attitude, when known, is plotted).
    out_dir : Path
        Created if missing.
    paper_values : bool
        Draw the paper's Table 1 beside ours (the paper's chain only).

    Returns
    -------
    list of Path
        base_motion.png, tracking_error.png, torques.png, mae_bars.png,
        chattering_zoom.png.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [
        plot_base_motion(results, motion, out_dir / "base_motion.png"),
        plot_tracking_error(results, out_dir / "tracking_error.png"),
        plot_torques(results, out_dir / "torques.png"),
        plot_mae_bars(results, motion.name, out_dir / "mae_bars.png", paper_values),
        plot_chattering_zoom(results, out_dir / "chattering_zoom.png"),
    ]
