"""Linear analysis, disturbance rejection and gain tuning of the closed loop.

One module per job: ``linearize`` (the loop's Jacobians at an operating point,
as python-control state-space models), ``rk4`` (the largest stable step of the
integrator and of a sampled controller), ``margins`` (loop gains per axis),
``isolation`` (base-rate sweeps, nonlinear beside linear), ``fuzzy_usage``
(how a run used the fuzzy sets and the adaptation), ``tune`` (gains that
minimize a stated objective) and ``sensitivity`` (the comparison against the
initial adaptive gains the paper does not give).
"""
