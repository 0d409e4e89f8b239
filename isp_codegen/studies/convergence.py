"""Step convergence: a run's figures against the same run at half the step.

A figure of a fixed-step RK4 run is only as good as its step. :func:`step_convergence`
flies the run again at h/2 (over the whole run, or over its first
``[health] convergence_window`` seconds of a longer one, the same window flown at h
too) and reports, per figure and joint, the relative change

    |m(h/2) - m(h)| / |m(h/2)|

(0 when both are 0), the error estimate of m(h) that halving gives (for a method of
order p the error of m(h) is that change times 2^p / (2^p - 1), about the change
itself). The controller's sample rate is the controller's, not the integrator's: a
sampled controller (smc at 1/step, a ``controller_rate``) keeps its period at h/2 (it
samples every 2 k steps instead of every k), so what changes is the integration only.
The log keeps its spacing in time, so the logged figures sample the same instants.

:func:`classify_divergence` says of a run that diverged whether the loop is unstable
(it diverges at h/2 too) or only the integrator (it completes at h/2, and that run
stands in for it, saying so).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

from ..errors import SimulationDiverged

#: The figures whose convergence is reported: the tracking errors, the torque's RMS, its
#: total variation over every step (``chattering``) and over the motor's averaging
#: window (``chattering_motor``, :func:`isp_codegen.results.metrics.compute_metrics`).
FIGURES = ("mae", "rmse", "max_abs", "torque_rms", "chattering", "chattering_motor")


def at_step(spec, step: float, duration: float):
    """``spec`` flown at ``step`` [s] for ``duration`` [s]: the log and the controller's
    sampling kept at the same times (their step counts scaled by spec.step / step, a
    whole number)."""
    ratio = spec.step / step
    factor = int(round(ratio))
    if ratio < 1 or abs(ratio - factor) > 1e-9 * ratio:
        raise ValueError(f"the step {step:g} s must divide the run's {spec.step:g} s")
    return dataclasses.replace(
        spec, step=step, duration=duration, n_steps=int(round(duration / step)),
        log_every=spec.log_every * factor,
        sample_every=spec.sample_every * factor if spec.sampled else spec.sample_every)


def relative_change(fine: float | None, coarse: float | None) -> float | None:
    """|fine - coarse| / |fine| (0 when both are 0; None when either is missing)."""
    if fine is None or coarse is None or not (math.isfinite(fine) and math.isfinite(coarse)):
        return None
    if fine == coarse:
        return 0.0
    return abs(fine - coarse) / abs(fine) if fine != 0 else math.inf


def figure_changes(fine: dict[str, Any], coarse: dict[str, Any],
                   figures: tuple[str, ...] = FIGURES) -> dict[str, dict[str, float | None]]:
    """{figure: {joint: relative change}} of two compute_metrics outputs."""
    return {name: {joint: relative_change(fine[name][joint], coarse[name][joint])
                   for joint in fine[name]} for name in figures if name in fine}


def step_convergence(spec, motion, result, settings, *, skip: float = 0.0,
                     hf_cutoff: float | None = None, motor_window: float | None = None,
                     gimbal=None) -> dict[str, Any]:
    """The run ``result`` of ``spec`` against the same run at half its step (module
    docstring).

    Parameters
    ----------
    spec : RunSpec of the run; motion : its motion; result : its Result.
    settings : HealthSettings (``convergence_window`` [s], 0: the whole run;
        ``convergence_rtol``).
    skip, hf_cutoff, motor_window : as for ``compute_metrics``.

    Returns
    -------
    dict
        ``step_s``, ``half_step_s``, ``window_s`` (the span compared, from the start),
        ``tolerance``, ``FIGURE: {joint: relative change}`` for each of :data:`FIGURES`,
        ``worst`` ({"figure", "joint", "change"}) and ``converged`` (every change within
        the tolerance); or ``status: "diverged_at_half_step"`` and its message.
    """
    from ..loop.simulate import fly
    from ..results.metrics import compute_metrics

    window = settings.convergence_window
    window = spec.duration if window <= 0 or window >= spec.duration else float(window)
    skip = skip if skip < window else 0.0
    options = {"skip": skip, "gimbal": gimbal}
    if hf_cutoff is not None:
        options["hf_cutoff"] = hf_cutoff
    if motor_window is not None:
        options["motor_window"] = motor_window
    coarse_run = result if window == spec.duration else fly(at_step(spec, spec.step, window),
                                                           motion)
    out: dict[str, Any] = {"step_s": spec.step, "half_step_s": spec.step / 2,
                           "window_s": window, "tolerance": settings.convergence_rtol}
    try:
        fine_run = fly(at_step(spec, spec.step / 2, window), motion)
    except SimulationDiverged as exc:
        return {**out, "status": "diverged_at_half_step", "message": str(exc),
                "converged": False}
    changes = figure_changes(compute_metrics(fine_run, **options),
                             compute_metrics(coarse_run, **options))
    out.update(changes)
    worst = max(((name, joint, change) for name, row in changes.items()
                 for joint, change in row.items() if change is not None),
                key=lambda item: item[2], default=None)
    out["worst"] = None if worst is None else {"figure": worst[0], "joint": worst[1],
                                               "change": worst[2]}
    out["status"] = "ok"
    out["converged"] = worst is None or worst[2] <= settings.convergence_rtol
    return out


def classify_divergence(spec, motion, exc: SimulationDiverged):
    """Whether a diverged run is the loop's or the integrator's.

    Returns
    -------
    (verdict, result or None, half-step spec)
        ``"unstable"`` (it diverges at h/2 too: the loop, not the step) with None, or
        ``"integrator"`` with the run at h/2, which completes: the step was past RK4's
        stable limit for this loop.
    """
    from ..loop.simulate import fly

    half = at_step(spec, spec.step / 2, spec.duration)
    try:
        return "integrator", fly(half, motion), half
    except SimulationDiverged:
        return "unstable", None, half


def problem(name: str, convergence: dict[str, Any]) -> dict[str, Any] | None:
    """The health problem "step_convergence" of a run whose figures move by more than the
    tolerance when the step halves (None when they do not)."""
    if convergence.get("converged", True):
        return None
    if convergence.get("status") == "diverged_at_half_step":
        words = (f"the run diverges at half the step ({convergence['half_step_s']:g} s): "
                 f"{convergence['message']}")
    else:
        over = [(f, j, c) for f in FIGURES for j, c in (convergence.get(f) or {}).items()
                if c is not None and c > convergence["tolerance"]]
        over.sort(key=lambda item: -item[2])
        shown = "; ".join(f"{f}[{j}] {100 * c:.3g}%" for f, j, c in over[:4])
        more = f" (and {len(over) - 4} more)" if len(over) > 4 else ""
        words = (f"figures not converged in the step: at {convergence['half_step_s']:g} s "
                 f"instead of {convergence['step_s']:g} s over the first "
                 f"{convergence['window_s']:g} s, {shown}{more} change "
                 f"[health.convergence_rtol {100 * convergence['tolerance']:g}%] - use a "
                 f"smaller --step")
    return {"kind": "step_convergence", "controller": name, "where": [],
            "message": f"{name}: {words}"}


#: Figures whose change is reported but raises no problem: the total variation over every
#: step grows as the step shrinks for a torque that jumps from step to step (a Coulomb
#: relay's kicks, a sign law): ``chattering_motor`` is the figure that converges.
UNCONVERGED_BY_DEFINITION = ("chattering",)


def rerun_diverged(specs: dict, motion, results: dict, diverged: dict) -> dict[str, dict]:
    """Classify each diverged run (:func:`classify_divergence`): one that only the
    integrator failed is replaced in ``results`` by its run at half the step (and taken
    out of ``diverged``), and its spec in ``specs`` by that run's. Returns {row: {"verdict",
    "step_s", "half_step_s", "diverged_at_s", "message"}} for every diverged row."""
    verdicts = {}
    for name, exc in list(diverged.items()):
        verdict, result, half = classify_divergence(specs[name], motion, exc)
        step = specs[name].step
        if verdict == "integrator":
            message = (f"{name}: diverged at t = {exc.t:.4g} s with the step {step:g} s but "
                       f"completes at {half.step:g} s: the integrator (RK4 past its stable "
                       f"step for this loop), not the loop; its figures are of the run at "
                       f"{half.step:g} s")
            results[name], specs[name] = result, half
            del diverged[name]
        else:
            message = (f"{name}: diverges at half the step ({half.step:g} s) too: the loop is "
                       f"unstable, not the integrator")
        verdicts[name] = {"verdict": verdict, "step_s": step, "half_step_s": half.step,
                          "diverged_at_s": exc.t, "message": message}
    return verdicts


def counted_problem(name: str, convergence: dict[str, Any]) -> dict[str, Any] | None:
    """:func:`problem` of the figures that count: those of
    :data:`UNCONVERGED_BY_DEFINITION` are reported but raise none."""
    counted = {**convergence, **{f: {} for f in UNCONVERGED_BY_DEFINITION}}
    if convergence.get("status") == "ok":
        counted["converged"] = all(c is None or c <= convergence["tolerance"]
                                   for f in FIGURES if f not in UNCONVERGED_BY_DEFINITION
                                   for c in convergence[f].values())
    return problem(name, counted)


def fly_checked(spec, motion, *, check: bool = True, progress=None):
    """``spec`` flown; a run that diverges is flown again at half the step
    (:func:`rerun_diverged`).

    Returns
    -------
    (result, spec flown, divergence)
        ``divergence`` None when the run completed at its step, else its verdict (the
        result and spec are then the half-step run's).

    Raises SimulationDiverged when it diverges at half the step too (the loop's), its
    message saying so, or at once when ``check`` is False.
    """
    from ..loop.simulate import fly

    try:
        return fly(spec, motion, progress=progress), spec, None
    except SimulationDiverged as exc:
        if not check:
            raise
        name = spec.controller
        specs, results, diverged = {name: spec}, {}, {name: exc}
        divergence = rerun_diverged(specs, motion, results, diverged)[name]
        if divergence["verdict"] != "integrator":
            raise SimulationDiverged(f"{exc} ({divergence['message'].partition(': ')[2]})",
                                     t=exc.t, step=exc.step, states=exc.states,
                                     controller=exc.controller) from None
        return results[name], specs[name], divergence


def check_rows(specs: dict, motion, results: dict, figures: dict, settings, *, skip: float,
               hf_cutoff: float, gimbal=None) -> None:
    """Each row of ``results`` (a compare's simulated rows) gets ``convergence``
    (:func:`step_convergence`) in its figures, and its health the "step_convergence"
    problem when a figure other than :data:`UNCONVERGED_BY_DEFINITION` moves more than
    the tolerance."""
    for name, result in results.items():
        conv = step_convergence(specs[name], motion, result, settings, skip=skip,
                                hf_cutoff=hf_cutoff, gimbal=gimbal)
        figures[name]["convergence"] = conv
        found = counted_problem(name, conv)
        health = figures[name].get("health")
        if found is not None and health is not None:
            health["problems"].append(found)
            health["healthy"] = False


def convergence_lines(rows: dict[str, dict]) -> list[str]:
    """The text of each row's step convergence: the largest relative change when the step
    halves, of the figures that count and of the step-to-step ``chattering``."""
    lines = []
    for name, f in rows.items():
        conv = f.get("convergence")
        if not conv:
            continue
        if conv.get("status") != "ok":
            lines.append(f"{name}: diverges at half the step ({conv['half_step_s']:g} s)")
            continue

        def largest(names, conv=conv):
            found = [(c, fig, j) for fig in names for j, c in conv[fig].items() if c is not None]
            if not found:
                return "-"
            c, fig, j = max(found)
            return f"{fig}[{j}] {100 * c:.2g}%"

        counted = [f for f in FIGURES if f not in UNCONVERGED_BY_DEFINITION]
        verdict = "converged" if all(c is None or c <= conv["tolerance"] for fig in counted
                                     for c in conv[fig].values()) else "NOT converged"
        lines.append(f"{name}: at {conv['half_step_s']:g} s over the first {conv['window_s']:g} s "
                     f"the figures move at most {largest(counted)} ({verdict}, tolerance "
                     f"{100 * conv['tolerance']:g}%); step-to-step TV {largest(('chattering',))}")
    if lines:
        lines = ["Step convergence (each run again at half its step; relative change):",
                 *(f"  {line}" for line in lines), ""]
    return lines
