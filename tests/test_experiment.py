"""isp experiment: the plan stays within the motor's torque and the joint's range when the
independent bench simulator plays it over the holding PD the plan states, and its
multisine's power lies within the stated band."""
from __future__ import annotations

import numpy as np
import pytest
from test_identify_simulator import Rig, simulate_bench

from isp_codegen.cli import main
from isp_codegen.gimbal.gimbal_file import read_preset

LIMIT = 0.1          # [N m]
RANGE = 0.3          # [rad]
#: The plan is scaled on the linear joint, without Coulomb friction (which only
#: shortens the motion) and on its effective inertia at q = 0: the simulator's
#: excursion may differ from the prediction by this share.
PREDICTION_RTOL = 0.1


def _plan(tmp_path, *extra):
    out = tmp_path / "plan.csv"
    assert main(["experiment", "--gimbal", "pan-tilt", "--torque-limit", str(LIMIT),
                 "--range", str(RANGE), "--duration", "10", "--out", str(out), *extra]) == 0
    text = out.read_text()
    header = [line for line in text.splitlines() if line.startswith("#")]
    data = np.loadtxt(out, delimiter=",", comments="#", skiprows=len(header) + 1)
    return text, header, data


def _gains(header, joint):
    line = next(h for h in header if h.startswith(f"#   {joint}: kp = "))
    parts = line.split()
    return float(parts[4]), float(parts[9])


@pytest.mark.parametrize("signal", ["multisine", "chirp", "prbs"])
def test_the_plan_played_on_the_rig_stays_within_torque_and_range(tmp_path, signal):
    text, header, data = _plan(tmp_path, "--signal", signal)
    assert "t [s],tau_tilt [N m],tau_pan [N m]" in text
    assert any("q_tilt [rad]" in h for h in header)          # what to log
    gimbal = read_preset("pan-tilt")
    # file order (pan, tilt) for the simulator; the plan's columns are in state order
    kp = tuple(_gains(header, j)[0] for j in ("pan", "tilt"))
    kd = tuple(_gains(header, j)[1] for j in ("pan", "tilt"))
    excitation = data[:, [2, 1]]
    log = simulate_bench(gimbal, Rig(rate=1000.0, kp=kp, kd=kd, delay=0.0), excitation)
    assert np.max(np.abs(log["tau"])) <= LIMIT
    assert np.max(np.abs(log["q"])) <= RANGE * (1 + PREDICTION_RTOL)
    # and the plan uses its room: one of the two bounds is nearly reached on each joint
    for k in range(2):
        used = max(np.max(np.abs(log["q"][:, k])) / RANGE, np.max(np.abs(log["tau"][:, k])) / LIMIT)
        assert used > 0.5


def test_the_multisines_power_lies_in_the_band_and_the_joints_on_their_own_lines(tmp_path):
    _, _, data = _plan(tmp_path, "--band", "1,10")
    t, tau = data[:, 0], data[:, 1:]
    spectrum = np.abs(np.fft.rfft(tau, axis=0)) ** 2
    f = np.fft.rfftfreq(t.size, t[1] - t[0])
    inside = (f >= 0.9) & (f <= 10.1)
    # the ends' half-second ramps spread a little power beyond the band
    assert np.all(spectrum[inside].sum(axis=0) / spectrum.sum(axis=0) > 0.99)
    lines = [set(np.flatnonzero(spectrum[:, k] > 0.05 * spectrum[:, k].max())) for k in range(2)]
    assert not lines[0] & lines[1]


def test_a_joint_left_out_gets_no_excitation_and_bad_bands_are_refused(tmp_path, capsys):
    _, _, data = _plan(tmp_path, "--joint", "pan")
    assert np.all(data[:, 1] == 0) and np.any(data[:, 2] != 0)
    out = tmp_path / "bad.csv"
    assert main(["experiment", "--gimbal", "pan-tilt", "--torque-limit", "0.1", "--band", "1,400",
                 "--out", str(out)]) == 2
    assert "--band 1,400" in capsys.readouterr().err
    assert main(["experiment", "--gimbal", "pan-tilt", "--out", str(out)]) == 2
    assert "--torque-limit: needed" in capsys.readouterr().err
    assert not out.exists()
