"""The closed loop and one run of it.

``closed_loop`` composes controller, plant and reference in CasADi symbols, with the
RK4 step of ``integrate``; ``rewrite`` makes its step cheaper; ``compiled`` builds it as
C (the drivers in ``c/``) or evaluates it with CasADi; ``loops`` holds the loops and
backends built in this process; ``run_spec`` validates a run's settings;
``simulate`` flies a run and logs it; ``baselines`` are the same loop integrated the
other ways, for ``isp bench``.
"""
