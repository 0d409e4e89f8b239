"""Figures of a comparison: base motion, tracking errors, torques, MAE bars, chattering.

matplotlib with the Agg backend (no display needed), PNG files, every axis
labelled with its unit. The figures follow the paper's: Fig. 4 (base motion),
Fig. 5 (tracking error), Fig. 6a (control torques); the MAE bars put the
paper's Table 1 beside ours (on the paper's chain only,
:attr:`FigureOptions.paper_values`). Rows of the per-joint figures, and the bars
of the MAE, are the gimbal's joints (2 or 3, any names), in state order and named
as in its file (``Result.joints``); :func:`plot_beside` sets a second gimbal's
torques beside the first's.

So that they stay readable on any run:

- the time series are scaled to the run after its start-up (the first
  :attr:`FigureOptions.startup` seconds): a start-up transient that would
  squash the rest is shaded and noted in the panel ("start-up off scale: peak
  ..."), not allowed to set the scale;
- a series longer than :data:`ENVELOPE_COLUMNS` x 2 points is drawn as its
  envelope per pixel column (the min-max band of each of ENVELOPE_COLUMNS bins,
  and the bins' means as a line), not as a block of overdrawn lines;
- :attr:`FigureOptions.window` draws only [T0, T1] of the run.

Every figure carries what produced it: a footer line (tool, version, generated
code stamp, command line) and the whole record (:mod:`isp_codegen.results.record`) in the
PNG's text chunk ``isp-record``. Each file is drawn in memory and written through
``files.atomic_write``, so an interrupted run leaves no half-written PNG.
"""
from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import __version__
from ..files import atomic_write
from ..paper_values import TABLE1_MAE, paper_row
from ..params import AXES

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..motion import Motion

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
#: Bins of a long series' envelope: about the pixel width of a panel at DPI (a
#: 4.2 in panel is 504 px), so each bin is a pixel column or two.
ENVELOPE_COLUMNS = 500
#: Start-up left out of the vertical scale by default [s]: the plant starts on
#: the reference at rest, and the loop's start-up kick and the adaptation's first
#: transient are over well within it at the paper's gains.
DEFAULT_STARTUP_S = 0.5
#: The scale after the start-up gets this margin on either side [share of its range].
SCALE_MARGIN = 0.05
#: File names of the figures, in the order they are drawn.
FIGURE_NAMES = ("base_motion.png", "tracking_error.png", "torques.png", "mae_bars.png",
                "chattering_zoom.png")


@dataclass(frozen=True)
class FigureOptions:
    """How the figures are drawn (see the module docstring).

    window : (T0, T1) [s] or None for the whole run.
    startup : the start-up left out of the vertical scale [s]; 0 to scale to everything.
    footer : one line of what produced the figure, printed at its bottom.
    record : the record stored in each PNG's text chunk ``isp-record`` (JSON).
    paper_values : the gimbal is the paper's chain (yaw -> pitch -> roll,
        ``GimbalModel.paper_chain``): the MAE bars draw the paper's Table 1 beside ours
        and call the joints by the paper's symbols too. False on any other gimbal.
    """

    window: tuple[float, float] | None = None
    startup: float = DEFAULT_STARTUP_S
    footer: str = ""
    record: dict[str, Any] | None = None
    paper_values: bool = True


def _pyplot():
    import matplotlib
    matplotlib.use("Agg", force=True)   # headless: never try to open a window
    import matplotlib.pyplot as plt
    return plt


def png(fig: Figure, options: FigureOptions) -> bytes:
    """The figure as PNG bytes, its footer drawn and its record in the text chunk
    ``isp-record`` (``options.record``); the figure is closed."""
    from .record import PNG_KEY

    try:
        if options.footer:
            fig.text(0.005, 0.004, _footer_text(fig, options.footer), fontsize=6.5, color="0.35",
                     ha="left", va="bottom")
        metadata = {"Software": f"isp_codegen {__version__}"}
        if options.record is not None:
            metadata[PNG_KEY] = json.dumps(options.record, allow_nan=False)
        buffer = io.BytesIO()
        fig.savefig(buffer, dpi=DPI, format="png", metadata=metadata)
        return buffer.getvalue()
    finally:
        _pyplot().close(fig)


def _save(fig: Figure, path: Path, options: FigureOptions | None = None) -> Path:
    data = png(fig, options or FigureOptions())
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def _label(name: str) -> str:
    return LABELS.get(name, name)


#: Characters of the footer a line per inch of figure width (6.5 pt type).
FOOTER_CHARS_PER_INCH = 19
#: Height of one footer line [in].
FOOTER_LINE_IN = 0.11


def _footer_text(fig: Figure, footer: str) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(footer, int(fig.get_figwidth() * FOOTER_CHARS_PER_INCH)))


def _footer_room(fig: Figure, options: FigureOptions) -> float:
    """The share of the figure's height the footer takes, from the bottom edge."""
    lines = _footer_text(fig, options.footer).count("\n") + 1 if options.footer else 0
    return (lines * FOOTER_LINE_IN + 0.04 * bool(lines)) / fig.get_figheight()


def _tight(fig: Figure, options: FigureOptions, bottom: float = 0.0) -> None:
    """tight_layout leaving room for the footer (and ``bottom`` more, a share of the height)."""
    fig.tight_layout(rect=(0, bottom + _footer_room(fig, options), 1, 1))


# --- drawing long series readably ------------------------------------------------------

def window_mask(t: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    """The samples of ``t`` inside ``window`` [s] (all of them for None)."""
    t = np.asarray(t)
    if window is None:
        return np.ones(t.shape, dtype=bool)
    return (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)


def envelope(t: np.ndarray, lo: np.ndarray, hi: np.ndarray, mid: np.ndarray,
             columns: int = ENVELOPE_COLUMNS):
    """Per-bin (t, min of lo, max of hi, mean of mid) over ``columns`` bins of equal count.

    Returns the inputs unchanged when there are no more than 2 x ``columns`` points.
    """
    n = len(t)
    if n <= 2 * columns:
        return t, lo, hi, mid
    edges = np.linspace(0, n, columns + 1).astype(int)
    starts = edges[:-1]
    return (np.add.reduceat(t, starts) / np.diff(edges), np.minimum.reduceat(lo, starts),
            np.maximum.reduceat(hi, starts), np.add.reduceat(mid, starts) / np.diff(edges))


def _draw(ax, t, mid, color, lo=None, hi=None, label=None, **line):
    """A series as a line, with a band where lo/hi differ from it; its envelope when long."""
    lo = mid if lo is None else lo
    hi = mid if hi is None else hi
    te, loe, hie, mide = envelope(np.asarray(t), np.asarray(lo), np.asarray(hi), np.asarray(mid))
    ax.plot(te, mide, color=color, label=label, **line)
    if np.any(hie > loe):
        ax.fill_between(te, loe, hie, color=color, alpha=0.3, lw=0)
    return te


def scale_after_startup(ax, t: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                        startup_end: float | None) -> None:
    """Set the vertical scale from the samples after ``startup_end`` [s]; shade and note a
    start-up that falls outside it. Nothing to do when the whole series is start-up."""
    if startup_end is None:
        return
    t, lo, hi = np.asarray(t), np.asarray(lo), np.asarray(hi)
    after = t >= startup_end
    if np.count_nonzero(after) < 2 or np.all(after):
        return
    bottom, top = float(np.min(lo[after])), float(np.max(hi[after]))
    pad = SCALE_MARGIN * (top - bottom) or max(abs(top), 1e-12) * SCALE_MARGIN
    bottom, top = bottom - pad, top + pad
    ax.set_ylim(bottom, top)
    before = ~after
    peak_low, peak_high = float(np.min(lo[before])), float(np.max(hi[before]))
    if peak_low < bottom or peak_high > top:
        ax.axvspan(float(t[0]), startup_end, color="0.85", alpha=0.6, lw=0)
        peak = peak_high if abs(peak_high) >= abs(peak_low) else peak_low
        ax.text(0.01, 0.97, f"start-up off scale (to {startup_end:g} s): peak {peak:.3g}",
                transform=ax.transAxes, fontsize="x-small", va="top", color="0.25",
                bbox={"facecolor": "white", "alpha": 0.75, "lw": 0, "pad": 1})


def _startup_end(t: np.ndarray, options: FigureOptions) -> float | None:
    """The end of the start-up [s] when it lies inside the drawn span, else None."""
    if options.startup <= 0 or len(t) < 2:
        return None
    end = float(t[0]) + options.startup
    return end if end < float(t[-1]) else None


def _window_title(options: FigureOptions) -> str:
    return "" if options.window is None else f", {options.window[0]:g}-{options.window[1]:g} s"


# --- the figures -----------------------------------------------------------------------

def figure_base_motion(results: dict, motion: Motion, options: FigureOptions) -> Figure:
    """Base attitude [deg] and body rates [deg/s] (the paper's Fig. 4)."""
    plt = _pyplot()
    result = next(iter(results.values()))
    keep = window_mask(result.t, options.window)
    t = result.t[keep]
    attitude = motion.attitude(t)
    rows = 2 if attitude is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(10, 3.2 * rows + 0.6), sharex=True, squeeze=False)
    axes = axes[:, 0]
    if attitude is not None:
        for k, axis in enumerate(AXES):
            _draw(axes[0], t, np.degrees(attitude[:, k]), f"C{k}", label=AXIS_LABELS[axis], lw=1)
        axes[0].set_ylabel("base attitude [deg]")
        axes[0].set_title("Base attitude (ZYX Euler angles of B)")
        axes[0].legend(loc="upper right", ncol=3, fontsize="small")
    for k, name in enumerate(("p", "q", "r")):
        _draw(axes[-1], t, np.degrees(result.w[keep, k]), f"C{k}",
              label=f"{name} (about {'xyz'[k]} of B)", lw=1)
    axes[-1].set_ylabel("base body rate [deg/s]")
    axes[-1].set_title("Base body rates w = [p, q, r] in B")
    axes[-1].legend(loc="upper right", ncol=3, fontsize="small")
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"Base motion: {motion.name}{_window_title(options)}")
    _tight(fig, options)
    return fig


def _joints(results: dict) -> tuple[str, ...]:
    return tuple(getattr(next(iter(results.values())), "joints", AXES))


def _controller_grid(names: list[str], sharex: bool = True, rows: int = 3):
    """A figure with one row per joint and one column per controller."""
    plt = _pyplot()
    return plt.subplots(rows, len(names), figsize=(4.2 * len(names) + 1, 2.5 * rows),
                        sharex=sharex, squeeze=False)


def _finish_grid(fig: Figure, axes, quantity: str, title: str,
                 options: FigureOptions | None, joints: tuple[str, ...]) -> None:
    """Grid lines, "<joint> <quantity>" on the first column, time on the bottom row, title."""
    for k, axis in enumerate(joints):
        axes[k, 0].set_ylabel(f"{axis} {quantity}")
        for ax in axes[k]:
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title)
    _tight(fig, options or FigureOptions())


def figure_tracking_error(results: dict, options: FigureOptions) -> Figure:
    """Tracking error e = q - q_ref per axis (rows) for each controller (columns), in mrad.

    Each panel has its own scale: the controllers' errors differ by an order of
    magnitude, and a shared scale would flatten the best one (the paper's Fig. 5
    shows one controller). The MAE in each title is the whole run's.
    """
    joints = _joints(results)
    fig, axes = _controller_grid(list(results), rows=len(joints))
    for j, (name, result) in enumerate(results.items()):
        keep = window_mask(result.t, options.window)
        t = result.t[keep]
        startup = _startup_end(result.t, options)
        for k, axis in enumerate(joints):
            ax = axes[k, j]
            y = 1e3 * result.e[keep, k]
            _draw(ax, t, y, COLORS.get(name), lw=0.8)
            scale_after_startup(ax, t, y, y, startup)
            mae = 1e3 * np.mean(np.abs(result.e[:, k]))   # the axis's unit, mrad
            ax.set_title(f"{name}: {axis}, MAE {mae:.3g} mrad", fontsize="small")
    _finish_grid(fig, axes, "error [mrad]", "Tracking error e = q - q_ref (cf. the paper's Fig. 5)"
                 + _window_title(options), options, joints)
    return fig


def torque_band(result) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Torque to draw: (t, mean, spread) per log interval [s, N m, N m], shapes (n,), (n, J).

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


def figure_torques(results: dict, options: FigureOptions) -> Figure:
    """Control torque per axis (rows) for each controller (columns) [N m] (the paper's Fig. 6a).

    Each panel has its own scale, for the same reason as the tracking errors. The
    line is the torque averaged over each log interval, the band its spread inside
    the interval (see :func:`torque_band`); the RMS in each title is the whole run's.
    """
    joints = _joints(results)
    fig, axes = _controller_grid(list(results), rows=len(joints))
    for j, (name, result) in enumerate(results.items()):
        t_all, mean_all, spread_all = torque_band(result)
        keep = window_mask(t_all, options.window)
        t, mean, spread = t_all[keep], mean_all[keep], spread_all[keep]
        startup = _startup_end(t_all, options)
        for k, axis in enumerate(joints):
            lo, hi = mean[:, k] - spread[:, k], mean[:, k] + spread[:, k]
            _draw(axes[k, j], t, mean[:, k], COLORS.get(name), lo=lo, hi=hi, lw=0.7)
            scale_after_startup(axes[k, j], t, lo, hi, startup)
            rms = np.sqrt(np.mean(mean_all[:, k] ** 2 + spread_all[:, k] ** 2))
            axes[k, j].set_title(f"{name}: {axis}, RMS {rms:.2e} N m", fontsize="small")
    _finish_grid(fig, axes, "torque [N m]", "Control torques (cf. the paper's Fig. 6a): mean "
                 "over each log interval, band ±1 std inside it" + _window_title(options), options, joints)
    return fig


def figure_mae_bars(results: dict, motion_name: str, options: FigureOptions) -> Figure:
    """MAE per joint per controller, ours solid and the paper's Table 1 hatched (on the
    paper's chain, ``options.paper_values``), log scale; a bar per joint of the runs
    (``Result.joints``), labelled by its name."""
    plt = _pyplot()
    joints = _joints(results)
    bars: list[tuple[str, dict[str, float], dict]] = []
    for name, result in results.items():
        mae = np.mean(np.abs(result.e), axis=0)
        bars.append((f"{name} (ours)", dict(zip(joints, mae)),
                     {"color": COLORS.get(name)}))
    # The paper's rows are keyed roll, pitch, yaw: only a gimbal of those joints has them.
    paper_values = options.paper_values and set(joints) == set(AXES)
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
    ax.set_xticks(x, [AXIS_LABELS[a] if paper_values else a for a in joints])
    ax.set_ylabel("mean absolute error [rad] (log scale)")
    ax.set_title(f"MAE per joint (Eq. 43), {motion_name} motion"
                 + ("; hatched: the paper's Table 1" if paper_values else ""))
    ax.grid(True, axis="y", which="both", alpha=0.3)
    # Below the axes, above the footer.
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", ncol=3, fontsize="small",
               bbox_to_anchor=(0.5, _footer_room(fig, options)))
    _tight(fig, options, bottom=0.12)   # room below the axes for the legend
    return fig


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


def figure_chattering_zoom(results: dict, options: FigureOptions) -> Figure:
    """A short window of each controller's torque (columns), each logged sample marked.

    The window is, for each controller, where its torque varies most (inside
    ``options.window`` when given): if it chatters anywhere, it shows there.
    """
    joints = _joints(results)
    fig, axes = _controller_grid(list(results), sharex=False, rows=len(joints))
    for j, (name, result) in enumerate(results.items()):
        t, mean, spread = torque_band(result)
        inside = window_mask(t, options.window)
        if np.count_nonzero(inside) >= 2:
            t, mean, spread = t[inside], mean[inside], spread[inside]
        start, end = zoom_window(t, mean + spread)
        keep = (t >= start) & (t <= end)
        for k, axis in enumerate(joints):
            _draw(axes[k, j], t[keep], mean[keep, k], COLORS.get(name),
                  lo=mean[keep, k] - spread[keep, k], hi=mean[keep, k] + spread[keep, k],
                  lw=0.8, marker=".", ms=2.5)
            axes[k, j].set_title(f"{name}: {axis}, {start:.2f}-{end:.2f} s", fontsize="small")
    t = next(iter(results.values())).t
    dt_ms = 1e3 * (t[1] - t[0]) if t.size > 1 else float("nan")
    _finish_grid(fig, axes, "torque [N m]",
                 f"Torque zoom: {ZOOM_WINDOW:g} s where each controller's torque varies most "
                 f"(dots: means over each {dt_ms:.3g} ms log interval; band: ±1 std inside it)",
                 options, joints)
    return fig


def figure_beside(gimbal, beside, results: dict, beside_results: dict, paper_bodies,
                  options: FigureOptions | None = None) -> Figure:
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
    options : FigureOptions or None
        Its footer (room is left for it); the record goes in with :func:`png`.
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
                 f"beside the difference of their imbalance loads", options, joints)
    return fig


def plot_beside(gimbal, beside, results: dict, beside_results: dict, paper_bodies,
                path: Path, options: FigureOptions | None = None) -> Path:
    """:func:`figure_beside` into ``path``, with ``options``' footer and record."""
    options = options or FigureOptions()
    return _save(figure_beside(gimbal, beside, results, beside_results, paper_bodies, options),
                 path, options)


# --- the figures of a comparison -------------------------------------------------------

def render_figures(results: dict, motion: Motion, options: FigureOptions | None = None,
                   motion_name: str | None = None,
                   failures: dict[str, str] | None = None) -> dict[str, bytes]:
    """Every figure of a comparison as PNG bytes, by file name (:data:`FIGURE_NAMES`).

    Parameters
    ----------
    results : dict[str, Result]
        Controller name -> its run, all on the same motion and time grid.
    motion : Motion
        The base motion of the runs (its attitude, when known, is plotted).
    options : FigureOptions or None
        Window, start-up, footer, record, and whether the MAE bars show the paper's
        Table 1 (None: the defaults).
    motion_name : the name the MAE bars look the paper's rows up by (default motion.name).
    failures : dict or None
        None: a figure that fails to draw raises. A dict: the figure is left out and
        ``failures[file]`` says why (``"KeyError: 'tilt'"``), the others drawn all the same.
    """
    options = options or FigureOptions()
    name = motion_name or motion.name
    draw = {
        "base_motion.png": lambda: figure_base_motion(results, motion, options),
        "tracking_error.png": lambda: figure_tracking_error(results, options),
        "torques.png": lambda: figure_torques(results, options),
        "mae_bars.png": lambda: figure_mae_bars(results, name, options),
        "chattering_zoom.png": lambda: figure_chattering_zoom(results, options),
    }
    if failures is None:
        return {file: png(make(), options) for file, make in draw.items()}
    figures = {}
    for file, make in draw.items():
        data, why = guarded(lambda make=make: png(make(), options))
        if why is None:
            figures[file] = data
        else:
            failures[file] = why
    return figures


def guarded(draw):
    """(``draw()``, None), or (None, one line that says what went wrong) when it raises.

    What drawing a figure raises is a fault of that figure, not of the run: the caller
    keeps the run's other outputs and says which figure is missing and why.
    """
    try:
        return draw(), None
    except Exception as exc:   # any fault of one figure, reported by the caller
        _pyplot().close("all")
        return None, f"{type(exc).__name__}: {exc}"


def write_figures(figures: dict[str, bytes], out_dir: Path) -> list[Path]:
    """Write PNG bytes by file name into ``out_dir`` (created if missing)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [atomic_write(out_dir / file, lambda tmp, data=data: tmp.write_bytes(data))
            for file, data in figures.items()]


def write_plots(results: dict, motion: Motion, out_dir: Path,
                options: FigureOptions | None = None) -> list[Path]:
    """Write every figure of a comparison as PNG into ``out_dir`` (see :func:`render_figures`).

    Returns
    -------
    list of Path
        base_motion.png, tracking_error.png, torques.png, mae_bars.png,
        chattering_zoom.png.
    """
    return write_figures(render_figures(results, motion, options), out_dir)


# --- one figure each, to a file (the library's single-figure calls) --------------------

def plot_base_motion(results: dict, motion: Motion, path: Path,
                     options: FigureOptions | None = None) -> Path:
    """Base attitude and body rates (the paper's Fig. 4) into ``path``."""
    options = options or FigureOptions()
    return _save(figure_base_motion(results, motion, options), path, options)


def plot_tracking_error(results: dict, path: Path, options: FigureOptions | None = None) -> Path:
    """Tracking errors (the paper's Fig. 5) into ``path``."""
    options = options or FigureOptions()
    return _save(figure_tracking_error(results, options), path, options)


def plot_torques(results: dict, path: Path, options: FigureOptions | None = None) -> Path:
    """Control torques (the paper's Fig. 6a) into ``path``."""
    options = options or FigureOptions()
    return _save(figure_torques(results, options), path, options)


def plot_mae_bars(results: dict, motion_name: str, path: Path,
                  options: FigureOptions | None = None) -> Path:
    """MAE bars beside the paper's Table 1 into ``path``."""
    options = options or FigureOptions()
    return _save(figure_mae_bars(results, motion_name, options), path, options)


def plot_chattering_zoom(results: dict, path: Path, options: FigureOptions | None = None) -> Path:
    """The torque zoom into ``path``."""
    options = options or FigureOptions()
    return _save(figure_chattering_zoom(results, options), path, options)
