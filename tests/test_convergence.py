"""Step convergence: compare's half-step rerun, the diverged row's verdict, and a
chattering figure that converges."""
from __future__ import annotations

import numpy as np
import pytest

from isp_codegen.config import config_from_dict
from isp_codegen.loop.simulate import simulate
from isp_codegen.motion import motion_from_spec
from isp_codegen.results.metrics import compute_metrics
from isp_codegen.studies.comparison import compare
from isp_codegen.studies.convergence import FIGURES, relative_change

#: Short runs keep the suite fast; the sine loads every joint within it.
DURATION = 0.5  # [s]
STEP = 1e-4     # [s]
#: The convergence figure and the independent rerun fly the same loop at the same steps
#: with the log at the same instants: only rounding differs.
SAME_RUN_RTOL = 1e-9


def _config(**health):
    return config_from_dict({"health": {"convergence_window": 0.0, **health}})


def test_every_figure_carries_the_change_measured_independently_at_half_the_step():
    config = _config()
    comparison = compare("sine", DURATION, config=config, controllers="afsmc,pid,smc",
                         step=STEP)
    motion = motion_from_spec("sine", config)
    for controller in ("afsmc", "pid", "smc"):
        row = comparison.to_json()["controllers"][controller]
        conv = row["convergence"]
        assert conv["step_s"] == STEP and conv["half_step_s"] == STEP / 2
        # The same run at h and h/2, the log kept every 1 ms (10 and 20 steps); smc keeps
        # its 10 kHz sampling.
        rate = {"controller_rate": 1e4} if controller == "smc" else {}
        coarse = compute_metrics(simulate(controller, motion, DURATION, config, step=STEP,
                                          log_every=10, **rate))
        fine = compute_metrics(simulate(controller, motion, DURATION, config, step=STEP / 2,
                                        log_every=20, **rate))
        for figure in FIGURES:
            for joint in ("roll", "pitch", "yaw"):
                expected = relative_change(fine[figure][joint], coarse[figure][joint])
                assert conv[figure][joint] == pytest.approx(expected, rel=SAME_RUN_RTOL,
                                                            abs=1e-12), (controller, figure, joint)
        # The row's own figures are the run at h.
        assert row["mae"]["roll"] == pytest.approx(coarse["mae"]["roll"], rel=SAME_RUN_RTOL)


def test_chattering_motor_converges_where_the_step_to_step_variation_does_not():
    """afsmc's step-to-step total variation moves by tens of percent when the step halves
    (the Coulomb relay kicks the torque at every sign change of dq); the torque averaged
    over 1 ms, what the motor follows, moves by well under the 5 % tolerance."""
    config = _config()
    conv = compare("boat", 2.0, config=config, controllers="afsmc", step=STEP) \
        .to_json()["controllers"]["afsmc"]["convergence"]
    assert max(conv["chattering"].values()) > 0.1
    assert max(conv["chattering_motor"].values()) < 0.01
    assert conv["converged"] is False   # counted over every figure ...
    health = compare("boat", 2.0, config=config, controllers="afsmc", step=STEP) \
        .to_json()["controllers"]["afsmc"]["health"]
    # ... but chattering, unconverged by definition, raises no problem.
    assert not any(p["kind"] == "step_convergence" for p in health["problems"])


def test_a_figure_past_the_tolerance_is_a_health_problem():
    config = _config(convergence_rtol=1e-12)   # tighter than any step can meet
    payload = compare("sine", DURATION, config=config, controllers="afsmc",
                      step=STEP).to_json()
    kinds = [p["kind"] for p in payload["controllers"]["afsmc"]["health"]["problems"]]
    assert "step_convergence" in kinds
    assert any("not converged in the step" in line for line in payload["problems"])


def test_a_run_that_only_the_integrator_fails_is_rerun_at_half_the_step():
    """kd = 20 on roll puts PID's pole at kd / I_Rx = 5e4 rad/s: RK4 is stable for
    h < 2.785 / 5e4 = 5.57e-5 s, so 1e-4 s diverges and 5e-5 s holds."""
    config = config_from_dict({"pid": {"kd": [20.0, 2.0, 2.0]},
                               "health": {"convergence_window": 0.0}})
    comparison = compare("sine", DURATION, config=config, controllers="pid", step=STEP)
    row = comparison.to_json()["controllers"]["pid"]
    assert row["status"] == "ok"
    assert row["divergence"]["verdict"] == "integrator"
    assert row["divergence"]["half_step_s"] == STEP / 2
    assert comparison.status == 0
    assert any("the integrator" in line for line in comparison.problems)
    direct = compute_metrics(simulate("pid", motion_from_spec("sine", config), DURATION, config,
                                      step=STEP / 2, log_every=20))
    assert row["mae"]["roll"] == pytest.approx(direct["mae"]["roll"], rel=SAME_RUN_RTOL)


def test_a_loop_that_diverges_at_half_the_step_too_is_unstable():
    """afsmc sampled at 2 kHz: its fastest pole (15000 rad/s) needs T < 1.33e-4 s under
    zero-order hold, and the sample period is the controller's, not the step's."""
    config = config_from_dict({"simulation": {"controller_rate": 2000.0},
                               "health": {"convergence_window": 0.0}})
    comparison = compare("sine", DURATION, config=config, controllers="afsmc", step=STEP)
    row = comparison.to_json()["controllers"]["afsmc"]
    assert row["status"] == "diverged"
    assert row["divergence"]["verdict"] == "unstable"
    assert comparison.status == 1


def test_the_check_can_be_switched_off():
    config = _config(step_convergence=False)
    row = compare("sine", DURATION, config=config, controllers="pid",
                  step=STEP).to_json()["controllers"]["pid"]
    assert "convergence" not in row


def test_a_window_compares_the_first_seconds_of_a_long_run():
    config = config_from_dict({"health": {"convergence_window": 0.2}})
    conv = compare("sine", DURATION, config=config, controllers="pid",
                   step=STEP).to_json()["controllers"]["pid"]["convergence"]
    assert conv["window_s"] == 0.2
    motion = motion_from_spec("sine", config)
    coarse = compute_metrics(simulate("pid", motion, 0.2, config, step=STEP, log_every=10))
    fine = compute_metrics(simulate("pid", motion, 0.2, config, step=STEP / 2, log_every=20))
    assert conv["mae"]["pitch"] == pytest.approx(
        relative_change(fine["mae"]["pitch"], coarse["mae"]["pitch"]), rel=SAME_RUN_RTOL,
        abs=1e-12)
    assert np.isfinite(conv["torque_rms"]["roll"])


def test_chattering_motor_holds_its_value_as_the_step_shrinks_fourfold():
    """The issue's series: afsmc roll's step-to-step total variation rises from step to
    step size (0.036, 0.068, 0.081 N m/s at 1e-4, 5e-5, 2.5e-5 s), the motor's holds."""
    config = _config()
    motion = motion_from_spec("boat", config)
    motor, steps = [], []
    for step in (1e-4, 5e-5, 2.5e-5):
        figures = compute_metrics(simulate("afsmc", motion, 2.0, config, step=step,
                                           log_every=int(round(1e-3 / step))))
        motor.append(figures["chattering_motor"]["roll"])
        steps.append(figures["chattering"]["roll"])
    # Measured: 0.03 % apart; 1 % is what "converged" is held to here.
    np.testing.assert_allclose(motor, motor[-1], rtol=0.01)
    assert steps[-1] > 1.5 * steps[0]
