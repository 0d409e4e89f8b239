"""The classical fourth-order Runge-Kutta step, written once for every integrator here.

The closed loop (``closed_loop``, in CasADi symbols, compiled to C), the
line-of-sight reference (``reference``) and the NumPy baseline that ``isp bench``
sets beside the compiled loop (``baselines``) all take their step from
:func:`rk4_step`, which works on whatever the right-hand side returns: CasADi
symbols or NumPy arrays. The base motion enters at the step's start, middle and
end (the knots ``motion.knots`` interpolates at half steps).
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

#: RK4's weights of its four stages, over 6.
RK4_WEIGHTS = (1.0, 2.0, 2.0, 1.0)


def rk4_step(rhs: Callable[[Any, Any], Any], x, inputs_start, inputs_half, inputs_end,
             h) -> tuple[Any, list[Any]]:
    """One RK4 step of dx/dt = rhs(x, u) over h, u at the step's start, middle and end.

    Parameters
    ----------
    rhs : callable
        ``rhs(x, u)`` -> dx/dt, or a tuple (dx/dt, y, ...) whose first item is dx/dt
        and whose rest (outputs at each stage) are handed back.
    x : the state at the step's start (CasADi or NumPy).
    inputs_start, inputs_half, inputs_end : u at t, t + h/2 and t + h.
    h : the step [s] (a number or a CasADi symbol).

    Returns
    -------
    x_next : the state at t + h.
    stages : what ``rhs`` returned beyond dx/dt at each of the four stages (empty
        tuples when it returned dx/dt alone), in the order of the stages.
    """
    def evaluate(state, inputs):
        out = rhs(state, inputs)
        return (out[0], tuple(out[1:])) if isinstance(out, (tuple, list)) else (out, ())

    k1, y1 = evaluate(x, inputs_start)
    k2, y2 = evaluate(x + h / 2 * k1, inputs_half)
    k3, y3 = evaluate(x + h / 2 * k2, inputs_half)
    k4, y4 = evaluate(x + h * k3, inputs_end)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), [y1, y2, y3, y4]


def rk4_average(stages: list[Any]):
    """The RK4-weighted mean of one value at each of the four stages (what a step applied)."""
    a, b, c, d = stages
    return (a + 2 * b + 2 * c + d) / 6
