"""How much the AFSMC-vs-PID comparison rests on f0 and sigma0, which the paper does not give.

Each variant flies afsmc with another initial adaptive matrix f0 and initial
sigma0 (everything else the config's) on the same motion as one PID run, and
reports afsmc's MAE per joint, the reduction against PID (100 (1 - afsmc /
pid), as the paper states it) and the linearized loop's largest stable RK4
step (f0 scales the fuzzy term's gain, so the fastest pole with it). A
variant that diverges at the config's step is flown again at half the step: one
that completes there diverged in the integrator only, and the half-step run stands
in for it, saying so (``divergence``); one that diverges there too is the loop's,
reported as such (its MAE None). With ``[health] step_convergence`` each completed
row also carries its figures' change at half the step (``convergence``,
:mod:`isp_codegen.studies.convergence`).
"""
from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

#: (label, f0 as a multiple of the identity, sigma0 on every joint [N m s/rad]). On a
#: gimbal other than the paper's, sigma0 is scaled as its default gains are: times each
#: joint's inertia ratio r_k (``GimbalModel.inertia_ratios``; 1 on the paper's), so that
#: it adds the same pole shift, sigma0 / I, to every gimbal's loop.
VARIANTS = (
    ("f0 = I, sigma0 = 0 (default)", 1.0, 0.0),
    ("f0 = 0", 0.0, 0.0),
    ("f0 = 0.5 I", 0.5, 0.0),
    ("f0 = 2 I", 2.0, 0.0),
    ("sigma0 = 1", 1.0, 1.0),
    ("f0 = 0, sigma0 = 1", 0.0, 1.0),
)


def sensitivity(motion, duration: float, config, variants=VARIANTS,
                progress: Callable[[str], None] | None = None, gimbal=None) -> dict[str, Any]:
    """The comparison for each (label, f0 scale, sigma0) in ``variants``, on ``gimbal``.

    ``config`` is made for ``gimbal`` (a GimbalModel, a preset's name or a gimbal file;
    None: the paper preset); f0 is the scale times the identity over its joints.

    Returns
    -------
    dict
        ``gimbal``, ``joints`` (state order); ``pid_mae`` per joint [rad]; ``variants``:
        a list of {``label``, ``f0_scale``, ``sigma0`` (on the paper's scale),
        ``sigma0_per_joint`` [N m s/rad] (as flown), ``mae`` per joint [rad],
        ``reduction_percent`` per joint, ``max_stable_rk4_step_s``}.
    """
    from ..errors import SimulationDiverged
    from ..gimbal.gimbal_model import gimbal_model
    from ..results.metrics import reduction_percent
    from .linearize import linearize, run_spec
    from .stability import StepWarning, stability_limits

    model = gimbal_model(gimbal)
    pid = _flown("pid", motion, duration, config, model)["figures"]["mae"]
    m = model.n
    ratios = model.inertia_ratios()
    spec = run_spec("afsmc", config, model)
    rows = []
    for label, f0_scale, sigma0 in variants:
        params = replace(config.afsmc, f0=f0_scale * np.eye(m), sigma0=sigma0 * ratios)
        run_config = replace(config, afsmc=params)
        limits = stability_limits(linearize(spec, law_params=params), sampled=False)
        row = {"label": label, "f0_scale": f0_scale, "sigma0": sigma0,
               "sigma0_per_joint": dict(zip(model.joints, params.sigma0.tolist())),
               "max_stable_rk4_step_s": limits.max_stable_rk4_step_s, "diverged": None,
               "step_s": None, "convergence": None, "divergence": None}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", StepWarning)  # the row reports the limit
                flown = _flown("afsmc", motion, duration, run_config, model)
            mae = flown["figures"]["mae"]
            row.update(mae=mae, reduction_percent=reduction_percent(pid, mae),
                       step_s=flown["step_s"], convergence=flown["convergence"],
                       divergence=flown["divergence"])
        except SimulationDiverged as exc:
            row.update(mae={j: None for j in pid}, reduction_percent={j: None for j in pid},
                       diverged=str(exc))
        rows.append(row)
        if progress is not None:
            progress(label)
    return {"gimbal": model.describe(), "joints": list(model.joints), "pid_mae": pid,
            "variants": rows}


def _flown(controller: str, motion, duration: float, config, model) -> dict[str, Any]:
    """One run of the comparison: {``figures`` (compute_metrics), ``step_s`` (as flown),
    ``convergence`` (None when ``[health] step_convergence`` is off), ``divergence`` (the
    verdict when the config's step diverged in the integrator only, else None)}.

    Raises SimulationDiverged when the loop diverges (at half the step too)."""
    from ..loop.run_spec import RunSpec
    from ..results.metrics import compute_metrics
    from ..studies.convergence import fly_checked, step_convergence

    skip, cutoff, checked = (config.metrics.skip, config.metrics.hf_cutoff,
                             config.health.step_convergence)
    spec = RunSpec.build(controller, config, duration=duration, motion=motion, gimbal=model)
    result, spec, divergence = fly_checked(spec, motion, check=checked)
    figures = compute_metrics(result, skip=skip, hf_cutoff=cutoff, gimbal=model)
    convergence = step_convergence(spec, motion, result, config.health, skip=skip,
                                   hf_cutoff=cutoff, gimbal=model) if checked else None
    return {"figures": figures, "step_s": spec.step, "convergence": convergence,
            "divergence": divergence}


def format_sensitivity(payload: dict[str, Any], motion: str, duration: float) -> str:
    """The table for people (and the README): one column of MAEs, one of reductions."""
    joints = list(payload["pid_mae"])
    names = "/".join(joints)
    head = ["afsmc variant", f"MAE {names} [rad]", f"vs PID {names} [%]", "max RK4 step [s]",
            "flown at [s]", "MAE change at h/2"]

    def maes(values):
        return " ".join("diverged" if values[j] is None else f"{values[j]:.2e}" for j in joints)

    rows = [["PID (reference)", maes(payload["pid_mae"]), "", "", "", ""]]
    notes = []
    for v in payload["variants"]:
        reductions = " ".join("-" if v["reduction_percent"][j] is None
                              else f"{v['reduction_percent'][j]:.0f}" for j in joints)
        rows.append([v["label"], maes(v["mae"]), reductions, f"{v['max_stable_rk4_step_s']:.3g}",
                     "-" if v.get("step_s") is None else f"{v['step_s']:.3g}",
                     _converged_cell(v.get("convergence"))])
        if v.get("divergence"):
            notes.append(v["divergence"]["message"])
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    fmt = lambda cells: "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                                  for i, (c, w) in enumerate(zip(cells, widths))).rstrip()
    return "\n".join([f"Sensitivity to afsmc's initial adaptive gains: {motion}, {duration:g} s",
                      fmt(head), "  ".join("-" * w for w in widths),
                      *(fmt(r) for r in rows), *notes]) + "\n"


def _converged_cell(convergence: dict[str, Any] | None) -> str:
    """The table's verdict on a row's step convergence: the MAEs' largest change."""
    if not convergence:
        return "-"
    if convergence.get("status") != "ok":
        return "diverges"
    changes = [c for c in convergence["mae"].values() if c is not None]
    worst = max(changes, default=0.0)
    return f"{100 * worst:.2g}%" + ("" if worst <= convergence["tolerance"] else " (!)")
