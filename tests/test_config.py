"""The TOML configuration: defaults, round trip through `isp config`, bad input."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.commands.config import default_toml
from isp_codegen.config import Config, load_config
from isp_codegen.errors import UserError
from isp_codegen.params import PAPER_INERTIA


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
     ["afsmc.breakpoints", "increasing"]),
    ("[smc]\nc = [0, 1, 1]\n", ["smc.c", "positive"]),
    ("[motion.boat]\ntp = 0\n", ["motion.boat.tp", "(0, 40]"]),
    ("[motion.boat]\nhs = 1e300\n", ["motion.boat.hs", "[0, 30]"]),
    ("[simulation]\nstep = 1" + "0" * 400 + "\n", ["simulation.step", "too large"]),
    ("[gimbal]\ninertia = [1.0, 2.53e-4, 2.53e-4, 4.98e-3, 2.02e-3, 3.46e-3, 6.55e-3, 1.46e-3, 5.46e-3]\n",
     ["gimbal.inertia", "I_Rx", "larger than the sum"]),
    ("[motion.boat]\nharmonics = 100000000\n", ["motion.boat.harmonics", "between 1 and"]),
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
