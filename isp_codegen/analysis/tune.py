"""Gains that minimize a stated objective, through the compiled closed loop.

The objective, for a run of the controller on the tuning motion::

    J = sum_i mae_i / mae_i^0  +  W_TORQUE sum_i torque_rms_i / torque_rms_i^0
                               +  W_CHATTER sum_i chattering_motor_i / chattering_motor_i^0

over the joints i of the gimbal flown (a preset or a gimbal file), where the
superscript 0 marks the same figures with the starting gains (the gimbal's
defaults, or the config's) on the same motion: J = m (1 +
W_TORQUE + W_CHATTER) at the start, and each term says how many times better
or worse than the start an axis's error, torque or chattering is. The chattering is
the torque's total variation over the motor's averaging window (``chattering_motor``),
the figure that converges in the step: the step-to-step variation grows as the step
shrinks for a torque that jumps at every step, so a tuner minimizing it would tune
the integrator. The torque
limit of ``[simulation] torque_limit`` (or ``isp tune --torque-limit``)
saturates the torque in every run. Candidates the linearized loop predicts to
be unstable at the run's step (``stability``: the largest stable RK4 step, or
sample period for smc, below STEP_SAFETY times the step) are not flown and
score PENALTY, as does a run that diverges.

The tuned parameters, in log space within a factor BOUND_FACTOR of the
starting values: pid kp, ki, kd per axis; afsmc and smc c, a and a scale of the
fuzzy (or switching) outputs Phi per axis. The optimizer is scipy's bounded
Nelder-Mead started at the starting gains (deterministic), or differential
evolution (``method="de"``, seeded, with the starting gains in its first
population); either stops after ``budget`` runs. The best candidate is never
worse than the start, which is evaluated first. The tuned gains are flown again at
half the step (``[health] step_convergence``): their figures' change says whether
the step the tuning flew at holds for them (``TuneResult.convergence``).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..config import Config
from ..controllers import controller_info
from ..errors import SimulationDiverged, UserError

#: Weights of torque RMS and chattering against the tracking error in J.
W_TORQUE = 0.1
W_CHATTER = 0.1
#: Each tuned value stays within this factor of its starting value (both ways).
BOUND_FACTOR = 100.0
#: A candidate whose predicted largest stable step is below this times the run's
#: step is not flown: RK4 close to its stability limit is stable but its fast
#: mode is wrong (at h |lambda| = 2.2 its factor per step is 0.33 against
#: e^-2.2 = 0.11). The paper's afsmc sits at 1.85 times the default step
#: (h |lambda| = 1.5), so a stricter margin would refuse the starting gains.
STEP_SAFETY = 1.25
#: Score of a candidate that is predicted unstable or diverges.
PENALTY = 1e3
#: The figures J weighs, per joint (see the module docstring).
FIGURES = ("mae", "torque_rms", "chattering_motor")
#: Default number of closed-loop runs.
BUDGET = 120
METHODS = ("nelder-mead", "de")


def objective_text() -> str:
    """The objective in words, for the docs, the JSON and the tuned file."""
    return (f"J = sum_i mae_i/mae0_i + {W_TORQUE:g} sum_i torque_rms_i/torque_rms0_i + "
            f"{W_CHATTER:g} sum_i chattering_motor_i/chattering_motor0_i over the joints, the 0 figures "
            f"those of the starting gains on the same motion; unstable or diverging "
            f"candidates score {PENALTY:g}")


def tuned_names(controller: str) -> list[str]:
    """The tuned parameter vectors of ``controller``, each one value per joint: a law
    written in Python tunes every parameter it declares."""
    info = controller_info(controller)
    if info.written:
        return list(info.user_law.params)
    return ["kp", "ki", "kd"] if controller == "pid" else ["c", "a", "output_scale"]


def _vector(controller: str, params) -> np.ndarray:
    """The starting values as one flat vector (output_scale starts at 1)."""
    names = tuned_names(controller)
    if not names:
        raise UserError(f"{controller} declares no parameters: nothing to tune")
    parts = []
    for name in names:
        parts.append(np.ones(len(params.c)) if name == "output_scale"
                     else np.asarray(getattr(params, name), dtype=float))
    return np.concatenate(parts)


def with_gains(controller: str, params, values: np.ndarray):
    """``params`` with the tuned vector ``values`` put in (see ``tuned_names``)."""
    names = tuned_names(controller)
    m = len(values) // len(names)
    chunks = {name: values[k * m:(k + 1) * m] for k, name in enumerate(names)}
    if controller_info(controller).written:
        return params.replaced(**chunks)
    if controller == "pid":
        return replace(params, **chunks)
    scale = chunks.pop("output_scale")
    return replace(params, c=chunks["c"], a=chunks["a"],
                   outputs=np.asarray(params.outputs) * scale[:, None])


def _figures(metrics: dict, joints) -> np.ndarray:
    return np.array([[metrics[key][j] for j in joints]
                     for key in FIGURES], dtype=float)


def score(figures: np.ndarray, reference: np.ndarray) -> float:
    """J of ``figures`` (3, m: :data:`FIGURES`) against ``reference``'s."""
    weights = np.array([1.0, W_TORQUE, W_CHATTER])[:, None]
    usable = reference > 0     # a still axis has no error to reduce
    ratios = np.where(usable, figures / np.where(usable, reference, 1.0), 0.0)
    return float(np.sum(weights * ratios))


@dataclass
class TuneResult:
    """What a tuning found, and how it got there."""

    controller: str
    start: np.ndarray
    best: np.ndarray
    start_score: float
    best_score: float
    best_params: Any
    reference: np.ndarray
    best_figures: np.ndarray
    history: list[float] = field(default_factory=list)
    method: str = "nelder-mead"
    evaluations: int = 0
    #: The tuned gains' figures at half the step (``studies.convergence.step_convergence``);
    #: None when ``[health] step_convergence`` is off.
    convergence: dict | None = None


class Objective:
    """J of a candidate, flown through the compiled loop; keeps the history."""

    def __init__(self, controller: str, motion, duration: float, config: Config,
                 skip: float = 0.0, gimbal=None):
        from ..gimbal.gimbal_model import gimbal_model
        from .linearize import run_spec

        self.controller, self.motion, self.duration, self.config = \
            controller, motion, duration, config
        self.skip = skip
        self.gimbal = gimbal_model(gimbal)
        #: The run every candidate flies, its gains replaced (checked once, here).
        self.spec = run_spec(controller, config, self.gimbal)
        self.params0 = config.params_of(controller)
        self.start = _vector(controller, self.params0)
        self.joints = None
        self.reference = None
        self.history: list[float] = []
        self.best = (math.inf, self.start, None, None)

    def figures(self, params) -> np.ndarray | None:
        """(3, m) figures of a run with ``params``; None when predicted unstable or diverged."""
        import warnings

        from ..loop.simulate import simulate
        from ..results.metrics import compute_metrics
        from .linearize import linearize
        from .stability import StepWarning, stability_limits

        sim = self.config.simulation
        sampled = controller_info(self.controller).sampled_by_default or sim.controller_rate > 0
        limits = stability_limits(linearize(self.spec, law_params=params), sampled=sampled)
        limit = limits.max_stable_sample_period_s if sampled else limits.max_stable_rk4_step_s
        period = sim.step if not sampled or sim.controller_rate == 0 else 1 / sim.controller_rate
        if not limit >= STEP_SAFETY * period:
            return None
        config = self.config.with_params(self.controller, params)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", StepWarning)  # checked above, more strictly
                result = simulate(self.controller, self.motion, self.duration, config,
                                  gimbal=self.gimbal)
        except SimulationDiverged:
            return None
        metrics = compute_metrics(result, skip=self.skip, hf_cutoff=self.config.metrics.hf_cutoff,
                                  gimbal=self.gimbal)
        if self.joints is None:
            self.joints = list(metrics["mae"])
        return _figures(metrics, self.joints)

    def __call__(self, log_ratio: np.ndarray) -> float:
        values = self.start * np.exp(np.asarray(log_ratio, dtype=float))
        params = with_gains(self.controller, self.params0, values)
        figures = self.figures(params)
        if self.reference is None:
            if figures is None:
                raise UserError(f"{self.controller}: the starting gains do not fly this motion "
                                "(predicted unstable or diverged); nothing to tune from")
            self.reference = figures
        j = PENALTY if figures is None or not np.all(np.isfinite(figures)) \
            else score(figures, self.reference)
        self.history.append(j)
        if j < self.best[0]:
            self.best = (j, values, params, figures)
        return j


def tune(controller: str, motion, duration: float, config: Config, *,
         method: str = "nelder-mead", budget: int = BUDGET, seed: int = 1,
         skip: float = 0.0, progress: Callable[[int, float], None] | None = None,
         gimbal=None) -> TuneResult:
    """Minimize J (``objective_text``) over ``controller``'s gains.

    Parameters
    ----------
    controller : "pid", "afsmc" or "smc"
    motion, duration : the tuning run's base motion and length [s]
    config : starting gains and simulation settings (and the paper preset's bodies),
        made for ``gimbal``
    method : "nelder-mead" (from the starting gains) or "de" (differential evolution)
    budget : closed-loop runs at most (at least 2)
    seed : the seed of differential evolution
    skip : leave this initial part out of the metrics [s]
    progress : called as progress(evaluations, best J) after each run
    gimbal : GimbalModel, a preset's name or a gimbal file; None: the paper preset

    Returns
    -------
    TuneResult
    """
    from scipy.optimize import differential_evolution, minimize

    if method not in METHODS:
        raise UserError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    if budget < 2:
        raise UserError(f"budget must be at least 2 runs, got {budget}")
    objective = Objective(controller, motion, duration, config, skip, gimbal)
    if np.any(objective.start <= 0):
        raise UserError(f"{controller}: every tuned gain must start positive to be tuned in "
                        "log space (a zero gain stays zero)")

    class _Budget(Exception):
        pass

    def counted(x):
        if len(objective.history) >= budget:
            raise _Budget
        j = objective(x)
        if progress is not None:
            progress(len(objective.history), objective.best[0])
        return j

    n = objective.start.size
    bound = math.log(BOUND_FACTOR)
    bounds = [(-bound, bound)] * n
    start_score = counted(np.zeros(n))
    try:
        if method == "nelder-mead":
            # A first simplex of 30% steps: big enough to leave the start's basin
            # of rounding, small against the factor-of-ten bounds.
            simplex = np.vstack([np.zeros(n), 0.3 * np.eye(n)])
            minimize(counted, np.zeros(n), method="Nelder-Mead", bounds=bounds,
                     options={"initial_simplex": simplex, "maxfev": budget, "xatol": 1e-3,
                              "fatol": 1e-4})
        else:
            popsize = max(1, min(15, (budget - 1) // (2 * n)))
            differential_evolution(counted, bounds, seed=seed, popsize=popsize,
                                   maxiter=max(1, budget // (popsize * n)), x0=np.zeros(n),
                                   polish=False, tol=0.0)
    except _Budget:
        pass
    best_score, best, best_params, best_figures = objective.best
    convergence = None
    if config.health.step_convergence and best_params is not None:
        from ..loop.run_spec import RunSpec
        from ..loop.simulate import fly
        from ..studies.convergence import step_convergence

        spec = RunSpec.build(controller, config.with_params(controller, best_params),
                             duration=duration, motion=motion, gimbal=objective.gimbal)
        convergence = step_convergence(spec, motion, fly(spec, motion), config.health,
                                       skip=skip, hf_cutoff=config.metrics.hf_cutoff,
                                       gimbal=objective.gimbal)
    return TuneResult(controller=controller, start=objective.start, best=best,
                      start_score=start_score, best_score=best_score, best_params=best_params,
                      reference=objective.reference, best_figures=best_figures,
                      history=list(objective.history), method=method,
                      evaluations=len(objective.history), convergence=convergence)


def tune_payload(result: TuneResult, joints, motion_spec: str, duration: float) -> dict[str, Any]:
    """JSON-able summary: objective, start and best gains and figures, the history.

    Every per-joint value (gains, figures) is keyed by ``joints`` (the gimbal's, state order).
    """
    names = tuned_names(result.controller)
    m = len(joints)

    def gains(values):
        return {name: dict(zip(joints, values[k * m:(k + 1) * m].tolist()))
                for k, name in enumerate(names)}

    def figures(f):
        return {key: dict(zip(joints, f[k].tolist()))
                for k, key in enumerate(FIGURES)}

    return {
        "controller": result.controller, "motion": motion_spec, "duration_s": duration,
        "objective": objective_text(), "method": result.method,
        "evaluations": result.evaluations,
        "start": {"gains": gains(result.start), "score": result.start_score,
                  "figures": figures(result.reference)},
        "best": {"gains": gains(result.best), "score": result.best_score,
                 "figures": figures(result.best_figures), "convergence": result.convergence},
        "history": result.history,
    }
