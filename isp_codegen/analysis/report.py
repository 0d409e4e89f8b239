"""What `isp analyze` reports for one controller: poles, step limits, margins, equivalent gains."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..controllers import controller_info
from .equivalent import equivalent_gains
from .linearize import OPERATING_POINT, linearize, run_spec
from .margins import all_margins
from .stability import stability_limits


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _pair(z: complex) -> list[float]:
    return [float(z.real), float(z.imag)]


def analyze_controller(controller: str, config, plant: str | None = None,
                       gimbal=None, hardware: bool = False) -> dict[str, Any]:
    """The linear analysis of ``controller`` with ``config``'s gains on ``gimbal``.

    Parameters
    ----------
    controller : "afsmc", "pid" or "smc"
    config : Config made for ``gimbal`` (its bodies on the paper preset, gains, options)
    plant : "full" or "simplified" (the paper preset only); None: the config's
    gimbal : GimbalModel, a preset's name or a gimbal file; None: the paper preset
    hardware : also the margins with ``config``'s ``[hardware]`` board in the loop
        (``hardware_margins``: its delay, sensor lags and the controller's filters)

    Returns
    -------
    dict
        ``poles`` (list of [re, im] [rad/s], fastest first), ``frozen_states``
        (states that do not move at the operating point; each adds a pole at
        0), ``fastest_pole_rad_s``, ``limiting_pole``, ``max_stable_rk4_step_s``
        (the continuous law under RK4) [s], ``max_stable_sample_period_s`` (the
        law sampled with zero-order hold) [s], ``flown_limit_s`` (the limit that
        applies to how ``isp simulate`` flies it by default: the sample period
        for smc, which is sampled at 1/step, the RK4 step otherwise),
        ``margins`` per joint, and for afsmc and smc ``equivalent_gains`` per
        joint; ``zero_pole_states`` (the states the poles at 0 live on); with
        ``hardware``, ``hardware_margins``; every per-joint figure keyed by the
        gimbal's joint names.
    """
    spec = run_spec(controller, config, gimbal, plant)
    linear = linearize(spec)
    limits = stability_limits(linear)
    sampled_by_default = (controller_info(controller).sampled_by_default
                          or config.simulation.controller_rate > 0)
    out: dict[str, Any] = {
        "plant": spec.plant,
        "poles": [_pair(z) for z in limits.poles],
        "frozen_states": [name for name, f in zip(linear.state_names, linear.frozen) if f],
        "fastest_pole_rad_s": limits.fastest_pole_rad_s,
        "limiting_pole": None if limits.limiting_pole is None else _pair(limits.limiting_pole),
        # None: no limit (every pole at 0, or stable at every period tried)
        "max_stable_rk4_step_s": _finite(limits.max_stable_rk4_step_s),
        "max_stable_sample_period_s": _finite(limits.max_stable_sample_period_s),
        "flown_limit_s": _finite(limits.max_stable_sample_period_s if sampled_by_default
                                 else limits.max_stable_rk4_step_s),
        "margins": all_margins(linear),
    }
    if controller_info(controller).sliding:
        out["equivalent_gains"] = equivalent_gains(controller, spec.law_params, linear.joints)
    out["zero_pole_states"] = zero_pole_states(linear)
    if hardware:
        out["hardware_margins"] = board_margins(spec, linear, config, out["margins"])
    modes = structural_modes(spec, out["margins"])
    if modes:   # only a gimbal with a two-mass joint (``loop.plant_elements``)
        out["structural_modes"] = modes
    return out


#: A pole this close to 0 [rad/s] is one at 0 (as the text counts them).
ZERO_POLE_RAD_S = 1e-9
#: What the states that carry poles at 0 are, for the text (the names before "[").
STATE_MEANINGS = {"q_ref": "the reference", "sigma": "the adaptive gains",
                  "f": "the adaptive gains", "integral": "the PID integral",
                  "q": "the joint angles", "dq": "the joint rates",
                  "friction_mode": "the stick-slip joints' modes",
                  "friction_event_t": "their last switch instants",
                  "bristle": "the LuGre bristles"}


def _zero_subspace(a: np.ndarray) -> np.ndarray:
    """An orthonormal basis (n, k) of the invariant subspace of ``a``'s k eigenvalues at
    0 (their eigenvectors and Jordan chains), from an ordered Schur form."""
    from scipy.linalg import schur

    _, basis, count = schur(a, output="complex", sort=lambda z: abs(z) <= ZERO_POLE_RAD_S)
    return basis[:, :count]


def zero_pole_states(linear) -> list[str]:
    """The states the k poles at 0 live on, one per pole: the k states that best span the
    right invariant subspace of A's eigenvalues at 0 (the motions that stand still),
    each row weighted by the state's weight in the left one (w^T A = 0: what nothing
    pulls back), chosen by a column-pivoted QR. So the reference's pole is q_ref's,
    not the joint angle's that follows it; a frozen adaptive gain's its own; a free
    joint's two its angle and rate; a joint with viscous friction and no stiffness
    its angle; an integral no gain reads its own."""
    from scipy.linalg import qr

    if linear.A.size == 0:
        return []
    right = _zero_subspace(linear.A)
    if right.shape[1] == 0:
        return []
    left = np.linalg.norm(_zero_subspace(linear.A.T), axis=1)
    _, _, pivots = qr((right * left[:, None]).T, mode="economic", pivoting=True)
    chosen = set(pivots[:right.shape[1]].tolist())
    return [name for k, name in enumerate(linear.state_names) if k in chosen]


#: What a plant element's state at a joint is (its name is ``<state>_<joint>``).
PLANT_STATE_MEANINGS = {"cable_friction": "the cable harness's Dahl friction",
                        "rotor_angle": "the rotors' angles", "rotor_rate": "the rotors' rates",
                        "current_integral": "the current loops' integrals",
                        "current": "the motor currents", "notch_rate": "the drive notch",
                        "notch": "the drive notch"}


def _meaning(base: str) -> str | None:
    if base in STATE_MEANINGS:
        return STATE_MEANINGS[base]
    for prefix, meaning in PLANT_STATE_MEANINGS.items():   # longest prefixes first
        if base.startswith(prefix + "_"):
            return meaning
    return None


def _zero_pole_text(states: list[str]) -> str:
    """"q_ref, sigma, f: the reference, the adaptive gains" from the states' names (a
    state without a known meaning is named only)."""
    bases = list(dict.fromkeys(n.split("[")[0] for n in states))
    meanings = list(dict.fromkeys(m for m in map(_meaning, bases) if m is not None))
    return f"{', '.join(bases)}: {', '.join(meanings)}" if meanings else ", ".join(bases)


def board_margins(spec, linear, config, margins: dict[str, Any]) -> dict[str, Any]:
    """``hardware_margins`` of the run's loop with ``config``'s ``[hardware]`` board, at
    its sample period (the plant's step at ``sample_rate`` 0)."""
    from ..errors import UserError
    from ..loop.loops import closed_loop
    from .hardware_margins import hardware_margins, sample_period

    hw = config.hardware
    if controller_info(spec.controller).written and (hw.derivative_filter or hw.sliding_filter
                                                     or hw.stabilization == "direct"):
        # as the hardware loop refuses them (board.hardware.hardware_spec)
        raise UserError(f"hardware.derivative_filter, hardware.sliding_filter and "
                        f'hardware.stabilization = "direct" are the built-in controllers\' '
                        f"C's; the law {spec.controller} has none of them: turn them off for it")
    loop = closed_loop(spec.controller, spec.plant, False, spec.gimbal_model)
    period = sample_period(config, spec.step)
    try:
        return hardware_margins(linear, tuple(loop.law_state_names), config.hardware,
                                spec.controller, period, margins)
    except ValueError as exc:   # a law that reads the plant other than through q and dq
        raise UserError(f"--hardware: {spec.controller}: {exc}, which the board's margins "
                        f"need (its sensors act on q and dq)") from None


def structural_modes(spec, margins: dict[str, Any]) -> dict[str, Any]:
    """Each two-mass joint's passive shaft mode [Hz] beside the loop's crossover there,
    and whether the mode lies inside the loop's bandwidth (below its crossover)."""
    from ..loop.plant_elements import shaft_modes

    out = {}
    for joint, hz in shaft_modes(spec.gimbal_model, spec.bodies).items():
        crossover = margins.get(joint, {}).get("crossover_hz")
        out[joint] = {"passive_hz": hz, "crossover_hz": crossover,
                      "inside_bandwidth": crossover is not None and hz < crossover}
    return out


class Analysis(dict):
    """The JSON object of `isp analyze` (a dict: the contract's keys), with
    :meth:`to_json` (the object) and :meth:`to_table` (the text `isp analyze` prints)."""

    def to_json(self) -> dict[str, Any]:
        return dict(self)

    def to_table(self) -> str:
        return format_analysis(self)


def analyze(controllers=None, config=None, plant: str | None = None,
            gimbal=None, hardware: bool = False) -> Analysis:
    """The linear analysis of `isp analyze`: the gimbal, the operating point and each
    controller's analysis (``analyze_controller``).

    Parameters
    ----------
    controllers : names (default: every controller).
    config : a Config made for ``gimbal`` (None: its defaults).
    plant : "full" or "simplified"; None: the config's.
    gimbal : a preset's name, a gimbal file or a ``GimbalModel``; None: the paper's.
    hardware : also each controller's ``hardware_margins`` (``config``'s [hardware]).
    """
    from ..config import default_config
    from ..gimbal.gimbal_model import gimbal_model
    from ..params import CONTROLLERS

    model = gimbal_model(gimbal)
    config = config if config is not None else default_config(model)
    controllers = list(CONTROLLERS) if controllers is None else list(controllers)
    return Analysis({"gimbal": model.describe(), "joints": list(model.joints),
                     "operating_point": OPERATING_POINT,
                     "controllers": {c: analyze_controller(c, config, plant, model, hardware)
                                     for c in controllers}})


def _fmt(value, spec: str = ".4g") -> str:
    return "-" if value is None else format(value, spec)


def _board_lines(board: dict[str, Any], width: int) -> list[str]:
    """The margins with the board, each beside the continuous loop's (in brackets)."""
    gain = lambda v: "inf" if v is None else f"{v:.3g} dB"
    lines = [f"  margins with the board ({board['sample_rate_hz']:.5g} Hz, delay "
             f"{board['delay_s']:.4g} s with the hold's half sample; without it in brackets):"]
    for joint, m in board["joints"].items():
        w, o = m["with"], m["without"]
        lines.append(f"    {joint:{width}s} gain {gain(w['gain_db']):>9s} ({gain(o['gain_db'])})"
                     f"   phase {_fmt(w['phase_deg'], '.3g'):>5s} deg ({_fmt(o['phase_deg'], '.3g')})"
                     f"   crossover {_fmt(w['crossover_hz'], '.4g')} Hz "
                     f"({_fmt(o['crossover_hz'], '.4g')})   delay margin "
                     f"{_fmt(w['delay_margin_s'], '.3g')} s ({_fmt(o['delay_margin_s'], '.3g')})")
        if "sampled" in m:
            x = m["sampled"]
            lines.append(f"    {'':{width}s} sampled loop: gain {gain(x['gain_db'])}   phase "
                         f"{_fmt(x['phase_deg'], '.3g')} deg   crossover "
                         f"{_fmt(x['crossover_hz'], '.4g')} Hz   delay margin "
                         f"{_fmt(x['delay_margin_s'], '.3g')} s")
        if m["phase_cost_deg"]:
            lines.append(f"    {'':{width}s} phase at crossover: " + ", ".join(
                f"{name} {deg + 0.0:+.3g} deg" for name, deg in m["phase_cost_deg"].items()))
    if board["outside"]:
        lines.append(f"    outside the loop on a still base: {', '.join(board['outside'])}")
    return lines


def format_analysis(payload: dict[str, Any]) -> str:
    """The analysis as text for people."""
    lines = []
    if "gimbal" in payload:
        lines.append(f"Gimbal {payload['gimbal']['name']}: {payload['gimbal']['chain']}.")
    lines += [f"Linearized at: {payload['operating_point']}.", ""]
    for name, c in payload["controllers"].items():
        width = max(5, *(len(j) for j in c["margins"]))
        moving = [complex(*p) for p in c["poles"] if abs(complex(*p)) > 1e-9]
        lines.append(f"{name} ({c['plant']} plant)")
        lines.append("  poles [rad/s]: " + ", ".join(
            f"{z.real:.4g}" if abs(z.imag) < 1e-9 else f"{z.real:.4g}{z.imag:+.4g}j"
            for z in moving) + (f"; and {len(c['poles']) - len(moving)} at 0 (on "
                                f"{_zero_pole_text(c.get('zero_pole_states', []))})"
                                if len(moving) < len(c["poles"]) else ""))
        lines.append(f"  fastest pole {c['fastest_pole_rad_s']:.4g} rad/s: largest stable RK4 "
                     f"step {_fmt(c['max_stable_rk4_step_s'])} s; sampled with zero-order hold: "
                     f"period up to {_fmt(c['max_stable_sample_period_s'])} s")
        lines.append("  margins (loop broken at each torque input):")
        for joint, m in c["margins"].items():
            gain = "inf" if m["gain_db"] is None else f"{m['gain_db']:.3g} dB"
            lines.append(f"    {joint:{width}s} gain {gain:>10s}   phase "
                         f"{_fmt(m['phase_deg'], '.3g'):>5s} deg"
                         f"   crossover {_fmt(m['crossover_hz'], '.4g')} Hz")
        if "hardware_margins" in c:
            lines += _board_lines(c["hardware_margins"], width)
        if "equivalent_gains" in c:
            lines.append("  equivalent linear gains at s = 0:")
            for joint, g in c["equivalent_gains"].items():
                text = f"    {joint:{width}s} kd {g['kd']:.4g} N m s/rad, kp {g['kp']:.4g} N m/rad"
                if g.get("linear_region_s") is not None:
                    lo, hi = g["linear_region_s"]
                    elo, ehi = g["linear_region_e_rad"]
                    text += (f"; linear for s in [{lo:.3g}, {hi:.3g}] rad/s "
                             f"(|e| up to {min(abs(elo), abs(ehi)):.3g} rad at rest)")
                elif name == "smc":
                    text += f"; plus {g['switching_nm']:.3g} N m sign(s): no linear region"
                lines.append(text)
        for joint, mode in c.get("structural_modes", {}).items():
            where = (f"inside the loop's bandwidth (crossover {mode['crossover_hz']:.4g} Hz): "
                     "the loop must not reach it" if mode["inside_bandwidth"] else
                     f"crossover {_fmt(mode['crossover_hz'], '.4g')} Hz")
            lines.append(f"  shaft mode of {joint}: {mode['passive_hz']:.4g} Hz passive "
                         f"(sqrt(k (1/J_motor + 1/J_load))), {where}")
        lines.append("")
    return "\n".join(lines)
