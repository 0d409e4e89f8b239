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

#: Length of a shooting segment [s] (the fit is repeated on segments twice as long to
#: measure how much its answer hangs on this setting).
SEGMENT_S = 0.125
#: RK4 steps per part of a sample (before and after the torque's switch).
SUBSTEPS = 2
#: Gauss-Newton iterations at most; stop when the cost falls by less than this share.
MAX_ITERATIONS = 15
COST_TOLERANCE = 1e-7
#: ... or when no parameter moved by more than this share of its standard deviation.
STEP_TOLERANCE = 0.05
#: The body parameters in the step's ``bodies`` input, in this order (state order each).
BODY_KEYS = ("body_inertia", "mass", "com", "viscous", "coulomb")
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


def step_function(gimbal, parameters, bodies, period: float, with_delay: bool = True,
                  prescribed=None, substeps: int = SUBSTEPS, smoothing: bool = False):
    """CasADi: one sample of the model with its sensitivities.

    (x (2n), S (2n x k), ta, tb (n), phi, w, dw, f (3), theta (p), m (4n)) -> (x+, S+),
    with k = 2n + p + 1 the sensitivity's columns (start, theta, phi). Joints marked in
    ``prescribed`` (n bools) are not integrated: they follow the motion ``m`` (their
    logged q, dq, ddq at the sample's start and ddq at its end, each n), and the others
    answer it (their rows of M ddq = h, the prescribed accelerations given). With
    ``smoothing`` Coulomb friction is F tanh(dq / eps), eps (n) [rad/s] an input (last), a
    joint that sticks then creeping instead of chattering about zero."""
    n = gimbal.n
    prescribed = np.zeros(n, dtype=bool) if prescribed is None else np.asarray(prescribed, bool)
    own = [k for k in range(n) if not prescribed[k]]
    given = [k for k in range(n) if prescribed[k]]
    p = len(parameters)
    theta = ca.SX.sym("theta", p)
    # The bodies are an input (BODY_KEYS concatenated), so that one compiled library
    # serves every gimbal file of the same chain and the same fitted set.
    sizes = [np.asarray(bodies[key]).size for key in BODY_KEYS]
    body = ca.SX.sym("bodies", sum(sizes))
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    values = {key: ca.SX(body[int(offsets[i]):int(offsets[i + 1])])
              for i, key in enumerate(BODY_KEYS)}
    for i, par in enumerate(parameters):
        values[par.kind][par.index] = theta[i]
    x = ca.SX.sym("x", 2 * n)
    ta, tb = ca.SX.sym("ta", n), ca.SX.sym("tb", n)
    phi = ca.SX.sym("phi")
    w, dw, f = ca.SX.sym("w", 3), ca.SX.sym("dw", 3), ca.SX.sym("f", 3)
    motion = ca.SX.sym("m", 4 * n)
    dynamics = gimbal.function("dynamics")
    mass_matrix = gimbal.function("mass_matrix")
    forces = gimbal.function("generalized_forces")

    def imposed(state, time):
        """The state with the prescribed joints' q, dq at ``time`` into the sample, and
        their ddq there (Taylor from the start, ddq interpolated)."""
        q0, dq0, a0, a1 = (motion[i * n:(i + 1) * n] for i in range(4))
        accel = a0 + (a1 - a0) * (time / period)
        q = ca.vertcat(*[q0[k] + dq0[k] * time + a0[k] * time ** 2 / 2 + (a1[k] - a0[k])
                         * time ** 3 / (6 * period) if prescribed[k] else state[k]
                         for k in range(n)])
        dq = ca.vertcat(*[dq0[k] + a0[k] * time + (a1[k] - a0[k]) * time ** 2 / (2 * period)
                          if prescribed[k] else state[n + k] for k in range(n)])
        return q, dq, accel

    coulomb = values["coulomb"]
    eps = ca.SX.sym("eps", n)     # the smoothing's velocities, an input: one library for all
    if smoothing:
        values = {**values, "coulomb": ca.SX.zeros(n)}

    def rate(state, tau, time):
        if smoothing:
            tau = tau - coulomb * ca.tanh(state[n:] / eps)
        if not given:
            ddq = dynamics(q=state[:n], dq=state[n:], w=w, dw=dw, specific_force=f, tau=tau,
                           **values)["ddq"]
            return ca.vertcat(state[n:], ddq)
        q, dq, accel = imposed(state, time)
        mass = mass_matrix(q=q, body_inertia=values["body_inertia"], mass=values["mass"],
                           com=values["com"])["M"]
        h = forces(q=q, dq=dq, w=w, dw=dw, specific_force=f, tau=tau, **values)["h"]
        rhs = h[own] - mass[own, given] @ accel[given]
        solved = ca.solve(mass[own, own], rhs)
        ddq = ca.vertcat(*[accel[k] if prescribed[k] else solved[own.index(k)]
                           for k in range(n)])
        return ca.vertcat(dq, ddq)

    def rk4(state, tau, start, length):
        h = length / substeps
        time = start
        for _ in range(substeps):
            k1 = rate(state, tau, time)
            k2 = rate(state + h / 2 * k1, tau, time + h / 2)
            k3 = rate(state + h / 2 * k2, tau, time + h / 2)
            k4 = rate(state + h * k3, tau, time + h)
            state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            time = time + h
        return state

    phi_used = phi if with_delay else ca.SX(0)
    after = rk4(rk4(x, ta, 0, phi_used * period), tb, phi_used * period,
                (1 - phi_used) * period)
    if given:
        q_end, dq_end, _ = imposed(after, period)
        after = ca.vertcat(q_end, dq_end)
    k = 2 * n + p + 1
    S = ca.SX.sym("S", 2 * n, k)
    jx = ca.jacobian(after, x)
    jp = ca.jacobian(after, ca.vertcat(theta, phi))
    S_next = jx @ S + ca.horzcat(ca.SX.zeros(2 * n, 2 * n), jp)
    name = "isp_identify_step" if with_delay else "isp_identify_step_nodelay"
    sensitive = ca.Function(name + "_sens",
                            [x, S, ta, tb, phi, w, dw, f, theta, motion, body, eps],
                            [after, S_next],
                            ["x", "S", "ta", "tb", "phi", "w", "dw", "f", "theta", "m",
                             "bodies", "eps"], ["x_next", "S_next"])
    plain = ca.Function(name, [x, ta, tb, phi, w, dw, f, theta, motion, body, eps], [after],
                        ["x", "ta", "tb", "phi", "w", "dw", "f", "theta", "m", "bodies", "eps"],
                        ["x_next"])
    return sensitive, plain


def body_vector(bodies) -> ca.DM:
    """The step's ``bodies`` input: :data:`BODY_KEYS` of ``bodies`` concatenated."""
    return ca.DM(np.concatenate([np.asarray(bodies[key], float).ravel() for key in BODY_KEYS]))


def compiled(function: ca.Function) -> ca.Function:
    """``function`` compiled to C (``c_library``, cached by its source), else as it is
    (CasADi's virtual machine, some ten times slower) when there is no C compiler."""
    from ..c_library import CompileError, build_library

    generator = ca.CodeGenerator(f"{function.name()}.c", {"with_header": False})
    generator.add(function)
    try:
        # -O1: these functions are long and straight; -O3 takes minutes on a 3-joint
        # gimbal for a few per cent of speed
        library = build_library(generator.dump(), function.name(), flags=("-O1",),
                                message="compiling the identification's model")
    except CompileError:
        return function
    return ca.external(function.name(), str(library.path))


class Shooting:
    """The segments of one log and their simulation (see the module's docstring)."""

    def __init__(self, log, gimbal, parameters, bodies, segment_samples: int, keep: np.ndarray,
                 base: tuple[np.ndarray, np.ndarray, np.ndarray], fit_delay: bool,
                 max_lag: int, prescribed=None, substeps: int = SUBSTEPS, smoothing=None):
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
        self.body_vector = body_vector(bodies)
        # prescribed: (mask (n,), q, dq, ddq (m, n) of the log, filtered) or None
        self.prescribed = prescribed
        mask = None if prescribed is None else prescribed[0]
        if prescribed is None:
            self.motion = np.zeros((m, 4 * self.n))
        else:
            _, pq, pdq, pddq = prescribed
            self.motion = np.hstack([pq, pdq, pddq, np.vstack([pddq[1:], pddq[-1:]])])
        functions = step_function(gimbal, parameters, bodies, log.period, with_delay=fit_delay,
                                  prescribed=mask, substeps=substeps,
                                  smoothing=smoothing is not None)
        self.eps = ca.DM(np.ones(self.n) if smoothing is None else np.asarray(smoothing, float))
        self.step, self.plain = (compiled(f).map(max(len(starts), 1)) for f in functions)

    @property
    def segments(self) -> int:
        return int(self.starts.size)

    def initial_states(self, dq: np.ndarray) -> np.ndarray:
        """Each segment's start (2n, segments) from the logged angle and a rate estimate."""
        x = np.vstack([self.q[self.starts].T, dq[self.starts].T])
        if self.prescribed is not None:
            mask, pq, pdq, _ = self.prescribed
            x[:self.n][mask] = pq[self.starts][:, mask].T
            x[self.n:][mask] = pdq[self.starts][:, mask].T
        return x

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
                      self.dw[idx].T, self.f[idx].T, theta_dm, self.motion[idx].T,
                      self.body_vector, self.eps)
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
    while iterations < MAX_ITERATIONS:
        iterations += 1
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
            Haa_d += _ridge(Haa)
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
        if db.size:
            # the globals moved by a small share of their own standard deviation: done
            spread = np.sqrt(np.abs(np.diag(np.linalg.pinv(schur))) * cost / max(r.size, 1))
            if np.all(np.abs(db) <= STEP_TOLERANCE * spread):
                converged = True
                break

    residual = angles - measured
    sigma = np.sqrt(np.mean(residual ** 2, axis=(0, 1)))
    covariance = _clustered_covariance(jac, residual, weight, n, p, shooting.period, Sg, Ns)
    return OutputErrorResult(theta=theta, delay=delay, covariance=covariance, residual=residual,
                             simulated=angles, starts=shooting.starts, sigma=sigma,
                             iterations=iterations, converged=converged)


def _ridge(H: np.ndarray) -> np.ndarray:
    """A ridge of 1e-12 of each segment's mean diagonal: a start that the residual does not
    see (a prescribed joint's) stays put instead of making the block singular."""
    size = H.shape[-1]
    scale = np.einsum("sjj->s", H) / size
    return 1e-12 * np.where(scale > 0, scale, 1.0)[:, None, None] * np.eye(size)[None]


def _clustered_covariance(jac, residual, weight, n, p, period, Sg, Ns) -> np.ndarray:
    """Sandwich covariance of (theta, delay), clustered by segment, the starts profiled out."""
    J = jac * weight[None, None, :, None]
    A = J[..., :2 * n].reshape(Sg, Ns * n, 2 * n)
    B = J[..., 2 * n:].reshape(Sg, Ns * n, p + 1).copy()
    B[:, :, p] /= period                  # d/d(delay) = d/d(phi) / T
    r = (residual * weight).reshape(Sg, Ns * n)
    Haa = np.einsum("sij,sik->sjk", A, A)
    Haa = Haa + _ridge(Haa)
    Hab = np.einsum("sij,sik->sjk", A, B)
    inv = np.linalg.inv(Haa)
    # the globals' Jacobian with each segment's start projected out
    Bp = B - np.einsum("sij,sjk,ska->sia", A, inv, Hab)
    information = np.einsum("sia,sib->ab", Bp, Bp)
    scores = np.einsum("sia,si->sa", Bp, r)
    omega = scores.T @ scores * Sg / max(Sg - (p + 1), 1)
    pinv = np.linalg.pinv(information)
    return pinv @ omega @ pinv
