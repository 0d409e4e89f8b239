"""Computed torque on the derived model: the gimbal's own mass matrix and forces cancel its
dynamics, and each joint's error then obeys e'' + kd e' + kp e = 0 (poles -10 and -30 rad/s
for kp = 300 1/s^2, kd = 40 1/s).

    isp compare --motion boat --duration 60 --controllers pid,examples/laws/computed_torque.py:computed_torque
    isp analyze --controller examples/laws/computed_torque.py:computed_torque
    isp embed --controller examples/laws/computed_torque.py:computed_torque --gimbal pan-tilt --out build/ct

With the model exact and the plant started on the reference, the error stays at rounding;
what is left on a real gimbal is what the model does not know (friction's true values, a
payload's inertia, delays), which isp sweep and the hardware loop measure.
"""
from isp_codegen import law


@law(params={"kp": 300.0, "kd": 40.0})
def computed_torque(x):
    """computed torque on the derived model"""
    M = x.gimbal.mass_matrix(q=x.q)["M"]
    # The forces at zero torque: Coriolis, the base's motion, imbalance, friction.
    h0 = x.gimbal.generalized_forces(q=x.q, dq=x.dq, w=x.w, dw=x.dw,
                                     specific_force=x.specific_force, tau=0 * x.q)["h"]
    ddq = x.ddq_ref + x.p.kd * (x.dq_ref - x.dq) + x.p.kp * (x.q_ref - x.q)
    return M @ ddq - h0
