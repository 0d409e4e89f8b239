"""A gimbal from a URDF, checked against Pinocchio on that URDF, and back.

Pinocchio (the ``pin`` package) reads the URDF itself and computes the joint
accelerations by its articulated-body algorithm: a rigid-body code that shares
nothing with the derivation here. The URDF below is written the way CAD exports
look: link frames offset and turned, the axes meeting at a point away from the base
link's origin, inertials turned by their own rpy, a camera fixed to the inner body.
"""
from __future__ import annotations

import numpy as np
import pytest

from isp_codegen.cli import main
from isp_codegen.errors import UserError
from isp_codegen.gimbal.gimbal_file import read_gimbal_file
from isp_codegen.gimbal.gimbal_model import gimbal_model
from isp_codegen.gimbal.urdf import gimbal_from_urdf, urdf_from_gimbal

pin = pytest.importorskip("pinocchio", reason="Pinocchio (pip install pin) checks the URDF import")

#: A three-axis gimbal as a CAD exporter writes it (z up): yaw about z, then pitch,
#: whose link frame is turned a quarter about z (so its axis "1 0 0" is the base's y),
#: then roll about x, its frame half a turn about x; the axes meet at (0.02, -0.01,
#: 0.15) of the base link; a camera link fixed to the roll link.
URDF = """<?xml version="1.0"?>
<robot name="cad-gimbal">
  <link name="mount"/>
  <link name="yaw_link">
    <inertial>
      <origin xyz="0.001 0.002 -0.004" rpy="0.1 -0.2 0.3"/>
      <mass value="0.8"/>
      <inertia ixx="0.0031" ixy="0.0001" ixz="-0.0002" iyy="0.0024" iyz="0.00005" izz="0.0029"/>
    </inertial>
  </link>
  <link name="pitch_link">
    <inertial>
      <origin xyz="0.003 -0.001 0.002" rpy="0.0 0.4 0.0"/>
      <mass value="0.45"/>
      <inertia ixx="0.0012" ixy="0.0" ixz="0.00003" iyy="0.0015" iyz="0.0" izz="0.0011"/>
    </inertial>
  </link>
  <link name="roll_link">
    <inertial>
      <origin xyz="0.01 0.0 0.001" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.0002" ixy="0.00001" ixz="0.0" iyy="0.0004" iyz="0.0" izz="0.00035"/>
    </inertial>
  </link>
  <link name="camera">
    <inertial>
      <origin xyz="0.03 0.0 -0.002" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="0.00005" ixy="0.0" ixz="0.0" iyy="0.00008" iyz="0.0" izz="0.00008"/>
    </inertial>
  </link>
  <joint name="yaw" type="continuous">
    <parent link="mount"/>
    <child link="yaw_link"/>
    <origin xyz="0.02 -0.01 0.10" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.02" friction="0.01"/>
  </joint>
  <joint name="pitch" type="revolute">
    <parent link="yaw_link"/>
    <child link="pitch_link"/>
    <origin xyz="0 0 0.05" rpy="0 0 1.5707963267948966"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.5" upper="0.8" effort="2" velocity="10"/>
    <dynamics damping="0.01" friction="0.005"/>
  </joint>
  <joint name="roll" type="continuous">
    <parent link="pitch_link"/>
    <child link="roll_link"/>
    <origin xyz="0 0 0" rpy="3.141592653589793 0 0"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0.005" friction="0.002"/>
  </joint>
  <joint name="camera_mount" type="fixed">
    <parent link="roll_link"/>
    <child link="camera"/>
    <origin xyz="0.01 0 0" rpy="0 0 0"/>
  </joint>
</robot>
"""
#: Agreement of our accelerations with Pinocchio's [relative]: the two are exact
#: rigid-body dynamics, so only rounding (and the quarter turn's cos(pi/2) = 6e-17) parts them.
PINOCCHIO_RTOL = 1e-9
GRAVITY = 9.81


@pytest.fixture(scope="module")
def urdf_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "cad_gimbal.urdf"
    path.write_text(URDF)
    return path


def _pinocchio_ddq(model, data, angles, dq, tau):
    """Pinocchio's accelerations at these joint angles (a continuous joint's configuration
    is [cos, sin]: reached by integrating the angles from the neutral configuration)."""
    return pin.aba(model, data, pin.integrate(model, pin.neutral(model), angles), dq, tau)


def test_the_gimbal_of_a_urdf_has_pinocchios_dynamics(urdf_file, tmp_path):
    out = tmp_path / "g.toml"
    assert main(["gimbal", "--from-urdf", str(urdf_file), "--out", str(out)]) == 0
    description = read_gimbal_file(out)
    assert [(j.name, j.axis) for j in description.joints] == \
        [("yaw", "-z"), ("pitch", "-y"), ("roll", "x")]
    model = gimbal_model(out)
    dynamics = model.function("dynamics")
    bodies = model.body_parameters()

    reference = pin.buildModelFromUrdf(str(urdf_file))
    reference.gravity.linear = np.array([0.0, 0.0, -GRAVITY])   # z up: gravity down
    data = reference.createData()
    names = [reference.names[i] for i in range(1, reference.njoints)]   # base outward
    assert names == ["yaw", "pitch", "roll"]
    friction = {j.name: (j.viscous, j.coulomb) for j in description.joints}
    rng = np.random.default_rng(20261223)
    for _ in range(20):
        q_base_out = rng.uniform(-np.pi, np.pi, 3)
        dq_base_out = rng.uniform(-3.0, 3.0, 3)
        tau_base_out = rng.uniform(-0.3, 0.3, 3)
        damping = np.array([friction[n][0] * dq_base_out[k] + friction[n][1]
                            * np.sign(dq_base_out[k]) for k, n in enumerate(names)])
        expected = _pinocchio_ddq(reference, data, q_base_out, dq_base_out,
                                  tau_base_out - damping)
        ours = np.array(dynamics(q=q_base_out[::-1], dq=dq_base_out[::-1], w=np.zeros(3),
                                 dw=np.zeros(3), specific_force=[0.0, 0.0, -GRAVITY],
                                 tau=tau_base_out[::-1], **bodies)["ddq"]).ravel()[::-1]
        np.testing.assert_allclose(ours, expected, rtol=PINOCCHIO_RTOL,
                                   atol=PINOCCHIO_RTOL * np.max(np.abs(expected)))


def test_a_gimbal_file_written_as_urdf_reads_back_the_same(tmp_path, capsys):
    for preset in ("paper-imbalanced", "pan-tilt"):
        urdf = tmp_path / f"{preset}.urdf"
        assert main(["gimbal", "--to-urdf", preset, "--out", str(urdf)]) == 0
        back = gimbal_from_urdf(urdf)
        original = gimbal_model(preset).description
        assert [j.to_dict() for j in back.joints] == [j.to_dict() for j in original.joints]
        # Pinocchio flies the written URDF as the gimbal's own dynamics.
        reference = pin.buildModelFromUrdf(str(urdf))
        reference.gravity.linear = np.array([0.0, 0.0, -original.gravity])
        data = reference.createData()
        dynamics = gimbal_model(preset).function("dynamics")
        q, dq = np.array([0.3, -0.4, 0.2])[:original.n_joints], np.zeros(original.n_joints)
        tau = np.full(original.n_joints, 0.01)
        expected = _pinocchio_ddq(reference, data, q, dq, tau)
        ours = np.array(dynamics(q=q[::-1], dq=dq, w=np.zeros(3), dw=np.zeros(3),
                                 specific_force=[0.0, 0.0, -original.gravity], tau=tau[::-1],
                                 **gimbal_model(preset).body_parameters())["ddq"]).ravel()[::-1]
        np.testing.assert_allclose(ours, expected, rtol=PINOCCHIO_RTOL, atol=1e-12)
    assert urdf_from_gimbal(original, up="-z") != urdf_from_gimbal(original)


@pytest.mark.parametrize("change, problem", [
    (('<origin xyz="0 0 0" rpy="3.14', '<origin xyz="0 0 0.01" rpy="3.14'),
     "do not meet in one point"),
    (('type="revolute"', 'type="prismatic"'), "is prismatic"),
    (('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0.2"/>'), "not along x, y or z"),
    (("<robot", '<!DOCTYPE r [<!ENTITY a "b">]><robot'), "DOCTYPE"),
    (("</robot>", ""), "not valid XML"),
])
def test_a_urdf_the_gimbal_model_cannot_hold_is_one_line(change, problem, tmp_path, capsys):
    path = tmp_path / "bad.urdf"
    path.write_text(URDF.replace(*change))
    assert main(["gimbal", "--from-urdf", str(path), "--out", str(tmp_path / "g.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("isp: error:") and problem in err[0]
    assert not (tmp_path / "g.toml").exists()


def test_a_branching_urdf_needs_its_chain(urdf_file, tmp_path):
    text = URDF.replace("</robot>", """  <link name="counterweight"/>
  <joint name="spare" type="continuous">
    <parent link="yaw_link"/><child link="counterweight"/><axis xyz="0 0 1"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>
</robot>""")
    path = tmp_path / "branching.urdf"
    path.write_text(text)
    with pytest.raises(UserError, match="branches at link 'yaw_link'"):
        gimbal_from_urdf(path)
    chosen = gimbal_from_urdf(path, chain=["mount", "yaw_link", "pitch_link", "roll_link"])
    assert chosen.n_joints == 3
