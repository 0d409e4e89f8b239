"""A PD law on each joint's own inertia with a disturbance observer (DOB): the observer
estimates, per joint, everything the nominal model J_i ddq_i = tau_i does not hold
(friction, the other joints' coupling, the base's motion, imbalance) and the law cancels
it. Only the mass matrix's diagonal is used, at the current angles.

With the observer's bandwidth L [rad/s], the estimate follows the disturbance d through
L / (s + L): d_hat = z + L J dq, dz/dt = -L (tau + d_hat), so that
d(d_hat)/dt = L (J ddq - tau - d_hat) = L (d - d_hat).

    isp compare --motion boat --duration 60 --controllers pid,examples/laws/disturbance_observer.py:disturbance_observer
"""
import casadi as ca

from isp_codegen import law


@law(params={"kp": 300.0, "kd": 40.0, "bandwidth": 200.0}, states={"z": 0.0})
def disturbance_observer(x):
    """PD on each joint's inertia with a disturbance observer"""
    inertia = ca.diag(x.gimbal.mass_matrix(q=x.q)["M"])   # J_i, the nominal model
    pd = inertia * (x.ddq_ref + x.p.kd * (x.dq_ref - x.dq) + x.p.kp * (x.q_ref - x.q))
    estimate = x.states.z + x.p.bandwidth * inertia * x.dq      # d_hat
    tau = pd - estimate
    return tau, {"z": -x.p.bandwidth * (tau + estimate)}
