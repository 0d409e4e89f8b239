"""The TOML configuration: defaults, round trip through `isp config`, bad input."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.config import SMALL_GIMBAL, Config, load_config
from isp_codegen.config_toml import default_toml
from isp_codegen.errors import UserError
from isp_codegen.params import PAPER_INERTIA

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "isp.toml"
    path.write_text(text)
    return path


def test_none_gives_the_paper_defaults():
    config = load_config(None)
    np.testing.assert_array_equal(config.gimbal.inertia, PAPER_INERTIA)
    assert config.simulation.step == 1e-4
    assert config.simulation.duration == 60.0
    assert config.simulation.log_every == 10
    assert config.simulation.plant == "full"
    np.testing.assert_array_equal(config.pid.kp, [6.0, 6.0, 8.0])


def test_empty_file_gives_the_defaults(tmp_path):
    assert load_config(_write(tmp_path, "")).to_dict() == Config().to_dict()


def test_printed_defaults_load_back_to_the_defaults(tmp_path, capsys):
    assert cli.main(["config"]) == 0
    printed = capsys.readouterr().out
    assert printed == default_toml()
    assert load_config(_write(tmp_path, printed)).to_dict() == Config().to_dict()


def test_config_out_writes_the_file(tmp_path):
    out = tmp_path / "sub" / "start.toml"
    assert cli.main(["config", "--out", str(out)]) == 0
    assert load_config(out).to_dict() == Config().to_dict()


def test_keys_override_and_the_rest_stays_default(tmp_path):
    path = _write(tmp_path, """
[gimbal]
viscous = [0.02, 0.03, 0.04]
[simulation]
step = 5e-5
plant = "simplified"
[afsmc]
gamma = [[1, 0, 0], [0, 2, 0], [0, 0, 3]]
[motion.boat]
hs = 2
seed = 7
""")
    config = load_config(path)
    np.testing.assert_array_equal(config.gimbal.viscous, [0.02, 0.03, 0.04])
    np.testing.assert_array_equal(config.gimbal.coulomb, [0.01, 0.01, 0.01])
    assert config.simulation.step == 5e-5 and config.simulation.duration == 60.0
    assert config.simulation.plant == "simplified"
    np.testing.assert_array_equal(config.afsmc.gamma, np.diag([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(config.smc.gamma, Config().smc.gamma)
    assert config.motion.boat.hs == 2.0 and isinstance(config.motion.boat.hs, float)
    assert config.motion.boat.seed == 7


@pytest.mark.parametrize("text, words", [
    ("[gimbal]\ninertia = [1, 2]\n", ["gimbal.inertia", "9"]),
    ("[gimbal]\ninertia = [0, 2.53e-4, 2.53e-4, 4.98e-3, 2.02e-3, 3.46e-3, 6.55e-3, 1.46e-3, 5.46e-3]\n",
     ["gimbal.inertia", "I_Rx", "positive"]),
    ("[gimbal]\ninertia = [-4e-4, 2.53e-4, 2.53e-4, 4.98e-3, 2.02e-3, 3.46e-3, 6.55e-3, 1.46e-3, 5.46e-3]\n",
     ["gimbal.inertia", "positive"]),
    ("[gimbal]\nviscous = [0.01, -0.01, 0.01]\n", ["gimbal.viscous", "negative"]),
    ("[gimbal]\ncoulomb = [0.01, nan, 0.01]\n", ["gimbal.coulomb", "non-finite"]),
    ("[gimbal]\nmass = 3\n", ["unknown key", "gimbal.mass"]),
    ("[gimbals]\n", ["unknown section", "gimbals"]),
    ("[motion.wind]\n", ["unknown section", "motion.wind"]),
    ("[simulation]\nstep = 0\n", ["simulation.step", "positive"]),
    ("[simulation]\nstep = -1e-4\n", ["simulation.step", "positive"]),
    ("[simulation]\nstep = inf\n", ["simulation.step", "finite"]),
    ("[simulation]\nduration = \"long\"\n", ["simulation.duration", "number"]),
    ("[simulation]\nlog_every = 2.5\n", ["simulation.log_every", "integer"]),
    ("[simulation]\nplant = \"rigid\"\n", ["simulation.plant", "full"]),
    ("[pid]\nkp = [[1, 2, 3]]\n", ["pid.kp", "list of 3"]),
    ("[afsmc]\nbreakpoints = [[0, 0, 0, 0, 0, 0, 0], [1, 2, 3, 4, 5, 6, 7], [1, 2, 3, 4, 5, 6, 7]]\n",
     ["afsmc.breakpoints", "row 1 must be strictly increasing"]),
    ("[gimbal]\nviscous = 0.01\n", ["gimbal.viscous", "must be a list of 3 of numbers"]),
    ("[afsmc]\ngamma = [1, 2, 3]\n", ["afsmc.gamma", "must be a 3 x 3 nested list, got shape (3,)"]),
    ("[smc]\nc = [0, 1, 1]\n", ["smc.c", "positive"]),
    ("[motion.boat]\ntp = 0\n", ["motion.boat.tp", "(0, 40]"]),
    ("[motion.boat]\nhs = 1e300\n", ["motion.boat.hs", "[0, 30]"]),
    ("[simulation]\nstep = 1" + "0" * 400 + "\n", ["simulation.step", "too large"]),
    ("[gimbal]\ninertia = [1.0, 2.53e-4, 2.53e-4, 4.98e-3, 2.02e-3, 3.46e-3, 6.55e-3, 1.46e-3, 5.46e-3]\n",
     ["gimbal.inertia", "I_Rx", "larger than the sum"]),
    ("[motion.boat]\nharmonics = 100000000\n", ["motion.boat.harmonics", "[1, 10000]"]),
    ("[simulation]\ntorque_limit = [0.5, 0.0, 0.5]\n", ["simulation.torque_limit", "inf: no limit"]),
    ("[motion.boat]\nseed = true\n", ["motion.boat.seed", "integer"]),
    ("simulation = 3\n", ["simulation", "table"]),
    ("[simulation\nstep = 1\n", ["not valid TOML"]),
])
def test_bad_config_names_the_file_and_key(tmp_path, text, words):
    path = _write(tmp_path, text)
    with pytest.raises(UserError) as info:
        load_config(path)
    message = str(info.value)
    assert str(path) in message and "\n" not in message
    for word in words:
        assert word in message


def test_missing_file_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="no such configuration file"):
        load_config(tmp_path / "absent.toml")


def test_cli_reports_a_bad_config_in_one_line(tmp_path, capsys):
    path = _write(tmp_path, "[simulation]\nstep = 0\n")
    out = tmp_path / "out.toml"
    assert cli.main(["config", "--config", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("isp: error:") and err.count("\n") == 1
    assert not out.exists()


# Each physical check at its boundary: the value on the forbidden side is refused with
# the key named, the value on the allowed side loads and is read back as written.
# (section, key, refused, accepted)
_INF_TRIPLE = "[1e-9, inf, inf]"
BOUNDARIES = [
    ("simulation", "step", "0.0", "1e-9"),
    ("simulation", "duration", "0.0", "1e-4"),        # = the default step: allowed
    ("simulation", "step", "60.5", "60.0"),           # step <= duration (60 s)
    ("simulation", "log_every", "0", "1"),
    ("simulation", "controller_rate", "-1e-9", "0.0"),
    ("simulation", "torque_limit", "[0.0, inf, inf]", _INF_TRIPLE),
    ("simulation", "friction_smoothing", "-1e-9", "0.0"),
    # A check of "> 0" must refuse negatives too, not only 0.
    ("simulation", "duration", "-1.0", "60.0"),
    ("simulation", "torque_limit", "[0.5, -0.5, 0.5]", "[0.5, 0.5, 0.5]"),
    ("smc", "c", "[-1.0, 1.0, 1.0]", "[1.0, 1.0, 1.0]"),
    ("motion.boat", "tp", "-5.0", "5.0"),
    ("motion.boat", "natural_period", "[-3.0, 2.5, 8.0]", "[3.0, 2.5, 8.0]"),
    ("motion.boat", "damping", "[0.15, -0.4, 0.7]", "[0.15, 0.4, 0.7]"),
    ("motion.boat", "effective_slope", "-0.5", "0.5"),
    ("motion.boat", "harmonics", "-3", "3"),
    ("hardware", "gyro_bias_time", "-1.0", "1.0"),
    ("metrics", "hf_cutoff", "-20.0", "20.0"),
    ("simulation", "log_every", "-1", "2"),
    ("pid", "kp", "[0.0, -1e-9, 0.0]", "[0.0, 0.0, 0.0]"),
    ("pid", "ki", "[0.0, 0.0, -1e-9]", "[0.0, 0.0, 0.0]"),
    ("pid", "kd", "[-1e-9, 0.0, 0.0]", "[0.0, 0.0, 0.0]"),
    ("afsmc", "c", "[1.0, 0.0, 1.0]", "[1.0, 1e-9, 1.0]"),
    ("smc", "c", "[1.0, 1.0, 0.0]", "[1.0, 1.0, 1e-9]"),
    ("afsmc", "a", "[-1e-9, 0.0, 0.0]", "[0.0, 0.0, 0.0]"),
    ("smc", "eta", "[0.0, -1e-9, 0.0]", "[0.0, 0.0, 0.0]"),
    ("afsmc", "sigma_leak", "[0.0, 0.0, -1e-9]", "[0.0, 0.0, 0.0]"),
    ("smc", "sigma0", "[-1e-9, 0.0, 0.0]", "[0.0, 0.0, 0.0]"),
    ("afsmc", "gamma", "[[0, 0, 0], [0, 0, -1e-9], [0, 0, 0]]", "[[0, 0, 0], [0, 0, 0], [0, 0, 0]]"),
    ("smc", "breakpoints",
     "[[-3, -2, -1, 0, 1, 2, 3], [-3, -2, -1, 0, 1, 2, 3], [-3, -2, -1, 0, 0, 2, 3]]",
     "[[-3, -2, -1, 0, 1, 2, 3], [-3, -2, -1, 0, 1, 2, 3], [-3, -2, -1, 0, 1e-9, 2, 3]]"),
    ("motion.sine", "frequency", "[0.1, -1e-9, 0.1]", "[0.1, 0.0, 0.1]"),
    ("motion.boat", "hs", "-1e-9", "0.0"),
    ("motion.boat", "hs", "30.000001", "30.0"),
    ("motion.boat", "tp", "0.0", "40.0"),
    ("motion.boat", "tp", "40.000001", "1e-9"),
    ("motion.boat", "spectrum", '"bretschneider"', '"pierson-moskowitz"'),
    ("motion.boat", "peak_enhancement", "0.999999", "1.0"),
    ("motion.boat", "natural_period", "[1.0, 0.0, 1.0]", "[1.0, 1e-9, 1.0]"),
    ("motion.boat", "damping", "[0.0, 0.1, 0.1]", "[1e-9, 0.1, 0.1]"),
    ("motion.boat", "effective_slope", "0.0", "1.0"),
    ("motion.boat", "effective_slope", "1.000001", "1e-9"),
    ("motion.boat", "yaw_gain", "-1e-9", "0.0"),
    ("motion.boat", "harmonics", "0", "1"),
    ("motion.boat", "harmonics", "10001", "10000"),
    ("motion.boat", "seed", "-1", "0"),
    ("hardware", "sample_rate", "-1e-9", "0.0"),
    ("hardware", "encoder_counts", "-1", "0"),
    ("hardware", "joint_rate", '"gyro"', '"encoder"'),
    ("hardware", "gyro_noise_density", "-1e-9", "0.0"),
    ("hardware", "gyro_bias_instability", "-1e-9", "0.0"),
    ("hardware", "motor_bandwidth", "-1e-9", "0.0"),
    ("hardware", "gyro_bias_time", "0.0", "1e-9"),
    ("hardware", "precision", '"half"', '"float"'),
    ("hardware", "seed", "-1", "0"),
    ("metrics", "skip", "-1e-9", "0.0"),
    ("metrics", "hf_cutoff", "0.0", "1e-9"),
    ("metrics", "skip", "-2.5", "2.5"),                # a positive skip is the common case
    ("health", "switching_rate", "0.0", "1e-9"),
    ("health", "switching_rate", "-100.0", "100.0"),
    ("health", "startup", "-1e-9", "0.0"),
    ("health", "at_limit_share", "0.0", "1e-9"),
    ("health", "at_limit_share", "1.0", "0.999999"),
    ("health", "hf_share", "-0.5", "0.5"),
    ("health", "hf_share", "1.0", "0.999999"),
    ("health", "growth_window", "0.0", "1e-9"),
    ("health", "growth_share", "1.5", "0.05"),
    # health.joint_range_deg (a table by joint name): tests/test_health_ranges.py
    ("simulation", "start", '"moving"', '"rest"'),
    ("simulation", "plant", '"eq12"', '"simplified"'),
    ("gimbal", "viscous", "[0.0, -1e-9, 0.0]", "[0.0, 0.0, 0.0]"),
    ("gimbal", "coulomb", "[0.0, 0.0, -1e-9]", "[0.0, 0.0, 0.0]"),
    # A flat plate (I_xx = I_yy + I_zz) is a rigid body; anything beyond is not.
    ("gimbal", "inertia", "[5.07e-4, 2.53e-4, 2.53e-4, 4.98e-3, 2.02e-3, 3.46e-3, 6.55e-3, 1.46e-3, 5.46e-3]",
     "[5.06e-4, 2.53e-4, 2.53e-4, 4.98e-3, 2.02e-3, 3.46e-3, 6.55e-3, 1.46e-3, 5.46e-3]"),
    ("gimbal", "inertia", "[4e-4, 2.53e-4, 2.53e-4, 4.98e-3, 2.02e-3, 3.46e-3, 6.55e-3, 1.46e-3, 0.0]",
     "[4e-4, 2.53e-4, 2.53e-4, 4.98e-3, 2.02e-3, 3.46e-3, 6.55e-3, 1.46e-3, 8.01e-3]"),
]


def _read_back(config, section: str, key: str):
    node = config
    for part in section.split("."):
        node = getattr(node, part)
    return getattr(node, key)


@pytest.mark.parametrize("section, key, refused, accepted", BOUNDARIES,
                         ids=[f"{s}.{k}={r}" for s, k, r, _ in BOUNDARIES])
def test_each_check_at_its_boundary(tmp_path, section, key, refused, accepted):
    bad = _write(tmp_path, f"[{section}]\n{key} = {refused}\n")
    with pytest.raises(UserError) as info:
        load_config(bad)
    assert f"{section}.{key}" in str(info.value)
    good = _write(tmp_path, f"[{section}]\n{key} = {accepted}\n")
    value = _read_back(load_config(good), section, key)
    expected = tomllib.loads(f"v = {accepted}")["v"]
    if isinstance(expected, list):
        np.testing.assert_array_equal(value, np.array(expected, dtype=float))
    else:
        assert value == expected


def test_integers_beyond_64_bits_are_refused_as_such(tmp_path):
    """Seeds and counts are 64-bit integers: the range is checked before their sign."""
    for raw, word in ((-1, "must not be negative"), (-2 ** 63, "must not be negative"),
                      (-2 ** 63 - 1, "too large"), (2 ** 63, "too large")):
        with pytest.raises(UserError, match=word):
            load_config(_write(tmp_path, f"[motion.boat]\nseed = {raw}\n"))
    assert load_config(_write(tmp_path, f"[motion.boat]\nseed = {2 ** 63 - 1}\n")
                       ).motion.boat.seed == 2 ** 63 - 1


def test_hardware_preset_with_keys_that_override_it(tmp_path):
    config = load_config(_write(tmp_path, '[hardware]\npreset = "small-gimbal"\n'
                                          'encoder_counts = 4096\nseed = 3\n'))
    hw = config.hardware
    assert hw.preset == "small-gimbal" and hw.encoder_counts == 4096 and hw.seed == 3
    for key in ("sample_rate", "computation_delay", "gyro_noise_density", "motor_bandwidth"):
        assert getattr(hw, key) == getattr(SMALL_GIMBAL, key), key
    assert SMALL_GIMBAL.encoder_counts != 4096
    with pytest.raises(UserError, match="hardware.preset"):
        load_config(_write(tmp_path, '[hardware]\npreset = "large-gimbal"\n'))


def test_defaults_are_the_documented_values():
    """What a key left out means (README, `isp config`): pinned, since every run of a
    user who leaves it out depends on it."""
    plain = Config().to_dict()
    assert plain["gimbal"]["inertia"] == list(PAPER_INERTIA)                 # Table 2
    assert plain["gimbal"]["viscous"] == plain["gimbal"]["coulomb"] == [0.01] * 3
    assert plain["simulation"] == {"step": 1e-4, "duration": 60.0, "log_every": 10,
                                   "plant": "full", "controller_rate": 0.0,
                                   "torque_limit": [float("inf")] * 3,
                                   "friction_smoothing": 0.0, "start": "reference"}
    assert plain["metrics"] == {"skip": 0.0, "hf_cutoff": 20.0}
    assert plain["motion"]["sine"] == {"amplitude_deg": [5.0, 3.0, 2.0],
                                       "frequency": [0.2, 0.15, 0.1], "phase_deg": [0.0] * 3}
    assert plain["motion"]["boat"] == {
        "hs": 1.0, "tp": 5.0, "spectrum": "jonswap", "peak_enhancement": 3.3,
        "heading_deg": 45.0, "spreading": True, "natural_period": [3.0, 2.5, 8.0],
        "damping": [0.15, 0.4, 0.7], "effective_slope": 0.7, "yaw_gain": 2.0,
        "trim_deg": [0.0, 0.0, 0.0], "harmonics": 100, "seed": 1,
        "heave_period": 2.5, "heave_damping": 0.3, "heave_gain": 1.0,
        "surge_sway_gain": 1.0, "lever_arm": [1.0, 0.0, -2.0]}
    assert plain["hardware"] == {            # every item off
        "preset": "", "sample_rate": 0.0, "computation_delay": False, "encoder_counts": 0,
        "joint_rate": "ideal", "gyro_noise_density": 0.0, "gyro_bias": [0.0, 0.0, 0.0],
        "gyro_bias_instability": 0.0, "gyro_bias_time": 100.0, "motor_bandwidth": 0.0,
        "gyro_bandwidth": 0.0, "anti_alias_bandwidth": 0.0, "observer_bandwidth": 100.0,
        "stabilization": "indirect", "payload_gyro_bandwidth": 0.0,
        "payload_gyro_noise_density": 0.0, "payload_gyro_bias": [0.0, 0.0, 0.0],
        "payload_gyro_bias_instability": 0.0, "payload_gyro_bias_time": 100.0,
        "payload_gyro_scale_factor": [0.0, 0.0, 0.0],
        "payload_gyro_misalignment": [0.0, 0.0, 0.0], "derivative_filter": 0.0,
        "sliding_filter": 0.0, "controller_notch_frequency": 0.0, "controller_notch_width": 0.5,
        "controller_notch_depth": 0.1, "precision": "double", "seed": 0}


def test_controller_defaults_are_the_papers_table_3():
    """Table 3 of the paper, typed in again here (the afsmc law; smc keeps the same
    surface, gains and sets with the adaptation off)."""
    plain = Config().to_dict()
    assert plain["pid"] == {"kp": [6.0, 6.0, 8.0], "ki": [20.0, 6.0, 20.0], "kd": [2.0, 2.0, 2.0]}
    table_3 = {"c": [10.0, 30.0, 10.0], "a": [1.0, 3.0, 1.0],
               "breakpoints": [[-0.5, -0.2, -0.1, 0.0, 0.1, 0.2, 0.5],
                               [-1.0, -0.6, -0.5, 0.0, 0.5, 0.6, 1.0],
                               [-7.0, -3.0, -1.0, 0.0, 1.0, 3.0, 7.0]],
               "outputs": [[-1.0, -0.5, 0.0, 0.5, 1.0], [-3.0, -1.5, 0.0, 1.5, 3.0],
                           [-1.0, -0.5, 0.0, 0.5, 1.0]]}
    for name in ("afsmc", "smc"):
        for key, value in table_3.items():
            assert plain[name][key] == value, (name, key)
        assert plain[name]["f0"] == np.eye(3).tolist() and plain[name]["sigma0"] == [0.0] * 3
        assert plain[name]["sigma_leak"] == [0.0] * 3
    assert plain["afsmc"]["gamma"] == [[10.0, 0.0, 1.0], [0.0, 10.0, 0.0], [1.0, 0.0, 10.0]]
    assert plain["afsmc"]["eta"] == [16.0] * 3
    assert plain["smc"]["gamma"] == np.zeros((3, 3)).tolist() and plain["smc"]["eta"] == [0.0] * 3


def test_small_gimbal_preset_is_the_documented_one():
    """README, "Does it hold with my sensors?": the preset's values."""
    from dataclasses import asdict

    vectors = ("gyro_bias", "payload_gyro_bias", "payload_gyro_scale_factor",
               "payload_gyro_misalignment")
    assert asdict(SMALL_GIMBAL) | dict.fromkeys(vectors) == {
        "preset": "small-gimbal", "sample_rate": 10000.0, "computation_delay": True,
        "encoder_counts": 16384, "joint_rate": "ideal", "gyro_noise_density": 4.9e-5,
        "gyro_bias": None, "gyro_bias_instability": 2.4e-5, "gyro_bias_time": 100.0,
        "motor_bandwidth": 1000.0, "gyro_bandwidth": 0.0, "anti_alias_bandwidth": 0.0,
        "observer_bandwidth": 100.0, "stabilization": "indirect",
        "payload_gyro_bandwidth": 0.0, "payload_gyro_noise_density": 0.0,
        "payload_gyro_bias_instability": 0.0, "payload_gyro_bias_time": 100.0,
        "derivative_filter": 0.0, "sliding_filter": 0.0, "controller_notch_frequency": 0.0,
        "controller_notch_width": 0.5, "controller_notch_depth": 0.1,
        "precision": "double", "seed": 0} | dict.fromkeys(vectors)
    for name in vectors:
        np.testing.assert_array_equal(getattr(SMALL_GIMBAL, name), np.zeros(3))


def test_config_config_prints_the_files_settings_with_the_defaults_filled_in(tmp_path, capsys):
    """`isp config --config FILE` prints FILE's settings, the keys it leaves out at their
    defaults: the printed text loads back to FILE's configuration, which is not the
    default one (keys of three sections changed, per axis unequal). Catches the flag
    ignored (the defaults printed) and keys of the file dropped on the way."""
    path = _write(tmp_path, "[pid]\nkp = [5.0, 7.0, 9.0]\n[simulation]\nstep = 5e-5\n"
                            'start = "rest"\n[health]\ngrowth_window = 0.4\n')
    assert cli.main(["config", "--config", str(path)]) == 0
    printed = capsys.readouterr().out
    (tmp_path / "again.toml").write_text(printed)
    again = load_config(tmp_path / "again.toml").to_dict()
    assert again == load_config(path).to_dict()
    assert again != Config().to_dict()
    assert again["pid"]["kp"] == [5.0, 7.0, 9.0] and again["pid"]["ki"] == [20.0, 6.0, 20.0]
    assert again["simulation"]["start"] == "rest" and again["health"]["growth_window"] == 0.4


def test_each_key_carries_its_unit_as_a_trailing_comment(capsys):
    """`isp config` prints each key with its unit or meaning after it, ``key = value  #
    note``, or on the line above when the two would pass 96 columns: the [simulation]
    and [pid] sections are exactly these lines. Catches the trailing note dropped (or
    printed only for keys without one)."""
    assert cli.main(["config"]) == 0
    lines = capsys.readouterr().out.splitlines()
    simulation = [
        "[simulation]",
        "step = 0.0001  # [s] fixed integration step",
        "duration = 60.0  # [s] simulated time",
        "log_every = 10  # keep every k-th step in the results",
        'plant = "full"  # "full" (derived model) or "simplified" (paper Eq. 12)',
        "# controller_rate: [Hz] zero-order-hold sampling of the controller; 0: continuous "
        "(smc: sampled at 1/step)",
        "controller_rate = 0.0",
        "torque_limit = [inf, inf, inf]  # [N m] per-axis |tau| limit; inf: none",
        "friction_smoothing = 0.0  # [rad/s] > 0: Coulomb friction F tanh(dq/eps); "
        "0: F sign(dq)",
        '# start: "reference": on the reference, rates too (dq = dq_ref); "rest": dq = 0 '
        "(the paper's zero initial conditions)",
        'start = "reference"',
        ""]
    pid = ["[pid]",
           "kp = [6.0, 6.0, 8.0]  # [N m/rad]",
           "ki = [20.0, 6.0, 20.0]  # [N m/(rad s)]",
           "kd = [2.0, 2.0, 2.0]  # [N m s/rad]",
           ""]
    for block in (simulation, pid):
        first = lines.index(block[0])
        assert lines[first:first + len(block)] == block


def test_a_bad_setting_names_the_file_it_came_from_or_the_default(tmp_path, capsys):
    """A setting no flag gave is refused in the words of where it came from: the config
    file's path before the key when --config gave one (a log every 1000 steps of 1e-4 s
    needs more than its 0.05 s run), "(the default)" after it otherwise. Catches the two
    sources exchanged."""
    import argparse

    from isp_codegen.loop.run_spec import SettingError

    path = _write(tmp_path, "[simulation]\nduration = 0.05\nlog_every = 1000\n")
    status = cli.main(["simulate", "--controller", "pid", "--motion", "sine",
                       "--config", str(path)])
    assert status == 2
    assert capsys.readouterr().err == (
        f"isp: error: {path}: simulation.duration (0.05 s) is too short to log twice: "
        "at least simulation.log_every x step = 0.1 s\n")
    error = SettingError("simulation.step", "must be a positive number of seconds, got 0.0")
    assert cli.setting_message(error, argparse.Namespace(config=None)) == (
        "simulation.step must be a positive number of seconds, got 0.0 (the default)")
    assert cli.setting_message(error, argparse.Namespace(config=path)) == (
        f"{path}: simulation.step must be a positive number of seconds, got 0.0")


def test_a_warning_of_several_lines_is_printed_as_its_first_line(capsys, monkeypatch):
    """A warning raised during a command (a compiler's failure, say, whose output runs
    over several lines) is printed once as ``isp: warning:`` and its first line, the one
    that says what happened. Catches another line of the message printed instead."""
    import warnings

    from isp_codegen.commands import config as config_command

    def warns(args):
        for _ in range(2):
            warnings.warn("the build failed; falling back\ncc: error: line 2\n1 error",
                          RuntimeWarning, stacklevel=1)
        return 0

    monkeypatch.setattr(config_command, "run", warns)
    assert cli.main(["config"]) == 0
    assert capsys.readouterr().err == "isp: warning: the build failed; falling back\n"
