"""The paper's printed formulas, transcribed as printed, to compare the derivation against.

Nothing here is used to build the generated functions: they come from the
frames (``derive.dynamics``). This module only writes down what the paper
prints, equation by equation, so that ``derive.crosscheck`` can compare.

Equation numbers: "Eq. (n)" is the main text (Section 2), "Eq. (An)" is
Appendix A1, whose equations restart at (1). The appendix's A-terms are the
entries of the mass matrix (App. A1 Eq. 1-3):

    A_Rphi ddphi + A_Rpsi ddpsi                  = MXR
    A_Ptheta ddtheta + A_Ppsi ddpsi              = MYP
    A_Yphi ddphi + A_Ytheta ddtheta + A_Ypsi ddpsi = MZY

The text of the paper comes from a scan of typeset equations. Where it is
garbled, the most plausible reading is transcribed and a comment starting with
``Reading:`` says how it was read. Where the paper writes a component of an
inertial angular velocity (omega^R_IRz and the like) without expanding it, the
derived kinematics (``derive.kinematics``: w_yaw, w_pitch, w_roll, each in its
own frame) supply it; the kinematics themselves are checked against Eq. (3).

Symbols are those of ``derive.frames.make_symbols()``: the paper's p, q, r are
the base rates ``w``; its dot-p, dot-q, dot-r are ``dw``.
"""
from __future__ import annotations

import sympy as sp

from .frames import GimbalSymbols


def _names(s: GimbalSymbols):
    """The paper's letters, unpacked once so that the formulas below read like the paper."""
    phi, theta, psi = s.q
    dphi, dtheta, dpsi = s.dq
    p, q, r = s.w
    dp, dq, dr = s.dw
    return phi, theta, psi, dphi, dtheta, dpsi, p, q, r, dp, dq, dr


# --- Main text -------------------------------------------------------------------------

def eq3_yaw_angular_acceleration(s: GimbalSymbols) -> sp.Matrix:
    """Eq. (3): the yaw gimbal's inertial angular acceleration, in Y [rad/s^2].

    Reading: the left-hand side is printed ``dot(phi)^Y_IY``; it is dot(omega)^Y_IY
    (the text before it says "angular accelerations of each gimbal").
    """
    phi, theta, psi, dphi, dtheta, dpsi, p, q, r, dp, dq, dr = _names(s)
    ddpsi = s.ddq[2]
    c, si = sp.cos(psi), sp.sin(psi)
    return sp.Matrix([
        c * (dp + q * dpsi) + si * (dq - p * dpsi),
        c * (dq - p * dpsi) - si * (dp + q * dpsi),
        dr + ddpsi,
    ])


def eq7_accelerations(a: dict[str, sp.Expr], mxr: sp.Expr, myp: sp.Expr,
                      mzy: sp.Expr) -> sp.Matrix:
    """Eq. (7a-c): the joint accelerations, returned in the order [ddphi, ddtheta, ddpsi].

    ``a`` maps the A-term names (A_Rphi, A_Rpsi, A_Ptheta, A_Ppsi, A_Yphi, A_Ytheta,
    A_Ypsi) to expressions. The paper prints (a) for ddpsi, (b) for ddtheta and
    (c) for ddphi, over one common denominator. The paper's ``A_{p psi}`` (lower-case
    p) is A_Ppsi.
    """
    den = (a["A_Ppsi"] * a["A_Rphi"] * a["A_Ytheta"]
           - a["A_Ptheta"] * a["A_Rphi"] * a["A_Ypsi"]
           + a["A_Ptheta"] * a["A_Rpsi"] * a["A_Yphi"])
    ddpsi = (a["A_Ptheta"] * a["A_Yphi"] * mxr + a["A_Rphi"] * a["A_Ytheta"] * myp
             - a["A_Ptheta"] * a["A_Rphi"] * mzy) / den                                # (7a)
    ddtheta = (-a["A_Ppsi"] * a["A_Yphi"] * mxr
               + (a["A_Rpsi"] * a["A_Yphi"] - a["A_Rphi"] * a["A_Ypsi"]) * myp
               + a["A_Ppsi"] * a["A_Rphi"] * mzy) / den                                # (7b)
    ddphi = (a["A_Ppsi"] * a["A_Ytheta"] * mxr - a["A_Ptheta"] * a["A_Ypsi"] * mxr
             - a["A_Rpsi"] * a["A_Ytheta"] * myp + a["A_Ptheta"] * a["A_Rpsi"] * mzy) / den  # (7c)
    return sp.Matrix([ddphi, ddtheta, ddpsi])


def eq12_simplified_accelerations(s: GimbalSymbols, a_ypsi: sp.Expr, mxr: sp.Expr,
                                  myp: sp.Expr, mzy: sp.Expr) -> sp.Matrix:
    """Eq. (12a-c), the simplified model, in the order [ddphi (b), ddtheta (a), ddpsi (c)].

    ``a_ypsi`` is the A_Ypsi to use: the paper writes the symbol and refers to
    App. A1 for it.
    """
    i_rx, i_ry = s.inertia[0], s.inertia[1]
    i_py = s.inertia[4]
    sin_t = sp.sin(s.q[1])
    reduced = a_ypsi - i_rx * sin_t ** 2
    ddtheta = myp / (i_py + i_ry)                                              # (12a)
    ddphi = a_ypsi / (i_rx * reduced) * mxr + sin_t / reduced * mzy           # (12b)
    ddpsi = 1 / reduced * mzy + sin_t / reduced * mxr                         # (12c)
    return sp.Matrix([ddphi, ddtheta, ddpsi])


def _yaw_sum_of_inertias(s: GimbalSymbols) -> sp.Expr:
    """I_Yz + I_Pz + I_Rz, the denominator Eq. (22) and (23) use (Eq. 14's approximation)."""
    i = s.inertia
    return i[8] + i[5] + i[2]


def eq22_matrix_f(s: GimbalSymbols) -> sp.Matrix:
    """Eq. (22): F, with ddq = F [MXR, MYP, MZY] (Eq. 19), rows [phi, theta, psi]."""
    i_rx, i_ry, i_py = s.inertia[0], s.inertia[1], s.inertia[4]
    k = _yaw_sum_of_inertias(s)
    sin_t = sp.sin(s.q[1])
    return sp.Matrix([
        [1 / i_rx, 0, sin_t / k],
        [0, 1 / (i_py + i_ry), 0],
        [sin_t / k, 0, 1 / k],
    ])


def eq23_det_f(s: GimbalSymbols) -> sp.Expr:
    """Eq. (23), first line: det F."""
    i_rx, i_ry, i_py = s.inertia[0], s.inertia[1], s.inertia[4]
    k = _yaw_sum_of_inertias(s)
    sin_t = sp.sin(s.q[1])
    return 1 / (i_rx * (i_py + i_ry) * k) - sin_t ** 2 / ((i_py + i_ry) * k ** 2)


def eq23_det_f_factored_as_printed(s: GimbalSymbols) -> sp.Expr:
    """Eq. (23), second line, as printed.

    Reading: the line ends ``x 1/(23)``: the equation number has slid into a
    fraction and is dropped. What is left, 1/((I_Py + I_Ry) K) x 1/(I_Rx - sin^2/K)
    with K = I_Yz + I_Pz + I_Rz, is transcribed as printed even though it subtracts
    a 1/(kg m^2) from a kg m^2.
    """
    i_rx, i_ry, i_py = s.inertia[0], s.inertia[1], s.inertia[4]
    k = _yaw_sum_of_inertias(s)
    sin_t = sp.sin(s.q[1])
    return 1 / ((i_py + i_ry) * k) * 1 / (i_rx - sin_t ** 2 / k)


def eq23_det_f_factored_plausible(s: GimbalSymbols) -> sp.Expr:
    """Eq. (23), second line, read as the factorization the first line allows.

    Reading: 1/((I_Py + I_Ry) K) x (1/I_Rx - sin^2/K): the same symbols as printed,
    with the parenthesis around 1/I_Rx that makes the units agree.
    """
    i_rx, i_ry, i_py = s.inertia[0], s.inertia[1], s.inertia[4]
    k = _yaw_sum_of_inertias(s)
    sin_t = sp.sin(s.q[1])
    return 1 / ((i_py + i_ry) * k) * (1 / i_rx - sin_t ** 2 / k)


# --- Appendix A1 -----------------------------------------------------------------------

def a_terms(s: GimbalSymbols) -> dict[str, sp.Expr]:
    """App. A1 Eq. (4)-(10): the A-terms [kg m^2], keyed by the contract's names."""
    phi, theta = s.q[0], s.q[1]
    i_rx, i_ry, i_rz, i_px, i_py, i_pz, _, _, i_yz = s.inertia
    s_t, c_t, s_p, c_p = sp.sin(theta), sp.cos(theta), sp.sin(phi), sp.cos(phi)
    return {
        "A_Rphi": i_rx,                                                          # (A4)
        # Reading: printed with the label "A_Rth"; it is the coefficient of ddpsi in
        # App. A1 Eq. (1), A_Rpsi (there is no ddtheta in that equation).
        "A_Rpsi": -s_t * i_rx,                                                   # (A5)
        "A_Ptheta": i_py + i_ry * c_p ** 2 + i_rz * s_p ** 2,                    # (A6)
        "A_Ppsi": c_t * s_p * c_p * (i_ry - i_rz),                               # (A7)
        "A_Yphi": -i_rx * s_t,                                                   # (A8)
        # Printed with lower-case I_px and I_pz; read as I_Px and I_Pz.
        "A_Ypsi": (i_yz - s_t ** 2 * (i_px - i_rx)
                   + c_t ** 2 * (i_pz + i_rz * c_p ** 2 + i_ry * s_p ** 2)),   # (A9)
        "A_Ytheta": c_t * s_p * c_p * (i_ry - i_rz),                             # (A10)
    }


def joint_torques(s: GimbalSymbols) -> sp.Matrix:
    """App. A1 Eq. (14)-(16): [M_PRx, M_YPy, M_BYZ] [N m].

    The paper's D_PR, D_YP, D_BY are the contract's viscous [D_R, D_P, D_Y], and
    F_PR, F_YP, F_BY its coulomb [F_R, F_P, F_Y].
    """
    dphi, dtheta, dpsi = s.dq
    (d_pr, d_yp, d_by), (f_pr, f_yp, f_by) = s.viscous, s.coulomb
    tau_r, tau_p, tau_y = s.tau
    return sp.Matrix([
        -d_pr * dphi - f_pr * sp.sign(dphi) + tau_r,                             # (A14)
        -d_yp * dtheta - f_yp * sp.sign(dtheta) + tau_p,                         # (A15)
        -d_by * dpsi - f_by * sp.sign(dpsi) + tau_y,                             # (A16)
    ])


def _brackets(s: GimbalSymbols) -> dict[str, sp.Expr]:
    """The square brackets the appendix repeats, each exactly as it is printed.

    The names are handles only ("x_rates" is the bracket that, times c_theta, starts
    the x component of the pitch gimbal's angular acceleration); nothing relies on
    what they stand for: the comparison is of the assembled MXR, MYP, MZY.
    """
    phi, theta, psi, dphi, dtheta, dpsi, p, q, r, dp, dq, dr = _names(s)
    s_psi, c_psi = sp.sin(psi), sp.cos(psi)
    s_t, c_t = sp.sin(theta), sp.cos(theta)
    return {
        # [(p. + q psi.) c_psi + (q. - p psi.) s_psi - (r + psi.) theta.]
        "x_rates": (dp + q * dpsi) * c_psi + (dq - p * dpsi) * s_psi - (r + dpsi) * dtheta,
        # (p c_psi + q s_psi)
        "pc_qs": p * c_psi + q * s_psi,
        # [(q. - p psi.) c_psi - (p. + q psi.) s_psi]
        "y_rates": (dq - p * dpsi) * c_psi - (dp + q * dpsi) * s_psi,
        # (q c_psi - p s_psi + theta.)
        "qc_ps_dtheta": q * c_psi - p * s_psi + dtheta,
        # [(q. - p psi.) s_psi + (p. + q psi.) c_psi - (r + psi.) theta.]
        "x_rates_reordered": (dq - p * dpsi) * s_psi + (dp + q * dpsi) * c_psi - (r + dpsi) * dtheta,
        # [(r + psi.) c_theta + (p c_psi + q s_psi) s_theta]
        "z_rate": (r + dpsi) * c_t + (p * c_psi + q * s_psi) * s_t,
    }


def _roll_y_and_z_groups(s: GimbalSymbols, w_roll: sp.Matrix) -> tuple[sp.Expr, sp.Expr]:
    """The I_Ry and I_Rz groups that MYP prints, and MZY repeats.

    Returns (roll_y, roll_z):

        roll_y = I_Ry ( {[r. + (p c_psi + q s_psi) theta.] c_theta - (q c_psi - p s_psi + theta.) phi.
                         + [(q. - p psi.) s_psi + (p. + q psi.) c_psi - (r + psi.) theta.] s_theta} s_phi
                        + {(q. - p psi.) c_psi - (p. + q psi.) s_psi
                           + [(r + psi.) c_theta + (p c_psi + q s_psi) s_theta] phi.} c_phi )
                 + (I_Rx - I_Rz) omega^R_IRx omega^R_IRz
        roll_z = I_Rz ( ([r. + ...] c_theta - (...) phi. + [...] s_theta) c_phi
                        - [(q. - p psi.) c_psi - (p. + q psi.) s_psi + [...] phi.] s_phi )
                 + (I_Ry - I_Rx) omega^R_IRy omega^R_IRx

    Reading: in MYP the brace after ``I_Ry`` closes after the s_phi group, which would
    leave the c_phi group without any inertia (an angular acceleration added to a
    torque); the brace is read as enclosing both groups. Likewise the parenthesis
    opened by ``I_Rz((`` is not closed before the gyroscopic term; it is read as
    closing after the s_phi group.
    """
    theta = s.q[1]
    dphi, dtheta = s.dq[0], s.dq[1]
    dr = s.dw[2]
    i_rx, i_ry, i_rz = s.inertia[0], s.inertia[1], s.inertia[2]
    s_t, c_t = sp.sin(theta), sp.cos(theta)
    s_f, c_f = sp.sin(s.q[0]), sp.cos(s.q[0])
    b = _brackets(s)
    z_group = ((dr + b["pc_qs"] * dtheta) * c_t - b["qc_ps_dtheta"] * dphi
               + b["x_rates_reordered"] * s_t)
    y_group = b["y_rates"] + b["z_rate"] * dphi
    roll_y = i_ry * (z_group * s_f + y_group * c_f) + (i_rx - i_rz) * w_roll[0] * w_roll[2]
    roll_z = i_rz * (z_group * c_f - y_group * s_f) + (i_ry - i_rx) * w_roll[1] * w_roll[0]
    return roll_y, roll_z


def mxr(s: GimbalSymbols, w_roll: sp.Matrix) -> sp.Expr:
    """App. A1 Eq. (11): MXR [N m].

    ``w_roll`` is omega^R_IR from the derived kinematics (the paper writes its
    components without expanding them).
    """
    theta = s.q[1]
    dtheta = s.dq[1]
    dr = s.dw[2]
    i_rx, i_ry, i_rz = s.inertia[0], s.inertia[1], s.inertia[2]
    b = _brackets(s)
    m_prx = joint_torques(s)[0]
    return (m_prx
            - i_rx * (b["x_rates"] * sp.cos(theta) + (-dr - b["pc_qs"] * dtheta) * sp.sin(theta))
            - (i_rz - i_ry) * w_roll[2] * w_roll[1])                              # (A11)


def myp(s: GimbalSymbols, w_pitch: sp.Matrix, w_roll: sp.Matrix) -> sp.Expr:
    """App. A1 Eq. (12) (printed without a number): MYP [N m].

    ``w_pitch`` and ``w_roll`` are omega^P_IP and omega^R_IR from the derived
    kinematics. Reading of the roll groups: see ``_roll_y_and_z_groups``; the
    parenthesis opened by ``- c_phi (`` closes after the (I_Rx - I_Rz) term and the
    one opened by ``+ s_phi (`` after the (I_Ry - I_Rx) term.
    """
    phi = s.q[0]
    i_px, i_py, i_pz = s.inertia[3], s.inertia[4], s.inertia[5]
    b = _brackets(s)
    m_ypy = joint_torques(s)[1]
    roll_y, roll_z = _roll_y_and_z_groups(s, w_roll)
    return (m_ypy - i_py * b["y_rates"] - (i_px - i_pz) * w_pitch[0] * w_pitch[2]
            - sp.cos(phi) * roll_y
            + sp.sin(phi) * roll_z)                                              # (A12)


def mzy_terms(s: GimbalSymbols, w_yaw: sp.Matrix, w_pitch: sp.Matrix,
              w_roll: sp.Matrix) -> dict[str, sp.Expr]:
    """App. A1 Eq. (13) (printed without a number, labelled "ZY"): MZY by its printed groups.

    The groups add up to MZY [N m]; they are kept apart, in the order and with the
    signs printed, so that a comparison can say which group differs:

    - ``joint``: M_BYZ
    - ``yaw_rdot``: - I_YZ r.
    - ``yaw_gyro``: + (I_YY - I_YX) omega^Y_IYx omega^Y_IYy
    - ``s_theta_pitch``: s_theta ( I_PX ([...] c_theta + [r. - (p c_psi + q s_psi) theta.] s_theta)
      + (I_PZ - I_PY) omega^P_IPz omega^P_IPy ...
    - ``s_theta_roll``: ... - I_RX {[...] c_theta + [-r. - (...) theta.] s_theta}
      - (I_RZ - I_RY) omega^R_IRz omega^R_IRy )
    - ``c_theta_pitch``: - c_theta ( I_PZ ([...] s_theta + [r. + (...) theta.] c_theta)
      + (I_PY - I_PX) omega^P_IPy omega^P_IPx ...
    - ``c_theta_roll``: ... + s_phi (I_RY ...) ... )

    Reading: the label "ZY" is MZY. The yaw gimbal's rates are printed
    ``omega^Y_YYX omega^Y_YYY``: read as omega^Y_IYx omega^Y_IYy; the pitch gimbal's
    ``omega^P_PZ omega^P_PY`` (no I) as omega^P_IPz omega^P_IPy. The roll part of the
    c_theta group is garbled: after ``+ s_phi (I_RY {{...} s_phi + {(q. - p psi.) c_psi -
    (p. + q psi.) s_psi`` two lines repeat fragments of the z-bracket, then the text
    resumes with ``...] s_theta) c_phi - [...] s_phi) + (I_RY - I_RX) omega omega)``, the
    tail of MYP's I_Rz group. It is read as s_phi (roll_y) + c_phi (roll_z) with
    roll_y and roll_z the groups MYP prints (``_roll_y_and_z_groups``): the visible
    head is roll_y's and the visible tail roll_z's; the ``+`` before c_phi and the
    (I_Rx - I_Rz) term between them are not visible and are taken from MYP.
    """
    theta = s.q[1]
    dtheta = s.dq[1]
    dr = s.dw[2]
    i_rx, i_ry, i_rz, i_px, i_py, i_pz, i_yx, i_yy, i_yz = s.inertia
    s_t, c_t = sp.sin(theta), sp.cos(theta)
    s_f, c_f = sp.sin(s.q[0]), sp.cos(s.q[0])
    b = _brackets(s)
    roll_y, roll_z = _roll_y_and_z_groups(s, w_roll)
    return {
        "joint": joint_torques(s)[2],
        "yaw_rdot": -i_yz * dr,
        "yaw_gyro": (i_yy - i_yx) * w_yaw[0] * w_yaw[1],
        "s_theta_pitch": s_t * (i_px * (b["x_rates"] * c_t + (dr - b["pc_qs"] * dtheta) * s_t)
                                + (i_pz - i_py) * w_pitch[2] * w_pitch[1]),
        "s_theta_roll": s_t * (-i_rx * (b["x_rates"] * c_t + (-dr - b["pc_qs"] * dtheta) * s_t)
                               - (i_rz - i_ry) * w_roll[2] * w_roll[1]),
        "c_theta_pitch": -c_t * (i_pz * (b["x_rates"] * s_t + (dr + b["pc_qs"] * dtheta) * c_t)
                                 + (i_py - i_px) * w_pitch[1] * w_pitch[0]),
        "c_theta_roll": -c_t * (s_f * roll_y + c_f * roll_z),
    }


def mzy(s: GimbalSymbols, w_yaw: sp.Matrix, w_pitch: sp.Matrix, w_roll: sp.Matrix) -> sp.Expr:
    """App. A1 Eq. (13): MZY [N m], the sum of ``mzy_terms``."""
    return sp.Add(*mzy_terms(s, w_yaw, w_pitch, w_roll).values())
