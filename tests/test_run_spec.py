"""RunSpec.build: each setting resolved from the config or its override, and each check
at its boundary, with the key it names."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from isp_codegen.config import Config
from isp_codegen.loop.run_spec import MAX_STEPS, LoopOptions, RunSpec, SettingError
from isp_codegen.params import PidGains

H = 1e-4   # [s] the default step


def _config(**simulation) -> Config:
    return dataclasses.replace(Config(), simulation=dataclasses.replace(Config().simulation,
                                                                        **simulation))


def _refused(key: str, *args, **kwargs) -> None:
    with pytest.raises(SettingError) as info:
        RunSpec.build(*args, **kwargs)
    assert info.value.key == key, str(info.value)


def test_the_config_gives_every_setting():
    limit = np.array([0.5, np.inf, 0.25])
    gains = PidGains(kp=np.array([1.0, 2.0, 3.0]))
    config = dataclasses.replace(_config(step=5e-5, duration=0.3, log_every=3, plant="simplified",
                                         controller_rate=5000.0, torque_limit=limit,
                                         friction_smoothing=0.02), pid=gains)
    spec = RunSpec.build("pid", config)
    assert (spec.controller, spec.plant, spec.step, spec.duration) == ("pid", "simplified", 5e-5,
                                                                       0.3)
    assert spec.n_steps == 6000 and spec.log_every == 3
    assert spec.controller_rate == 5000.0 and spec.sample_every == 4
    assert spec.sampled and spec.sample_time == pytest.approx(2e-4, rel=1e-12)
    assert spec.options == LoopOptions(torque_limit=(0.5, np.inf, 0.25), friction_smoothing=0.02)
    assert spec.law_params is gains and spec.gimbal is config.gimbal


def test_overrides_win_over_the_config():
    config = _config(step=5e-5, duration=0.3, log_every=3)
    spec = RunSpec.build("afsmc", config,
                         duration=0.2, step=1e-4, log_every=5, plant="simplified",
                         controller_rate=2500.0, options=LoopOptions(friction_smoothing=0.1))
    assert (spec.step, spec.duration, spec.n_steps, spec.log_every) == (1e-4, 0.2, 2000, 5)
    assert spec.plant == "simplified" and spec.sample_every == 4
    assert spec.options.friction_smoothing == 0.1
    np.testing.assert_array_equal(spec.law_params.c, Config().afsmc.c)
    assert RunSpec.build("smc", config, duration=0.1).law_params is config.smc


def test_steps_are_the_rounded_ratio():
    # 0.0003 / 1e-4 = 2.9999999999999996 in binary: rounded, not truncated.
    assert RunSpec.build("pid", duration=0.0003, step=H, log_every=1).n_steps == 3
    assert RunSpec.build("pid", duration=0.00034, step=H, log_every=1).n_steps == 3
    assert RunSpec.build("pid", duration=0.00036, step=H, log_every=1).n_steps == 4


def test_continuous_unless_smc():
    pid = RunSpec.build("pid", duration=0.1)
    assert pid.controller_rate == 0.0 and pid.sample_every == 1 and not pid.sampled
    assert pid.sample_time == H
    smc = RunSpec.build("smc", duration=0.1)          # sign(s): held over each step
    assert smc.controller_rate == pytest.approx(1 / H) and smc.sample_every == 1 and smc.sampled


def test_boundaries_of_step_and_duration():
    assert RunSpec.build("pid", duration=H, step=H, log_every=1).n_steps == 1   # step = duration
    _refused("simulation.step", "pid", duration=H, step=1.01 * H, log_every=1)
    _refused("simulation.duration", "pid", duration=0.99 * H, log_every=1)       # the config's step
    _refused("simulation.step", "pid", _config(step=0.2, duration=0.1))
    for bad in (0.0, -H, float("inf"), float("nan"), "1e-4", True):
        _refused("simulation.step", "pid", duration=0.1, step=bad)
        _refused("simulation.duration", "pid", duration=bad)
    _refused("simulation.plant", "pid", duration=0.1, plant="rigid")
    _refused("controller", "lqr", duration=0.1)


def test_boundaries_of_logging():
    assert RunSpec.build("pid", duration=10 * H).log_every == 10     # the default, = n_steps
    _refused("simulation.duration", "pid", duration=9 * H)             # too short to log twice
    with pytest.raises(SettingError, match=r"at least simulation.log_every x step = 0.001 s"):
        RunSpec.build("pid", duration=9 * H)
    assert RunSpec.build("pid", duration=10 * H, log_every=10).log_every == 10
    for bad in (0, 11, 2.5, True):
        _refused("simulation.log_every", "pid", duration=10 * H, log_every=bad)
    assert RunSpec.build("pid", duration=10 * H, log_every=2.0).log_every == 2


def test_boundaries_of_the_controller_rate():
    # Once per run at the slowest: a period of exactly n_steps steps.
    assert RunSpec.build("pid", duration=0.01, controller_rate=100.0).sample_every == 100
    _refused("simulation.controller_rate", "pid", duration=0.01, controller_rate=99.0)
    assert RunSpec.build("pid", duration=0.01, controller_rate=1e4).sample_every == 1
    _refused("simulation.controller_rate", "pid", duration=0.01, controller_rate=1.1e4)
    _refused("simulation.controller_rate", "pid", duration=0.01, controller_rate=3000.0)
    for bad in (-1.0, float("inf"), float("nan"), "fast"):
        _refused("simulation.controller_rate", "pid", duration=0.01, controller_rate=bad)
    for bad in (-1.0, -0.5, -1e-9):
        with pytest.raises(SettingError, match=r"must be >= 0 Hz \(0: continuous\)"):
            RunSpec.build("pid", duration=0.01, controller_rate=bad)


def test_most_steps_of_one_run():
    assert RunSpec.build("pid", duration=MAX_STEPS * H).n_steps == MAX_STEPS
    _refused("simulation.duration", "pid", duration=1.001 * MAX_STEPS * H)


def test_settings_after_the_config_are_keyword_only():
    """build("pid", config, 0.1, 1e-4) could swap a duration and a step unnoticed."""
    with pytest.raises(TypeError):
        RunSpec.build("pid", Config(), 0.1)
    assert RunSpec.build(controller="pid", config=None, duration=0.1).n_steps == 1000


def test_a_torque_limit_needs_one_value_per_joint():
    """Too few or too many limits: either would leave a joint limited by another's value."""
    for limit in ((0.5, 0.5), (0.5, 0.5, 0.5, 0.5)):
        with pytest.raises(SettingError, match=r"simulation.torque_limit.*needs 3 values"):
            RunSpec.build("pid", Config(), options=LoopOptions(torque_limit=limit))
