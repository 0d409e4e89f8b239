"""Figures of the analysis: isolation against frequency, fuzzy-set usage, tuning history.

Drawn with the project's figure helpers (Agg backend, written to a temporary
file and moved into place). Given :class:`~isp_codegen.results.plots.FigureOptions`,
a figure prints its footer and carries the record of what produced it in its PNG
text chunk ``isp-record``, as every figure of ``isp compare`` does.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..results.plots import COLORS, FigureOptions, _pyplot, _save, _tight

#: Ratios below this are drawn at it on the log axis (an exactly isolated axis is 0).
FLOOR = 1e-7


def plot_isolation(payload: dict[str, Any], path: Path,
                   options: FigureOptions | None = None) -> Path:
    """One panel per joint, every controller: nonlinear (markers) beside linear (lines).

    Parameters
    ----------
    payload : the JSON of `isp isolation` (``isolation.isolation_payload``)
    path : the PNG to write
    options : its footer and record (None: neither)
    """
    options = options or FigureOptions()
    plt = _pyplot()
    f = np.asarray(payload["frequencies_hz"])
    controllers = payload["controllers"]
    joints = list(next(iter(controllers.values())))
    fig, axes = plt.subplots(1, len(joints), figsize=(4.6 * len(joints), 4.4), sharey=True,
                             squeeze=False)
    for ax, joint in zip(axes[0], joints):
        for name, curves in controllers.items():
            color = COLORS.get(name, None)
            c = curves[joint]
            ax.loglog(f, np.maximum(c["linear"], FLOOR), "-", color=color, lw=1.2,
                      label=f"{name} linear")
            ax.loglog(f, np.maximum(c["nonlinear"], FLOOR), "o", color=color, ms=5,
                      label=f"{name} nonlinear")
            if "nonlinear_viscous_only" in c:
                ax.loglog(f, np.maximum(c["nonlinear_viscous_only"], FLOOR), "x", color=color,
                          ms=6, label=f"{name} nonlinear, no Coulomb")
        ax.set_title(f"base turning in {joint}")
        ax.set_xlabel("frequency [Hz]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("|camera rate| / |base rate| [-]")
    axes[0][-1].legend(fontsize=7, loc="lower right")
    amplitude = payload.get("base_rate_amplitude_rad_s")
    fig.suptitle("Disturbance rejection: camera inertial rate over base rate "
                 f"(base rate amplitude {amplitude:g} rad/s; lines: linear model, "
                 "o: compiled loop with friction, x: without Coulomb friction)", fontsize=9)
    _tight(fig, options)
    return _save(fig, Path(path), options)


def plot_tune_history(payload: dict[str, Any], path: Path,
                      options: FigureOptions | None = None) -> Path:
    """J of every run of a tuning (dots) and the best so far (line), log scale.

    Parameters
    ----------
    payload : ``tune.tune_payload``'s dict
    path : the PNG to write
    options : its footer and record (None: neither)
    """
    options = options or FigureOptions()
    plt = _pyplot()
    history = np.asarray(payload["history"], dtype=float)
    runs = np.arange(1, history.size + 1)
    fig, ax = plt.subplots(figsize=(7.0, 4.0))
    ax.semilogy(runs, history, ".", color="0.6", label="each run")
    ax.semilogy(runs, np.minimum.accumulate(history), "-", color=COLORS.get(
        payload["controller"], "tab:blue"), label="best so far")
    ax.axhline(payload["start"]["score"], color="k", lw=0.8, ls="--", label="starting gains")
    ax.set_xlabel("closed-loop run")
    ax.set_ylabel("objective J [-]")
    ax.set_title(f"isp tune {payload['controller']}: {payload['motion']}, "
                 f"{payload['duration_s']:g} s, {payload['method']}", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    _tight(fig, options)
    return _save(fig, Path(path), options)


#: What "f: largest change" means, said in the figure and the report (Eq. 27-28): f is
#: the matrix [f]_adap that weighs the fuzzy torques u_f (tau = -((a + sigma) s + f u_f)),
#: starting at the identity and adapting as df_ij/dt = gamma_ij s_i u_f,j.
F_CHANGE_WORDS = ("f, the adaptive weights of the fuzzy torques (Eq. 27-28; identity at "
                  "the start): its entries moved by at most")


def _sliding_gain_a(result, joints: int) -> np.ndarray:
    """The fixed part a of the sliding gain a + sigma per joint [N m s/rad], from the run's
    metadata (zeros when it has none: sigma is then judged against itself, as health does)."""
    params = (getattr(result, "metadata", None) or {}).get("controller_params") or {}
    a = params.get("a")
    return np.zeros(joints) if a is None else np.asarray(a, dtype=float).reshape(joints)


def figure_fuzzy_usage(results: dict, usages: dict[str, dict[str, Any]],
                       health: dict[str, dict | None] | None = None,
                       options: FigureOptions | None = None):
    """Per afsmc run: time share in each fuzzy set per joint (bars) and its sliding gain.

    The right panel draws a_i + sigma_i(t) [N m s/rad], the whole gain of s in
    tau = -((a + sigma) s + f u_f), from 0: the scale on which run health judges sigma's
    growth (its trend over the last ``health.growth_window`` of the run, shaded, as a
    share of a_i + |sigma_i|). A sigma that grows steadily by a thousandth of that gain
    is drawn as level as health calls it; each line's label gives the growth share and
    health's verdict.

    Parameters
    ----------
    results : controller name -> simulate.Result (those with a usage are drawn)
    usages : controller name -> ``fuzzy_usage.fuzzy_usage``'s dict
    health : controller name -> its ``health.assess`` dict (the gains' trends); None or
        a missing entry: the trends are computed here with the default health settings.
    options : footer (room left for it); the record goes in when the PNG is written.
    """
    from ..config import HealthSettings
    from ..results.health import gain_trend

    options = options or FigureOptions()
    plt = _pyplot()
    names = list(usages)
    fig, axes = plt.subplots(len(names), 2, figsize=(12.0, 3.9 * len(names)), squeeze=False)
    for row, name in enumerate(names):
        usage, result = usages[name], results[name]
        joints = list(usage["joints"])
        sets = usage["sets"]
        width = 0.8 / len(joints)
        x = np.arange(len(sets) + 1)
        ax = axes[row][0]
        for k, joint in enumerate(joints):
            u = usage["joints"][joint]
            shares = [u["set_share"][s] for s in sets] + [u["linear_share"]]
            ax.bar(x + (k - (len(joints) - 1) / 2) * width, 100 * np.asarray(shares), width,
                   label=joint)
        ax.set_xticks(x, [*sets, "linear\nregion"])
        ax.set_ylabel("time share [%]")
        ax.set_title(f"{name}: where s spent the run", fontsize=10)
        ax.legend(fontsize=8)
        ax = axes[row][1]
        t = np.asarray(result.t, dtype=float)
        sigma = np.asarray(result.states["sigma"], dtype=float)
        a = _sliding_gain_a(result, len(joints))
        gains = ((health or {}).get(name) or {}).get("gains") or {}
        settings = HealthSettings()
        window_s = None
        for k, joint in enumerate(joints):
            trend = gains.get(f"sigma[{joint}]")
            if trend is None:
                trend = gain_trend(t, sigma[:, k], settings.growth_window,
                                   a[k] + abs(float(sigma[-1, k])))
                trend["growing"] = trend["growth_share"] > settings.growth_share
            window_s = trend["window_s"]
            verdict = "still growing" if trend["growing"] else "level"
            ax.plot(t, a[k] + sigma[:, k], lw=1,
                    label=f"{joint}: sigma {trend['start']:.3g} -> {trend['end']:.3g}, "
                          f"{100 * trend['growth_share']:+.2g}% of a + sigma ({verdict})")
        top = float(np.max(a[None, :] + sigma)) if sigma.size else 1.0
        ax.set_ylim(min(0.0, float(np.min(a[None, :] + sigma))), 1.25 * max(top, 1e-12))
        if window_s:
            ax.axvspan(float(t[-1]) - window_s, float(t[-1]), color="0.9", lw=0)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("sliding gain a + sigma [N m s/rad]")
        shown = "" if window_s is None else f" (shaded: the last {window_s:.3g} s health judges)"
        ax.set_title(f"{name}: sliding gain a + sigma, from 0{shown}", fontsize=9)
        import textwrap
        ax.text(0.01, 0.02, textwrap.fill(f"{F_CHANGE_WORDS} {usage['f_max_change']:.2g}", 80),
                transform=ax.transAxes, fontsize=7, color="0.25", va="bottom")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="center right")
    _tight(fig, options)
    return fig


def plot_fuzzy_usage(results: dict, usages: dict[str, dict[str, Any]], path: Path,
                     options: FigureOptions | None = None,
                     health: dict[str, dict | None] | None = None) -> Path:
    """:func:`figure_fuzzy_usage` into ``path``, with ``options``' footer and record.

    Parameters
    ----------
    results, usages, health : as :func:`figure_fuzzy_usage`
    path : the PNG to write
    options : its footer and record (None: neither)
    """
    options = options or FigureOptions()
    return _save(figure_fuzzy_usage(results, usages, health, options), Path(path), options)
