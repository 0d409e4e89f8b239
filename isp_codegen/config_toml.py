"""The configuration as a commented TOML file that loads back to itself (``isp config``,
every record's ``config_toml``, tuned gains, a sweep run's config).

Each section gets a note above it and each key one beside it, units first; on a
gimbal other than the paper's the notes speak of its joints and a header says how
its default gains were found.
"""
from __future__ import annotations

import math
from typing import Any

from .config import Config

#: Comments printed above each section and beside each key: units first.
_SECTION_NOTES = {
    "gimbal": "Gimbal inertias and joint friction (paper Table 2). Friction on axis i:\n"
              "-viscous_i*dq_i - coulomb_i*sign(dq_i). The paper prints the roll joint's\n"
              "friction only; the same values are assumed for pitch and yaw.",
    "simulation": "Closed-loop integration.",
    "pid": "PID: tau = -(kp e + ki integral(e) dt + kd de), e = q - q_ref (paper Table 3).\n"
           "Vectors are per axis [roll, pitch, yaw].",
    "afsmc": "Adaptive fuzzy sliding-mode controller (paper Eq. 16-29, 42, Table 3).\n"
             "s = de + c e; tau = -((a + sigma) s + f u_f); df_ij/dt = gamma_ij s_i u_f,j;\n"
             "dsigma_i/dt = eta_i s_i^2 - sigma_leak_i sigma_i. Rows are [roll, pitch, yaw].",
    "smc": "Sliding-mode baseline, u_f = Phi_PB sign(s): the fields of [afsmc], with the\n"
           "adaptation off by default (gamma = 0, eta = 0; set them to turn it on).",
    "motion.sine": "`--motion sine`: angle_i = amplitude_i sin(2 pi frequency_i t + phase_i),\n"
                   "base ZYX Euler angles [roll, pitch, yaw].",
    "motion.boat": "`--motion boat`: synthetic sea (wave spectrum, seeded random phases)\n"
                   "through second-order roll, pitch and yaw responses of a small hull.\n"
                   "Defaults are typical small-craft values, not measurements.",
    "metrics": "What `isp compare` measures.",
    "hardware": "`isp compare --hardware`: the embedded C controller, sampled, through these\n"
                "sensors and motor; each item off by default. preset = \"small-gimbal\" starts\n"
                "from typical values (README, \"On your board\"); keys beside it override them.",
    "health": "What the run health check of `isp simulate` and `isp compare` calls a problem:\n"
              "each one is a warning line and an entry in the JSON (see the README).",
}
_KEY_NOTES = {
    "gimbal.inertia": "[kg m^2] I_Rx, I_Ry, I_Rz, I_Px, I_Py, I_Pz, I_Yx, I_Yy, I_Yz",
    "gimbal.viscous": "[N m s] D_R, D_P, D_Y",
    "gimbal.coulomb": "[N m] F_R, F_P, F_Y",
    "simulation.step": "[s] fixed integration step",
    "simulation.duration": "[s] simulated time",
    "simulation.log_every": "keep every k-th step in the results",
    "simulation.plant": '"full" (derived model) or "simplified" (paper Eq. 12)',
    "simulation.controller_rate": "[Hz] zero-order-hold sampling of the controller; "
                                  "0: continuous (smc: sampled at 1/step)",
    "simulation.torque_limit": "[N m] per-axis |tau| limit; inf: none",
    "simulation.friction_smoothing": "[rad/s] > 0: Coulomb friction F tanh(dq/eps); 0: F sign(dq)",
    "simulation.start": '"reference": on the reference, rates too (dq = dq_ref); '
                        '"rest": dq = 0 (the paper\'s zero initial conditions)',
    "pid.kp": "[N m/rad]",
    "pid.ki": "[N m/(rad s)]",
    "pid.kd": "[N m s/rad]",
    "c": "[1/s] sliding-surface slope",
    "a": "[N m s/rad] fixed gain on s",
    "gamma": "[-] adaptation rates of f, 3 x 3",
    "eta": "adaptation rate of sigma",
    "breakpoints": "a1..a7 of the five fuzzy sets of s, per axis (3 x 7)",
    "outputs": "[N m] outputs of NB, NM, ZO, PM, PB per axis (3 x 5)",
    "sigma_leak": "[1/s] leakage on sigma (0 in the paper)",
    "f0": "[-] initial adaptive matrix f (the paper does not give it)",
    "sigma0": "[N m s/rad] initial sigma",
    "motion.sine.amplitude_deg": "[deg]",
    "motion.sine.frequency": "[Hz]",
    "motion.sine.phase_deg": "[deg]",
    "motion.boat.hs": "[m] significant wave height",
    "motion.boat.tp": "[s] peak period",
    "motion.boat.spectrum": '"jonswap" or "pierson-moskowitz"',
    "motion.boat.peak_enhancement": "[-] JONSWAP gamma (3.3 standard)",
    "motion.boat.heading_deg": "[deg] mean wave direction off the bow (0 head seas, 90 beam)",
    "motion.boat.spreading": "cos^2 directional spreading (short-crested sea)",
    "motion.boat.natural_period": "[s] hull natural periods [roll, pitch, yaw]",
    "motion.boat.damping": "[-] damping ratios [roll, pitch, yaw]",
    "motion.boat.effective_slope": "[-] fraction of the wave slope the hull feels",
    "motion.boat.yaw_gain": "[-] yaw excitation per wave slope, relative to roll and pitch",
    "motion.boat.trim_deg": "[deg] mean attitude [roll, pitch, yaw]",
    "motion.boat.harmonics": "number of wave components",
    "motion.boat.seed": "seed of the random phases, frequencies and directions",
    "motion.boat.heave_period": "[s] natural heave period",
    "motion.boat.heave_damping": "[-] heave damping ratio",
    "motion.boat.heave_gain": "[-] static heave per unit wave elevation",
    "motion.boat.surge_sway_gain": "[-] share of the surface's orbital motion the hull follows",
    "motion.boat.lever_arm": "[m] O from the centre of motion, in B (x fwd, y stbd, z down)",
    "hardware.preset": '"" or "small-gimbal"',
    "hardware.sample_rate": "[Hz] controller sample rate, whole steps; 0: every step",
    "hardware.computation_delay": "apply each torque one sample after it is computed",
    "hardware.encoder_counts": "[counts/turn] encoder resolution; 0: exact angles",
    "hardware.joint_rate": '"ideal" or "encoder" (encoder difference over the sample)',
    "hardware.gyro_noise_density": "[rad/s/sqrt(Hz)] white noise (angle random walk)",
    "hardware.gyro_bias": "[rad/s] constant bias of the base gyro, in B",
    "hardware.gyro_bias_instability": "[rad/s] std of a Gauss-Markov bias; 0: none",
    "hardware.gyro_bias_time": "[s] correlation time of that bias",
    "hardware.motor_bandwidth": "[Hz] current loop as a first-order lag; 0: none",
    "hardware.precision": '"double" or "float": the build of the C that flies',
    "hardware.seed": "seed of the gyro noise and bias instability",
    "metrics.skip": "[s] initial transient left out of the metrics (paper: none)",
    "metrics.hf_cutoff": "[Hz] torque power above this counts as chattering",
    "health.joint_range_deg": "[deg] [min, max] by joint name; assumed, set your gimbal's",
    "health.startup": "[s] start-up left out of the torque checks",
    "health.at_limit_share": "[-] torque at its limit longer than this share of the run",
    "health.hf_share": "[-] torque power above metrics.hf_cutoff beyond this share ...",
    "health.switching_rate": "[1/s] ... with more swings a second than this: chattering",
    "health.growth_window": "[-] last part of the run an adaptive gain's trend is taken over",
    "health.growth_share": "[-] a gain growing more than this share over it is still growing",
}


def default_toml(config: Config | None = None, gimbal=None) -> str:
    """The configuration as a commented TOML document that loads back to ``config``
    (with ``gimbal``, a ``GimbalModel`` other than the paper's, for its joints)."""
    plain = (config or Config()).to_dict()
    lines = ["# isp_codegen configuration. Every key is optional: delete what you do not",
             "# change. SI units and radians unless the key name says deg."]
    if gimbal is None:
        lines += ["# Per-axis vectors are [roll, pitch, yaw].", ""]
    else:
        lines += _gimbal_header(gimbal)
    names = ("gimbal", "simulation", "pid", "afsmc", "smc") if gimbal is None else \
        ("simulation", "pid", "afsmc", "smc")
    sections: list[tuple[str, dict]] = [(name, plain[name]) for name in names]
    sections += [(f"motion.{name}", table) for name, table in plain["motion"].items()]
    # Every other section, in the Config's order: a section added to Config is printed
    # (and so recorded with every result) without a change here.
    sections += [(name, table) for name, table in plain.items()
                 if name not in ("gimbal", "simulation", "pid", "afsmc", "smc", "motion")]
    for name, table in sections:
        lines += [f"# {line}" for line in
                  _joint_words(_SECTION_NOTES.get(name, ""), gimbal).splitlines()]
        lines.append(f"[{name}]")
        for key, value in table.items():
            note = _joint_words(_KEY_NOTES.get(f"{name}.{key}") or _KEY_NOTES.get(key), gimbal)
            if (name, key) == ("health", "joint_range_deg"):
                lines += _joint_ranges_lines(value, set((config or Config()).health.joint_range_set),
                                             note)
                continue
            line = f"{key} = {_toml_value(value)}"
            if note and ("\n" in line or len(line) + len(note) > 96):
                lines += [f"# {key}: {note}", line]  # too long to share a line
            else:
                lines.append(line + (f"  # {note}" if note else ""))
        lines.append("")
    return "\n".join(lines)


def _joint_words(note: str | None, gimbal) -> str | None:
    """A note about the paper's three axes, said of ``gimbal``'s joints (None: as it is)."""
    if note is None or gimbal is None:
        return note
    return (note.replace("per axis [roll, pitch, yaw]", f"per joint [{', '.join(gimbal.joints)}]")
            .replace("Rows are [roll, pitch, yaw]", f"Rows are [{', '.join(gimbal.joints)}]")
            .replace("3 x 3", f"{gimbal.n} x {gimbal.n}").replace("3 x ", f"{gimbal.n} x ")
            .replace("per axis (", "per joint ("))


def _gimbal_header(gimbal) -> list[str]:
    """Which gimbal the file is for, its joints, and how their default gains were found."""
    from .params import AXES

    rows, ratios = gimbal.paper_rows(), gimbal.inertia_ratios()
    inertia = gimbal.effective_inertia()
    lines = [f"# For the gimbal {gimbal.name} ({gimbal.description.chain_text()}): fly it with",
             f"# --gimbal {gimbal.spec}. Per-joint vectors and matrix rows are its joints in",
             f"# state order, [{', '.join(gimbal.joints)}]; its bodies are in its file.",
             "# Default gains: the paper's Table 3 row of the joint turning about the same axis",
             "# letter, scaled by r = M_kk(q = 0) / the paper joint's (kp, ki, kd, a, eta,",
             "# sigma0, outputs times r; gamma_kl times r_k / r_l^2; f0_kl times r_k / r_l):"]
    for joint, row, r, m in zip(gimbal.joints, rows, ratios, inertia):
        lines.append(f"#   {joint}: the paper's {AXES[row]} row, M_kk = {m:.4g} kg m^2, "
                     f"r = {r:.4g}")
    return lines + [""]


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"  # TOML's own spelling
        return repr(value)  # shortest text that reads back to the same double
    if isinstance(value, int):
        return str(value)
    if isinstance(value, dict):  # an inline table, keys quoted unless bare
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        if value and isinstance(value[0], list):  # a matrix: one row a line
            return "[\n" + "".join(f"    {_toml_value(row)},\n" for row in value) + "]"
        return "[" + ", ".join(_toml_value(float(v)) for v in value) + "]"
    raise TypeError(f"no TOML text for {value!r}")


def _toml_key(key: str) -> str:
    """A TOML key: bare when it may be (letters, digits, - and _), else quoted."""
    if key and all(c.isascii() and (c.isalnum() or c in "-_") for c in key):
        return key
    return _toml_value(key)


def _joint_ranges_lines(ranges: dict[str, Any], given: set[str], note: str | None) -> list[str]:
    """``health.joint_range_deg``: the ranges a file set, as a key; the assumed ones (the
    defaults by axis letter) as a comment, so that the file reads back with the same
    ranges and the same of them assumed (a record reruns its health to the bit)."""
    lines = [f"# joint_range_deg: {note}"] if note else []
    assumed = {joint: value for joint, value in ranges.items() if joint not in given}
    if assumed:
        lines.append(f"# assumed (not set; uncomment to set): joint_range_deg = "
                     f"{_toml_value(assumed)}")
    if len(assumed) < len(ranges):
        lines.append(f"joint_range_deg = "
                     f"{_toml_value({j: v for j, v in ranges.items() if j in given})}")
    return lines
