"""`isp sweep` varying a joint's plant keys (joint.<joint>.<plant key>): the drawn values
reach the loop's p, a row reproduces with `isp simulate` of its gimbal file, and keys of
elements the file does not have are refused in one line."""
from __future__ import annotations

import csv

import numpy as np
import pytest

from isp_codegen.cli import main
from isp_codegen.config import tomllib
from isp_codegen.studies.sweep import load_sweep, run_sweep, sweep_from_dict

distributed = pytest.importorskip("distributed")

#: A row against `isp simulate` of the gimbal file `--gimbal-of` prints for it: the same
#: loop and the same p, the floats through their exact repr (tests/test_sweep_gimbal.py).
REPRODUCE_RTOL = 1e-12

#: A two-joint head: the tilt (camera) joint with a motor's electrics and a cable spring,
#: the pan joint driving the head through a shaft (a two-mass joint).
GIMBAL = """
name = "plant-swept"
stabilize = "direction"
los_axis = "x"

[[joint]]
name = "pan"
axis = "z"
inertia = [8e-3, 8e-3, 1.2e-2, 0.0, 0.0, 0.0]
viscous = 0.02
motor_inertia = 2e-3
shaft_stiffness = 2000.0
shaft_damping = 0.5

[[joint]]
name = "tilt"
axis = "y"
inertia = [2e-3, 3e-3, 2.5e-3, 0.0, 0.0, 0.0]
viscous = 0.01
winding_resistance = 2.0
torque_constant = 0.1
bus_voltage = 12.0
cable_stiffness = 0.05
"""

SWEEP = """
[sweep]
controllers = ["pid"]
motion = "boat"
duration = 0.3
runs = 3
seed = 5
gimbal = "plant-swept.toml"
[sweep.vary]
"joint.pan.shaft_stiffness" = { relative_uniform = 0.3 }
"joint.tilt.torque_constant" = { uniform = [0.05, 0.15] }
"joint.tilt.cable_stiffness" = { uniform = [0.0, 0.5] }
"""


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep_plant")
    (folder / "plant-swept.toml").write_text(GIMBAL)
    (folder / "sweep.toml").write_text(SWEEP)
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
    with distributed.Client(cluster) as client:
        run_sweep(load_sweep(folder / "sweep.toml"), folder / "out", client=client)
    cluster.close()
    with (folder / "out" / "runs.csv").open() as handle:
        return folder, list(csv.DictReader(handle))


def test_the_draws_reach_the_loop_and_move_the_figures(flown):
    _, rows = flown
    assert [row["status"] for row in rows] == ["ok", "ok", "ok"]
    stiffness = [float(row["joint.pan.shaft_stiffness"]) for row in rows]
    assert all(1400.0 <= k <= 2600.0 for k in stiffness) and len(set(stiffness)) == 3
    # each run its own plant: no two rows alike in their figures
    assert len({row["torque_rms_tilt"] for row in rows}) == 3


def test_a_row_is_isp_simulate_of_its_gimbal_file(flown, capsys):
    folder, rows = flown
    row = rows[1]
    assert main(["sweep", str(folder / "sweep.toml"), "--gimbal-of", "1"]) == 0
    drawn = capsys.readouterr().out
    data = tomllib.loads(drawn)
    joints = {j["name"]: j for j in data["joint"]}
    assert joints["pan"]["shaft_stiffness"] == float(row["joint.pan.shaft_stiffness"])
    assert joints["tilt"]["torque_constant"] == float(row["joint.tilt.torque_constant"])
    gimbal = folder / "run1_gimbal.toml"
    gimbal.write_text(drawn)
    assert main(["sweep", str(folder / "sweep.toml"), "--config-of", "1"]) == 0
    config = folder / "run1.toml"
    config.write_text(capsys.readouterr().out)
    npz = folder / "run1.npz"
    assert main(["simulate", "--gimbal", str(gimbal), "--controller", "pid", "--motion",
                 "boat", "--duration", "0.3", "--config", str(config), "--out", str(npz)]) == 0
    capsys.readouterr()
    log = np.load(npz)
    np.testing.assert_allclose(np.mean(np.abs(log["e"]), axis=0),
                               [float(row["mae_tilt"]), float(row["mae_pan"])],
                               rtol=REPRODUCE_RTOL)


@pytest.mark.parametrize("key, words", [
    ("joint.tilt.shaft_stiffness", "has no two-mass element in its file (motor_inertia = 0)"),
    ("joint.pan.notch_depth", "has no notch element in its file (notch_frequency = 0)"),
    ("joint.tilt.back_emf_constant", "leaves back_emf_constant to its default"),
])
def test_a_key_of_an_element_the_file_lacks_is_refused(tmp_path, key, words):
    (tmp_path / "plant-swept.toml").write_text(GIMBAL)
    text = SWEEP.split("[sweep.vary]")[0] + f'[sweep.vary]\n"{key}" = {{ uniform = [0.1, 0.2] }}\n'
    with pytest.raises(Exception, match=words.replace("(", r"\(").replace(")", r"\)")):
        sweep_from_dict(tomllib.loads(text), tmp_path)


def test_a_draw_that_would_remove_an_element_is_an_invalid_run(tmp_path):
    from isp_codegen.studies.sweep import fly_task, tasks

    (tmp_path / "plant-swept.toml").write_text(GIMBAL)
    text = SWEEP.replace('{ uniform = [0.0, 0.5] }', '{ choice = [0.0] }')
    sweep = sweep_from_dict(tomllib.loads(text), tmp_path)
    row, _, _ = fly_task(tasks(sweep)[0])
    assert row["status"] == "invalid"
    assert "joint tilt: a drawn plant key at zero would remove an element" in row["message"]
