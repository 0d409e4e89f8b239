"""A gimbal as the closed loop flies it: its functions, bodies, joints and default controllers.

:func:`gimbal_model` turns what ``--gimbal`` names (a preset, or a gimbal file,
derived on first use) into a :class:`GimbalModel`. The model gives

- the generated functions of that gimbal (``dynamics``, ``los_rates``,
  ``mass_matrix``, ``generalized_forces``, ...; see ``model.load(NAME, gimbal=)``);
- its body parameters, flat, in state order (the joints from the camera inward);
- the joints' names, which label every table, plot, CSV column and JSON key;
- its kinematics in NumPy: each body's attitude in B, the camera's line of
  sight, and the joint angles that put the camera on its target at t = 0;
- the default controller parameters for its joints (:meth:`GimbalModel.law_defaults`).

Default controllers of a gimbal other than the paper's
-------------------------------------------------------
Each joint takes the row of the paper's Table 3 of the paper's joint that turns
about the same axis letter (x: roll, y: pitch, z: yaw; a negative axis counts as
its letter), scaled by the ratio r_k of the joint's effective inertia to that
paper joint's. The effective inertia is the diagonal entry M_kk of the mass
matrix at q = 0: the inertia about the joint's axis of everything it turns.
The scaling keeps each joint's closed-loop error dynamics those of the paper's
joint, for an inertia r_k times the paper's (every torque r_k times as large):

- PID: kp, ki, kd times r_k.
- Sliding mode (afsmc, smc): a, eta, sigma0, sigma_max and the fuzzy outputs [N m]
  times r_k; c, the breakpoints (on s), sigma_leak, f_leak, e_mod and f_bound unchanged; gamma_kl times
  r_k / r_l^2 and f0_kl times r_k / r_l (f maps joint l's fuzzy output, scaled by
  r_l, to joint k's torque, scaled by r_k).
- Cross-joint entries (gamma_kl, f0_kl for k != l) come from the paper's cross
  entry of the two rows; two joints on one axis letter get 0 there.

The ``paper`` preset's ratios are exactly 1, so it keeps Table 3. ``isp config
--gimbal G`` prints the values.
"""
from __future__ import annotations

import copy
import hashlib
import math
import os
from dataclasses import replace
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from .. import model
from ..errors import UserError
from ..params import AfsmcParams, Gimbal, PidGains, SmcParams
from .gimbal_file import AXES as AXIS_VECTORS
from .gimbal_file import GimbalDescription, is_preset, load_gimbal

if TYPE_CHECKING:
    from ..motion import Motion

#: The preset flown by default: the paper's gimbal (Table 2).
PAPER = "paper"
#: The paper's joint (row of Table 3) for each axis letter of a joint.
PAPER_ROW_OF_AXIS = {"x": 0, "y": 1, "z": 2}
#: The paper's chain, from the base outward: (name, axis) of each joint.
PAPER_CHAIN = (("yaw", "z"), ("pitch", "y"), ("roll", "x"))
#: Newton's iterations for the initial reference, and where it stops [rad]: the
#: residual is then at rounding (a few 1e-16), far below any figure the runs report.
REFERENCE_MAX_ITERATIONS = 50
REFERENCE_TOLERANCE = 1e-14


def _rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations by ``angle`` (m,) [rad] about the unit ``axis`` (3,): shape (m, 3, 3)."""
    c, s = np.cos(angle)[:, None, None], np.sin(angle)[:, None, None]
    x, y, z = axis
    cross = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return c * np.eye(3) + s * cross + (1 - c) * np.outer(axis, axis)


class GimbalModel:
    """One gimbal (a preset or a file) with what the closed loop needs of it.

    Parameters
    ----------
    spec : str or path
        A preset's name (``isp gimbals``) or a gimbal file.

    Raises
    ------
    UserError
        A name that is neither a preset nor a file, or a file that is not valid.
    """

    def __init__(self, spec: str | os.PathLike[str]):
        self.spec = spec if is_preset(spec) else os.fspath(spec)
        self.description: GimbalDescription = load_gimbal(spec)
        self.is_preset = is_preset(spec)
        desc = self.description
        #: Identifies the functions (a preset's name, else the file's name and hash).
        self.key = desc.name if self.is_preset else f"{desc.name}-{desc.content_hash[:16]}"
        self._functions: dict[str, ca.Function] = {}
        #: Body parameters (``body_inertia``, ``mass``, ``com``: bool masks in the layout
        #: of :meth:`body_parameters`) that the loop keeps as parameters even where the
        #: file sets them to zero (see :meth:`with_free_bodies`).
        self.free_bodies: dict[str, np.ndarray] = {}

    def with_free_bodies(self, free: dict[str, Any]) -> GimbalModel:
        """This gimbal, its closed loop keeping the components ``free`` marks in p.

        A zero in the file is a structural zero of the loop (``closed_loop``): a run
        cannot set it. A sweep that varies a component the file sets to zero frees
        it here, so that one compiled loop flies every draw.

        Parameters
        ----------
        free : dict
            ``body_inertia`` (6 n), ``mass`` (n), ``com`` (3 n): bools in the layout
            of :meth:`body_parameters` (state order); a name left out frees nothing.

        Returns
        -------
        GimbalModel
            A copy with the same functions and ``key`` (so the same configs) and
            its own :attr:`loop_key`; this model itself when nothing is freed.
        """
        sizes = {name: value.size for name, value in self.description.parameters().items()}
        masks = {}
        for name, mask in free.items():
            mask = np.asarray(mask, dtype=bool).reshape(-1)
            if name not in ("body_inertia", "mass", "com") or mask.size != sizes[name]:
                raise ValueError(f"free bodies: {name} ({mask.size} values) is not body_inertia, "
                                 f"mass or com of {self.name}'s {self.n} joints")
            if mask.any():
                masks[name] = mask
        if not masks:
            return self
        other = copy.copy(self)
        other.free_bodies = masks
        return other

    @property
    def loop_key(self) -> str:
        """Identifies the closed loop of these functions: :attr:`key`, and the freed
        components (:meth:`with_free_bodies`) when there are any."""
        if not self.free_bodies:
            return self.key
        marks = "".join("".join("1" if v else "0" for v in self.free_bodies.get(name, ()))
                        + "/" for name in ("body_inertia", "mass", "com"))
        return f"{self.key}-free-{hashlib.sha256(marks.encode()).hexdigest()[:8]}"

    # -- what it is ---------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.description.name

    @property
    def joints(self) -> tuple[str, ...]:
        """Joint names in state order (from the camera inward)."""
        return self.description.state_names

    @property
    def n(self) -> int:
        return self.description.n_joints

    @property
    def is_paper(self) -> bool:
        """The ``paper`` preset: the config's [gimbal] section sets its bodies."""
        return self.is_preset and self.spec == PAPER

    @property
    def paper_chain(self) -> bool:
        """The paper's chain yaw(z) -> pitch(y) -> roll(x), whatever its bodies."""
        return tuple((j.name, j.axis) for j in self.description.joints) == PAPER_CHAIN

    @property
    def simplified_applies(self) -> bool:
        """The paper's Eq. 12 (the simplified plant) describes this gimbal's form: the
        paper's chain, every body balanced (m c = 0) and principal (no products)."""
        bodies = self.description.parameters()
        products = bodies["body_inertia"].reshape(self.n, 6)[:, 3:]
        return self.paper_chain and not np.any(products) and not self.imbalanced()

    @property
    def gravity(self) -> float:
        """[m/s^2], from the file."""
        return self.description.gravity

    def describe(self) -> dict[str, Any]:
        """JSON-able identity: name, source, chain, joints (state order), stabilize."""
        desc = self.description
        return {"name": desc.name, "source": str(self.spec), "chain": desc.chain_text(),
                "joints": list(self.joints), "stabilize": desc.stabilize,
                "los_axis": desc.los_axis}

    def function(self, name: str) -> ca.Function:
        """The gimbal's generated function ``name`` (see ``model.load``)."""
        if name not in self._functions:
            self._functions[name] = model.load(name, gimbal=self.spec)
        return self._functions[name]

    # -- bodies -------------------------------------------------------------------
    def body_parameters(self, paper_bodies: Gimbal | None = None) -> dict[str, np.ndarray]:
        """Body parameters as the functions take them, in state order.

        Parameters
        ----------
        paper_bodies : Gimbal, optional
            For the ``paper`` preset only: the config's [gimbal] inertias (9) and
            friction (3 + 3), which replace the file's. Ignored by other gimbals,
            whose bodies are in their files.

        Returns
        -------
        dict
            ``body_inertia`` (6 n) [kg m^2], ``mass`` (n) [kg], ``com`` (3 n) [m],
            ``viscous`` (n) [N m s], ``coulomb`` (n) [N m].
        """
        if self.is_paper and paper_bodies is not None:
            moments = np.asarray(paper_bodies.inertia, float).reshape(3, 3)  # [R, P, Y] rows
            return {"body_inertia": np.hstack([moments, np.zeros((3, 3))]).ravel(),
                    "mass": np.zeros(3), "com": np.zeros(9),
                    "viscous": np.array(paper_bodies.viscous, float),
                    "coulomb": np.array(paper_bodies.coulomb, float)}
        return self.description.parameters()

    def mass_matrix(self, q: np.ndarray, bodies: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """M(q) [kg m^2], shape (n, n), at joint angles q (n,) [rad]."""
        bodies = bodies or self.body_parameters()
        f = self.function("mass_matrix")
        return np.array(f(q=np.asarray(q, float), body_inertia=bodies["body_inertia"],
                          mass=bodies["mass"], com=bodies["com"])["M"])

    def effective_inertia(self, bodies: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """Diagonal of M at q = 0 [kg m^2], shape (n,): each joint's inertia about its axis."""
        return np.diag(self.mass_matrix(np.zeros(self.n), bodies)).copy()

    def load_torque(self, q: np.ndarray, specific_force: np.ndarray | None,
                    bodies: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """The joint torques that hold the gimbal still against the specific force [N m].

        Minus the generalized force of the field -f on the off-centre masses,
        sum_k m_k c_k x (-f) projected on the joints' axes, at joint angles q with
        every rate zero and no friction: what the motors give in a static balance.

        Parameters
        ----------
        q : ndarray, shape (m, n)
            Joint angles [rad].
        specific_force : ndarray, shape (m, 3), or None
            f at O in B [m/s^2]; None: a run that did not need it (balanced), zeros.
        bodies : dict, optional
            Body parameters; the file's when not given.

        Returns
        -------
        ndarray, shape (m, n)
        """
        q = np.atleast_2d(np.asarray(q, float))
        if specific_force is None:
            return np.zeros_like(q)
        bodies = bodies or self.body_parameters()
        m = q.shape[0]
        zeros = np.zeros((self.n, m))
        h = self.function("generalized_forces").map(m)(
            q=q.T, dq=zeros, w=np.zeros((3, m)), dw=np.zeros((3, m)),
            specific_force=np.asarray(specific_force, float).T, tau=zeros,
            body_inertia=bodies["body_inertia"], mass=bodies["mass"], com=bodies["com"],
            viscous=np.zeros(self.n), coulomb=np.zeros(self.n))["h"]
        return -np.array(h).T

    def imbalanced(self) -> bool:
        """True when a body's centre of mass is off O (gravity and heave then load joints)."""
        bodies = self.body_parameters()
        return bool(np.any(np.repeat(bodies["mass"], 3) * bodies["com"] != 0))

    # -- default controllers ------------------------------------------------------
    def paper_rows(self) -> tuple[int, ...]:
        """For each joint (state order), the paper joint whose Table 3 row it takes."""
        return tuple(PAPER_ROW_OF_AXIS[j.axis.lstrip("-")] for j in self.description.state_joints)

    def inertia_ratios(self) -> np.ndarray:
        """r_k = this joint's effective inertia / its paper joint's, shape (n,)."""
        paper = paper_model().effective_inertia()
        return self.effective_inertia() / paper[list(self.paper_rows())]

    def law_defaults(self) -> dict[str, Any]:
        """The default parameters of each controller for these joints (module docstring).

        Returns
        -------
        dict
            ``{"pid": PidGains, "afsmc": AfsmcParams, "smc": SmcParams}``, every
            vector of n entries and every matrix n x n (n x 7, n x 5 for the
            breakpoints and outputs), joints in state order.
        """
        if self.is_paper:
            return {"pid": PidGains(), "afsmc": AfsmcParams(), "smc": SmcParams()}
        rows, r = list(self.paper_rows()), self.inertia_ratios()
        pid = PidGains()
        out: dict[str, Any] = {"pid": PidGains(kp=r * pid.kp[rows], ki=r * pid.ki[rows],
                                                kd=r * pid.kd[rows])}
        for name, cls in (("afsmc", AfsmcParams), ("smc", SmcParams)):
            p = cls()
            out[name] = replace(
                p, c=p.c[rows].copy(), a=r * p.a[rows], eta=r * p.eta[rows],
                gamma=self._cross(p.gamma, r[:, None] / r[None, :] ** 2),
                breakpoints=p.breakpoints[rows].copy(), outputs=r[:, None] * p.outputs[rows],
                sigma_leak=p.sigma_leak[rows].copy(), sigma0=r * p.sigma0[rows],
                f_leak=p.f_leak[rows].copy(), e_mod=p.e_mod[rows].copy(),
                f_bound=p.f_bound[rows].copy(), sigma_max=r * p.sigma_max[rows],
                f0=self._cross(p.f0, r[:, None] / r[None, :]))
        return out

    def _cross(self, paper: np.ndarray, scale: np.ndarray) -> np.ndarray:
        """The paper's 3 x 3 joint-by-joint matrix on these joints, times ``scale``."""
        rows = self.paper_rows()
        out = np.zeros((self.n, self.n))
        for k, jk in enumerate(rows):
            for m, jm in enumerate(rows):
                if k == m or jk != jm:  # two joints on one axis letter: no cross gain
                    out[k, m] = paper[jk, jm] * scale[k, m]
        return out

    # -- kinematics in NumPy ------------------------------------------------------
    def axes(self) -> np.ndarray:
        """Each joint's signed unit axis, state order, shape (n, 3)."""
        return np.array([AXIS_VECTORS[j.axis] for j in self.description.state_joints], float)

    def base_R_bodies(self, q: np.ndarray) -> list[np.ndarray]:
        """base_R_body of each body, state order, each shape (m, 3, 3), for q (m, n) [rad]."""
        q = np.atleast_2d(np.asarray(q, float))
        axes = self.axes()
        rotation = np.broadcast_to(np.eye(3), (q.shape[0], 3, 3))
        out: list[np.ndarray] = [np.empty(0)] * self.n
        for k in reversed(range(self.n)):      # from the base outward
            rotation = rotation @ _rotation(axes[k], q[:, k])
            out[k] = rotation
        return out

    def line_of_sight(self, q: np.ndarray) -> np.ndarray:
        """The camera's line of sight in B, unit vectors of shape (m, 3), for q (m, n) [rad].

        base_R_camera e is R_outer (... (R_camera_joint e)): the vector turned joint by joint
        from the camera's joint outward (Rodrigues on vectors: a sweep's metrics take this
        for every logged sample, and three-vectors cost a fifth of 3x3 products)."""
        q = np.atleast_2d(np.asarray(q, float))
        axes = self.axes()
        v = np.tile(np.array(AXIS_VECTORS[self.description.los_axis], float), (q.shape[0], 1))
        for k in range(self.n):                # the camera's own joint first
            axis, c, s = axes[k], np.cos(q[:, k])[:, None], np.sin(q[:, k])[:, None]
            v = c * v + s * np.cross(axis, v) + (1 - c) * (v @ axis)[:, None] * axis
        return v

    def joint_axes_in_base(self, q: np.ndarray) -> np.ndarray:
        """Each joint's axis in B at q (n,) [rad], shape (n, 3), state order."""
        rotations = self.base_R_bodies(np.asarray(q, float)[None, :])
        axes = self.axes()
        # Joint k's axis is fixed in its parent; the outermost joint's parent is B.
        return np.array([(rotations[k + 1][0] if k + 1 < self.n else np.eye(3)) @ axes[k]
                         for k in range(self.n)])

    def initial_reference(self, motion: Motion | None) -> np.ndarray:
        """Joint angles that put the camera on its target at t = 0 [rad], shape (n,).

        The target is the one of ``reference.initial_reference`` for the paper: the
        camera's attitude at q = 0 on a level base with the base's heading (level,
        on the horizon straight ahead for a camera looking along x). A gimbal
        that holds the attitude solves base_R_camera(q) = Rx(-phi_b) Ry(-theta_b)
        for the base's roll phi_b and pitch theta_b; one that holds the direction
        solves for its line of sight only. Zero for a motion without attitude (a
        log of rates: the base taken as level at t = 0).
        """
        attitude = getattr(motion, "attitude", None)
        base = attitude(np.zeros(1)) if callable(attitude) else None
        if base is None:
            return np.zeros(self.n)
        phi_b, theta_b, _ = np.asarray(base, float).reshape(-1, 3)[0]
        target = (_rotation(np.array([1.0, 0, 0]), np.array([-phi_b]))
                  @ _rotation(np.array([0, 1.0, 0]), np.array([-theta_b])))[0]
        return self._solve_pointing(target)

    def _solve_pointing(self, target: np.ndarray) -> np.ndarray:
        """Newton (Gauss-Newton for a direction) from q = 0 towards base_R_camera = target."""
        los = np.array(AXIS_VECTORS[self.description.los_axis], float)
        attitude = self.description.stabilize == "attitude"
        q = np.zeros(self.n)
        for _ in range(REFERENCE_MAX_ITERATIONS):
            camera = self.base_R_bodies(q[None, :])[0][0]
            axes = self.joint_axes_in_base(q)
            if attitude:
                # Rotation error from the camera to the target, in B (small-angle vee).
                error = target @ camera.T
                residual = 0.5 * np.array([error[2, 1] - error[1, 2], error[0, 2] - error[2, 0],
                                           error[1, 0] - error[0, 1]])
                jacobian = axes.T
            else:
                sight = camera @ los
                residual = target @ los - sight
                jacobian = np.cross(axes, sight).T
            dq = np.linalg.lstsq(jacobian, residual, rcond=None)[0]
            q = q + dq
            if np.max(np.abs(dq)) < REFERENCE_TOLERANCE:
                break
        camera = self.base_R_bodies(q[None, :])[0][0]
        miss = (np.linalg.norm(camera - target) if attitude
                else np.linalg.norm(camera @ los - target @ los))
        if not math.isfinite(miss) or miss > 1e-9:
            raise UserError(f"gimbal {self.name}: no joint angles put the camera on its target "
                            f"at t = 0 (the base's attitude is beyond the gimbal's reach, or at "
                            f"its gimbal lock)")
        return np.where(np.abs(q) > np.pi, (q + np.pi) % (2 * np.pi) - np.pi, q)


@lru_cache(maxsize=16)
def _preset_model(name: str) -> GimbalModel:
    return GimbalModel(name)


def paper_model() -> GimbalModel:
    """The ``paper`` preset."""
    return _preset_model(PAPER)


def gimbal_model(spec: str | os.PathLike[str] | GimbalModel | None) -> GimbalModel:
    """The model of what ``--gimbal`` names: a preset (cached), a file, or the paper's (None)."""
    if isinstance(spec, GimbalModel):
        return spec
    if spec is None:
        return paper_model()
    if is_preset(spec):
        return _preset_model(str(spec))
    return GimbalModel(spec)


def joint_names(gimbal: str | os.PathLike[str] | GimbalModel | None) -> tuple[str, ...]:
    """The joints' names in state order (the paper preset's for None)."""
    return gimbal_model(gimbal).joints
