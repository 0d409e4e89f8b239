"""The output-error refinement of the fit: the gimbal's own dynamics flown on the logged torque.

The equation-error fit (:mod:`.fit`) differentiates noisy encoder angles through a
low-pass filter, and its Coulomb term, a switch, cannot pass through that filter
unchanged; its estimates are close, its intervals are not to be trusted. This
stage fits what the encoder measured: the gimbal's generated ``dynamics``
(ddq of q, dq, the base's motion and the applied torque), integrated by RK4
over each sample with the logged command applied after the delay and held for a
sample, must reproduce the logged angles.

Multiple shooting: the log is cut into segments of :data:`SEGMENT_S`; each starts
from its own state (q, dq), fitted with the parameters, so that the open-loop
model (the rig's holding loop is in the logged torque, not in the model) never
drifts far. The delay d = (L + phi) T (T the sample period, L whole samples)
splits each sample: over its first phi T the torque commanded L + 1 samples before
acts, then the one commanded L samples before. Sensitivities of every state to
(its segment's start, the parameters, phi) are carried along by CasADi's exact
Jacobian of one step; Gauss-Newton with Levenberg-Marquardt damping then solves
for everything, the segments' starts eliminated by their Schur complement.

The 95% intervals come from the sandwich covariance clustered by segment: the
segments are independent given the parameters whatever the colour of the
residual within each, so the intervals stay honest when the model is not exact.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

#: Length of a shooting segment [s].
SEGMENT_S = 0.25
#: RK4 steps per part of a sample (before and after the torque's switch).
SUBSTEPS = 2
#: Gauss-Newton iterations at most; stop when the cost falls by less than this share.
MAX_ITERATIONS = 15
COST_TOLERANCE = 1e-7
#: Initial Levenberg-Marquardt damping (share of the normal matrix's diagonal).
DAMPING = 1e-3


@dataclass
class OutputErrorResult:
    theta: np.ndarray            # (p,) fitted parameters
    delay: float                 # [s], the transport delay (without the hold's T/2)
    covariance: np.ndarray       # (p + 1, p + 1) of (theta, delay) [their units, s]
    residual: np.ndarray         # (segments, Ns, n) simulated minus logged angle [rad]
    simulated: np.ndarray        # (segments, Ns, n) [rad]
    starts: np.ndarray           # (segments,) first sample of each segment
    sigma: np.ndarray            # (n,) residual RMS per joint [rad]
    iterations: int
    converged: bool


def step_function(gimbal, parameters, bodies, period: float, with_delay: bool = True):
    """CasADi: one sample of the model with its sensitivities.

    (x (2n), S (2n x k), ta, tb (n), phi, w, dw, f (3), theta (p)) -> (x+, S+), with
    k = 2n + p + 1 the sensitivity's columns (start, theta, phi)."""
    n = gimbal.n
    p = len(parameters)
    theta = ca.SX.sym("theta", p)
    values = {key: ca.SX(ca.DM(np.asarray(bodies[key], float))) for key in
              ("body_inertia", "mass", "com", "viscous", "coulomb")}
    for i, par in enumerate(parameters):
        values[par.kind][par.index] = theta[i]
    x = ca.SX.sym("x", 2 * n)
    ta, tb = ca.SX.sym("ta", n), ca.SX.sym("tb", n)
    phi = ca.SX.sym("phi")
    w, dw, f = ca.SX.sym("w", 3), ca.SX.sym("dw", 3), ca.SX.sym("f", 3)
    dynamics = gimbal.function("dynamics")

    def rate(state, tau):
        ddq = dynamics(q=state[:n], dq=state[n:], w=w, dw=dw, specific_force=f, tau=tau,
                       **values)["ddq"]
        return ca.vertcat(state[n:], ddq)

    def rk4(state, tau, length):
        h = length / SUBSTEPS
        for _ in range(SUBSTEPS):
            k1 = rate(state, tau)
            k2 = rate(state + h / 2 * k1, tau)
            k3 = rate(state + h / 2 * k2, tau)
            k4 = rate(state + h * k3, tau)
            state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return state

    phi_used = phi if with_delay else ca.SX(0)
    after = rk4(rk4(x, ta, phi_used * period), tb, (1 - phi_used) * period)
    k = 2 * n + p + 1
    S = ca.SX.sym("S", 2 * n, k)
    jx = ca.jacobian(after, x)
    jp = ca.jacobian(after, ca.vertcat(theta, phi))
    S_next = jx @ S + ca.horzcat(ca.SX.zeros(2 * n, 2 * n), jp)
    name = "isp_identify_step" if with_delay else "isp_identify_step_nodelay"
    sensitive = ca.Function(name + "_sens", [x, S, ta, tb, phi, w, dw, f, theta],
                            [after, S_next], ["x", "S", "ta", "tb", "phi", "w", "dw", "f", "theta"],
                            ["x_next", "S_next"])
    plain = ca.Function(name, [x, ta, tb, phi, w, dw, f, theta], [after],
                        ["x", "ta", "tb", "phi", "w", "dw", "f", "theta"], ["x_next"])
    return sensitive, plain


def compiled(function: ca.Function) -> ca.Function:
    """``function`` compiled to C (``c_library``, cached by its source), else as it is
    (CasADi's virtual machine, some ten times slower) when there is no C compiler."""
    from ..c_library import CompileError, build_library

    generator = ca.CodeGenerator(f"{function.name()}.c", {"with_header": False})
    generator.add(function)
    try:
        library = build_library(generator.dump(), function.name(),
                                message="compiling the identification's model")
    except CompileError:
        return function
    return ca.external(function.name(), str(library.path))


class Shooting:
    """The segments of one log and their simulation (see the module's docstring)."""

    def __init__(self, log, gimbal, parameters, bodies, segment_samples: int, keep: np.ndarray,
                 base: tuple[np.ndarray, np.ndarray, np.ndarray], fit_delay: bool,
                 max_lag: int):
        self.n = gimbal.n
        self.p = len(parameters)
        self.period = log.period
        self.tau = log.tau
        self.q = log.q
        self.Ns = segment_samples
        m = log.samples
        first = max_lag + 2
        starts = np.arange(first, m - segment_samples, segment_samples)
        # a segment is kept when every one of its samples is (no saturated torque)
        starts = np.array([s for s in starts if keep[s:s + segment_samples].all()], dtype=int)
        self.starts = starts
        self.w, self.dw, self.f = base
        self.fit_delay = fit_delay
        functions = step_function(gimbal, parameters, bodies, log.period, with_delay=fit_delay)
        self.step, self.plain = (compiled(f).map(max(len(starts), 1)) for f in functions)

    @property
    def segments(self) -> int:
        return int(self.starts.size)

    def initial_states(self, dq: np.ndarray) -> np.ndarray:
        """Each segment's start (2n, segments) from the logged angle and a rate estimate."""
        return np.vstack([self.q[self.starts].T, dq[self.starts].T])

    def simulate(self, x0: np.ndarray, theta: np.ndarray, delay: float,
                 sensitivities: bool = True):
        """Angles (segments, Ns, n) and, with ``sensitivities``, their Jacobian
        (segments, Ns, n, 2n + p + 1) with respect to (start, theta, phi)."""
        n, p, S_count = self.n, self.p, self.segments
        lag = int(np.floor(delay / self.period + 1e-12))
        phi = delay / self.period - lag
        k = 2 * n + p + 1
        x = x0.copy()
        S = np.tile(np.hstack([np.eye(2 * n), np.zeros((2 * n, p + 1))]), (1, S_count))
        angles = np.empty((S_count, self.Ns, n))
        jac = np.empty((S_count, self.Ns, n, k)) if sensitivities else None
        theta_dm = ca.DM(theta)
        for i in range(self.Ns):
            angles[:, i, :] = x[:n].T
            if sensitivities:
                jac[:, i] = S[:n].reshape(n, S_count, k).transpose(1, 0, 2)
            if i == self.Ns - 1:
                break
            idx = self.starts + i
            inputs = (self.tau[idx - lag - 1].T, self.tau[idx - lag].T, phi, self.w[idx].T,
                      self.dw[idx].T, self.f[idx].T, theta_dm)
            if sensitivities:
                x, S = (np.asarray(v) for v in self.step(x, S, *inputs))
            else:
                x = np.asarray(self.plain(x, *inputs))
        return angles, jac

    def logged(self) -> np.ndarray:
        index = self.starts[:, None] + np.arange(self.Ns)[None, :]
        return self.q[index]


def fit_output_error(shooting: Shooting, theta0: np.ndarray, delay0: float, dq: np.ndarray,
                     sigma0: np.ndarray, fix_parameters: bool = False,
                     max_delay: float = np.inf) -> OutputErrorResult:
    """Gauss-Newton (Levenberg-Marquardt) on the segments' starts, theta and the delay.

    ``sigma0`` (n,) [rad] weights each joint's residual (its encoder's noise); with
    ``fix_parameters`` only the starts are fitted (a validation log)."""
    n, p = shooting.n, shooting.p
    Sg, Ns = shooting.segments, shooting.Ns
    measured = shooting.logged()
    x = shooting.initial_states(dq)
    theta, delay = theta0.astype(float).copy(), float(delay0)
    scale = np.concatenate([np.where(np.abs(theta) > 0, np.abs(theta), 1.0), [shooting.period]])
    free_global = np.zeros(p + 1, dtype=bool) if fix_parameters else \
        np.array([True] * p + [shooting.fit_delay])
    weight = 1.0 / sigma0

    def evaluate(x, theta, delay, sens=True):
        angles, jac = shooting.simulate(x, theta, delay, sens)
        r = (angles - measured) * weight
        return angles, r, jac

    angles, r, jac = evaluate(x, theta, delay)
    cost = float(np.sum(r ** 2))
    lam = DAMPING
    converged = False
    iterations = 0
    for iterations in range(1, MAX_ITERATIONS + 1):
        # per segment: A (Ns n x 2n) on the start, B (Ns n x p+1) on the globals (scaled)
        J = jac * weight[None, None, :, None]
        A = J[..., :2 * n].reshape(Sg, Ns * n, 2 * n)
        B = J[..., 2 * n:].reshape(Sg, Ns * n, p + 1).copy()
        # columns in the scaled globals z (theta = scale z, delay = T phi = scale z)
        B[:, :, :p] *= scale[:p]
        B[:, :, p] *= scale[p] / shooting.period
        B = B[:, :, free_global]
        rr = r.reshape(Sg, Ns * n)
        Haa = np.einsum("sij,sik->sjk", A, A)
        Hab = np.einsum("sij,sik->sjk", A, B)
        Hbb = np.einsum("sij,sik->jk", B, B)
        ga = np.einsum("sij,si->sj", A, rr)
        gb = np.einsum("sij,si->j", B, rr)
        accepted = False
        for _ in range(12):
            Haa_d = Haa + lam * np.einsum("sjj->sj", Haa)[:, :, None] * np.eye(2 * n)[None]
            Haa_d += 1e-30 * np.eye(2 * n)[None]
            inv = np.linalg.inv(Haa_d)
            schur = Hbb - np.einsum("sja,sjk,skb->ab", Hab, inv, Hab)
            schur_d = schur + lam * np.diag(np.diag(Hbb))
            rhs = gb - np.einsum("sja,sjk,sk->a", Hab, inv, ga)
            db = -np.linalg.solve(schur_d, rhs) if B.shape[2] else np.zeros(0)
            dx = -np.einsum("sjk,sk->sj", inv, ga + np.einsum("sja,a->sj", Hab, db))
            step_globals = np.zeros(p + 1)
            step_globals[free_global] = db * scale[free_global]
            theta_new = theta + step_globals[:p]
            delay_new = float(np.clip(delay + step_globals[p], 0.0, max_delay))
            x_new = x + dx.T
            angles_new, r_new, _ = evaluate(x_new, theta_new, delay_new, sens=False)
            cost_new = float(np.sum(r_new ** 2))
            if np.isfinite(cost_new) and cost_new <= cost:
                accepted = True
                break
            lam *= 10
        if not accepted:
            converged = True
            break
        decrease = (cost - cost_new) / max(cost, 1e-300)
        x, theta, delay = x_new, theta_new, delay_new
        angles, r, jac = evaluate(x, theta, delay)
        cost = float(np.sum(r ** 2))
        lam = max(lam / 10, 1e-12)
        if decrease < COST_TOLERANCE:
            converged = True
            break

    residual = angles - measured
    sigma = np.sqrt(np.mean(residual ** 2, axis=(0, 1)))
    covariance = _clustered_covariance(jac, residual, weight, n, p, shooting.period, Sg, Ns)
    return OutputErrorResult(theta=theta, delay=delay, covariance=covariance, residual=residual,
                             simulated=angles, starts=shooting.starts, sigma=sigma,
                             iterations=iterations, converged=converged)


def _clustered_covariance(jac, residual, weight, n, p, period, Sg, Ns) -> np.ndarray:
    """Sandwich covariance of (theta, delay), clustered by segment, the starts profiled out."""
    J = jac * weight[None, None, :, None]
    A = J[..., :2 * n].reshape(Sg, Ns * n, 2 * n)
    B = J[..., 2 * n:].reshape(Sg, Ns * n, p + 1).copy()
    B[:, :, p] /= period                  # d/d(delay) = d/d(phi) / T
    r = (residual * weight).reshape(Sg, Ns * n)
    Haa = np.einsum("sij,sik->sjk", A, A) + 1e-30 * np.eye(2 * n)[None]
    Hab = np.einsum("sij,sik->sjk", A, B)
    inv = np.linalg.inv(Haa)
    # the globals' Jacobian with each segment's start projected out
    Bp = B - np.einsum("sij,sjk,ska->sia", A, inv, Hab)
    information = np.einsum("sia,sib->ab", Bp, Bp)
    scores = np.einsum("sia,si->sa", Bp, r)
    omega = scores.T @ scores * Sg / max(Sg - (p + 1), 1)
    pinv = np.linalg.pinv(information)
    return pinv @ omega @ pinv
