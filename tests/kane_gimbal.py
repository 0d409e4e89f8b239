"""An independent model of any gimbal file: Kane's method in sympy.physics.mechanics.

It shares nothing with derive/gimbal/ but the file's data: sympy.physics.mechanics
builds the frames (``orient_axis``), the velocities and accelerations of the
centres of mass and the partial velocities itself, and applies the specific-force
field as a force -m f at each centre of mass in the frame that translates with O
(where O is fixed). The base B turns with the prescribed rates [p, q, r] in B.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp
from sympy.physics import mechanics as me

from isp_codegen.gimbal.gimbal_file import AXES, GimbalDescription


@dataclass
class KaneModel:
    """M(q) ddq = forcing(q, dq, w, dw, f, tau), evaluated numerically; state order."""

    n: int
    _mass: object
    _forcing: object
    _kinetic: object
    _potential: object

    def mass_matrix(self, q) -> np.ndarray:
        return np.array(self._mass(*q), dtype=float)

    def forcing(self, q, dq, w, dw, specific_force, tau) -> np.ndarray:
        args = [*q, *dq, *w, *dw, *specific_force, *tau]
        return np.array(self._forcing(*args), dtype=float).ravel()

    def ddq(self, q, dq, w, dw, specific_force, tau) -> np.ndarray:
        return np.linalg.solve(self.mass_matrix(q), self.forcing(q, dq, w, dw, specific_force, tau))

    def kinetic_energy(self, q, dq, w) -> float:
        """Of the bodies in the frame that translates with O (sympy.physics.mechanics)."""
        return float(self._kinetic(*q, *dq, *w))

    def potential_energy(self, q, specific_force) -> float:
        """sum of m r . f, r each centre of mass from O (positions by sympy's frames)."""
        return float(self._potential(*q, *specific_force))


def kane_model(gimbal: GimbalDescription) -> KaneModel:
    """Kane's equations of ``gimbal`` with its numbers; inputs and outputs in state order."""
    t = me.dynamicsymbols._t
    n = gimbal.n_joints
    angles = me.dynamicsymbols(f"kq0:{n}")     # file order, base outward
    speeds = me.dynamicsymbols(f"ku0:{n}")
    rates = me.dynamicsymbols("kp kq kr")
    f = sp.symbols("kf_x kf_y kf_z", real=True)
    tau = sp.symbols(f"ktau0:{n}", real=True)

    inertial = me.ReferenceFrame("N")
    base = me.ReferenceFrame("B")
    base.set_ang_vel(inertial, rates[0] * base.x + rates[1] * base.y + rates[2] * base.z)
    origin = me.Point("O")
    origin.set_vel(inertial, 0)
    field = -(f[0] * base.x + f[1] * base.y + f[2] * base.z)  # per unit mass

    parent, bodies, loads = base, [], []
    for k, joint in enumerate(gimbal.joints):
        frame = me.ReferenceFrame(f"F{k}")
        ex, ey, ez = AXES[joint.axis]
        axis = ex * parent.x + ey * parent.y + ez * parent.z
        frame.orient_axis(parent, axis, angles[k])
        frame.set_ang_vel(parent, speeds[k] * axis)
        c = joint.com
        centre = origin.locatenew(f"C{k}", c[0] * frame.x + c[1] * frame.y + c[2] * frame.z)
        centre.v2pt_theory(origin, inertial, frame)
        xx, yy, zz, xy, xz, yz = joint.inertia
        dyadic = me.inertia(frame, xx, yy, zz, ixy=xy, iyz=yz, izx=xz)
        bodies.append(me.RigidBody(f"body{k}", centre, frame, joint.mass, (dyadic, centre)))
        loads.append((centre, joint.mass * field))
        torque = (tau[n - 1 - k] - joint.viscous * speeds[k]
                  - joint.coulomb * sp.sign(speeds[k])) * axis
        loads += [(frame, torque), (parent, -torque)]
        parent = frame

    kinetic = me.kinetic_energy(inertial, *bodies)
    specific_force = f[0] * base.x + f[1] * base.y + f[2] * base.z
    potential = sum((b.mass * b.masscenter.pos_from(origin).dot(specific_force) for b in bodies),
                    sp.Integer(0))

    kane = me.KanesMethod(inertial, q_ind=angles, u_ind=speeds,
                          kd_eqs=[a.diff(t) - u for a, u in zip(angles, speeds)])
    kane.kanes_equations(bodies, loads)

    # Plain symbols for the time functions; derivatives first.
    qs = sp.symbols(f"sq0:{n}", real=True)
    us = sp.symbols(f"su0:{n}", real=True)
    ws = sp.symbols("sw0:3", real=True)
    dws = sp.symbols("sdw0:3", real=True)
    subs = {r.diff(t): d for r, d in zip(rates, dws)}
    subs.update({r: s for r, s in zip(rates, ws)})
    subs.update({a: s for a, s in zip(angles, qs)})
    subs.update({u: s for u, s in zip(speeds, us)})
    # Reverse to state order: row/column i of the state is file joint n - 1 - i.
    order = list(reversed(range(n)))
    mass = me.msubs(kane.mass_matrix, subs).extract(order, order)
    forcing = me.msubs(kane.forcing, subs).extract(order, [0])
    q_state, u_state = [qs[i] for i in order], [us[i] for i in order]
    return KaneModel(
        n=n,
        _mass=sp.lambdify(q_state, mass, "numpy"),
        _forcing=sp.lambdify([*q_state, *u_state, *ws, *dws, *f, *tau], forcing, "numpy"),
        _kinetic=sp.lambdify([*q_state, *u_state, *ws], me.msubs(kinetic, subs), "numpy"),
        _potential=sp.lambdify([*q_state, *f], me.msubs(potential, subs), "numpy"),
    )
