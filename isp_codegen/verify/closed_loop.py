"""The closed-loop comparison: one controller flown on the full and on the simplified plant."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict
from typing import Any

import numpy as np

from ..motion import Motion
from ..params import Gimbal
from .sweep import ErrorStats, model_errors

#: Most states of a closed-loop run the flown-state errors are evaluated at; a
#: run logs thousands of states a second and neighbours say nothing new.
CLOSED_LOOP_MAX_STATES = 20000

AXES = ("roll", "pitch", "yaw")


def closed_loop_comparison(run: Callable[[str], Any], gimbal: Gimbal) -> dict[str, Any]:
    """The model errors on the states flown and the MAE on each plant.

    Parameters
    ----------
    run : callable
        ``run(plant)`` -> a simulation result with arrays q, dq, w, dw, tau, e,
        each shape (n, 3), for plant "full" and "simplified".
    gimbal : Gimbal
        The gimbal the runs used.

    Returns
    -------
    dict
        ``errors_on_flown_states``: :class:`ErrorStats` (as dicts) of
        :func:`model_errors` on the full-plant run's states; ``mae`` per plant
        and axis [rad]; ``mae_difference`` simplified minus full [rad] and relative
        to the full plant's [-].
    """
    results = {plant: run(plant) for plant in ("full", "simplified")}
    flown = results["full"]
    n = np.asarray(flown.q).shape[0]
    pick = np.unique(np.linspace(0, n - 1, min(n, CLOSED_LOOP_MAX_STATES)).astype(int))
    states = {k: np.asarray(getattr(flown, k), float)[pick] for k in ("q", "dq", "w", "dw", "tau")}
    errors = {k: asdict(ErrorStats.of(v)) for k, v in model_errors(gimbal, states).items()}
    mae = {plant: dict(zip(AXES, np.mean(np.abs(np.asarray(r.e, float)), axis=0).tolist()))
           for plant, r in results.items()}
    diff = {a: mae["simplified"][a] - mae["full"][a] for a in AXES}
    rel = {a: diff[a] / mae["full"][a] if mae["full"][a] > 0 else None for a in AXES}
    return {"states": int(pick.size), "errors_on_flown_states": errors, "mae": mae,
            "mae_difference": diff, "mae_difference_relative": rel}


def simulation_runner(controller: str, motion: Motion, duration: float,
                      config: Any = None) -> Callable[[str, np.ndarray], Any]:
    """``run(plant, q0)`` flying ``controller`` on ``motion`` with the simulator.

    ``config`` is a ``config.Config`` (gimbal, controller, step) or None for the
    paper's values.
    """
    from ..loop.simulate import simulate  # the compiled closed loop; only needed here

    def run(plant: str, q0: np.ndarray):
        return simulate(controller, motion, duration, config=config, plant=plant, q0=q0)

    return run
