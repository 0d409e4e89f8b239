"""The closed loop against its golden runs (tests/golden/, refreshed by `make golden`)."""
from __future__ import annotations

import numpy as np
import pytest
from golden_runs import RUNS, fly, golden_path, header

#: Relative to each column's largest value. The loops are stable, so libm or
#: compiler differences between machines (1e-16 per operation) stay near 1e-12;
#: a change to the model, the laws or the integrator moves these runs by 1e-4 or
#: more.
GOLDEN_RTOL = 1e-8


@pytest.mark.parametrize("controller,motion,duration,log_every", RUNS)
def test_run_matches_its_golden_csv(controller, motion, duration, log_every):
    path = golden_path(controller, motion)
    with path.open() as handle:
        assert handle.readline().strip() == header()
    golden = np.loadtxt(path, delimiter=",", skiprows=1)
    run = fly(controller, motion, duration, log_every)
    assert run.shape == golden.shape
    scale = np.maximum(np.abs(golden).max(axis=0), 1e-300)
    worst = np.max(np.abs(run - golden) / scale)
    assert worst < GOLDEN_RTOL, f"{path.name}: max relative difference {worst:.2e}"
