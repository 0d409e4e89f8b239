"""Gimbal files: the presets, reading and validating, and bad files through the CLI."""
from __future__ import annotations

import hashlib
import subprocess
import sys

import numpy as np
import pytest

from isp_codegen import cli, model
from isp_codegen.errors import UserError
from isp_codegen.gimbal.gimbal_file import (
    PRESET_DIR,
    load_gimbal,
    parse_gimbal,
    preset_names,
    read_gimbal_file,
    read_preset,
)
from isp_codegen.params import PAPER_COULOMB, PAPER_INERTIA, PAPER_VISCOUS

PRESETS = ("paper", "paper-imbalanced", "pan-tilt", "yaw-roll-pitch")

GOOD = """\
name = "test-gimbal"
stabilize = "attitude"
los_axis = "x"
gravity = 9.81

[[joint]]
name = "yaw"
axis = "z"
inertia = [6.55e-3, 1.46e-3, 5.46e-3, 0.0, 0.0, 0.0]
mass = 0.5
com = [0.0, 0.0, -0.01]
viscous = 0.01
coulomb = 0.01

[[joint]]
name = "pitch"
axis = "y"
inertia = [4.98e-3, 2.02e-3, 3.46e-3, 0.0, 0.0, 0.0]
viscous = 0.01
coulomb = 0.01

[[joint]]
name = "roll"
axis = "x"
inertia = [4e-4, 2.53e-4, 2.53e-4, 0.0, 0.0, 0.0]
viscous = 0.01
coulomb = 0.01
"""

TWO_JOINTS = """\
stabilize = "direction"
[[joint]]
name = "pan"
axis = "z"
inertia = [6e-4, 4e-4, 5e-4, 0.0, 0.0, 0.0]
[[joint]]
name = "tilt"
axis = "y"
inertia = [2e-4, 4e-4, 4e-4, 0.0, 0.0, 0.0]
"""


def test_every_preset_is_listed_and_valid():
    assert set(preset_names()) == set(PRESETS)
    assert preset_names()[0] == "paper"  # the default comes first
    for name in PRESETS:
        gimbal = read_preset(name)
        assert gimbal.name == name
        assert gimbal.description
        assert len(gimbal.joints) == {"attitude": 3, "direction": 2}[gimbal.stabilize]


def test_each_preset_file_says_where_its_numbers_come_from():
    for name in PRESETS:
        text = (PRESET_DIR / f"{name}.toml").read_text()
        head = [line for line in text.splitlines()[:5] if line.startswith("#")]
        assert len(head) >= 3, f"{name}.toml opens without a comment on its sources"


def test_paper_preset_carries_table_2_exactly():
    gimbal = read_preset("paper")
    assert [j.name for j in gimbal.joints] == ["yaw", "pitch", "roll"]
    assert [j.axis for j in gimbal.joints] == ["z", "y", "x"]
    assert gimbal.state_names == ("roll", "pitch", "yaw")  # q = [roll, pitch, yaw]
    assert (gimbal.stabilize, gimbal.los_axis) == ("attitude", "x")
    p = gimbal.parameters()
    # body_inertia is 6 per joint in state order; the paper's inertia is 3 per gimbal.
    diagonal = p["body_inertia"].reshape(3, 6)
    assert diagonal[:, :3].ravel().tolist() == list(PAPER_INERTIA)
    assert np.all(diagonal[:, 3:] == 0)
    assert p["viscous"].tolist() == list(PAPER_VISCOUS)
    assert p["coulomb"].tolist() == list(PAPER_COULOMB)
    assert np.all(p["mass"] == 0) and np.all(p["com"] == 0)


def test_paper_imbalanced_differs_from_paper_by_a_few_gram_centimetres():
    paper, imbalanced = read_preset("paper"), read_preset("paper-imbalanced")
    a, b = paper.parameters(), imbalanced.parameters()
    np.testing.assert_array_equal(a["body_inertia"], b["body_inertia"])
    first_moment = b["mass"][:, None] * b["com"].reshape(3, 3)  # [kg m]
    g_cm = np.abs(first_moment) / 1e-5                            # 1 g cm = 1e-5 kg m
    assert np.all(g_cm.max(axis=1) >= 1) and np.all(g_cm <= 10)


def test_parameters_follow_the_state_order():
    gimbal = parse_gimbal(GOOD.encode(), "good.toml")
    assert gimbal.state_names == ("roll", "pitch", "yaw")
    p = gimbal.parameters()
    assert p["body_inertia"][:3].tolist() == [4e-4, 2.53e-4, 2.53e-4]   # roll first
    assert p["mass"].tolist() == [0.0, 0.0, 0.5]                         # yaw last
    assert p["com"][6:].tolist() == [0.0, 0.0, -0.01]
    np.testing.assert_array_equal(gimbal.specific_force_at_rest(), [0.0, 0.0, -9.81])


def test_defaults_and_content_hash(tmp_path):
    path = tmp_path / "two.toml"
    path.write_text(TWO_JOINTS)
    gimbal = read_gimbal_file(path)
    assert gimbal.name == "two"            # the file's stem
    assert gimbal.los_axis == "x" and gimbal.gravity == 9.81
    assert gimbal.parameters()["mass"].tolist() == [0.0, 0.0]
    assert gimbal.content_hash == hashlib.sha256(path.read_bytes()).hexdigest()
    # The description survives a round trip through plain data.
    again = parse_gimbal(path.read_bytes(), str(path))
    assert again.to_dict() == gimbal.to_dict()
    assert load_gimbal(str(path)) == gimbal


def test_products_of_inertia_are_the_tensors_own_entries():
    text = GOOD.replace("[4e-4, 2.53e-4, 2.53e-4, 0.0, 0.0, 0.0]",
                        "[4e-4, 2.53e-4, 2.53e-4, 1e-5, -2e-5, 3e-5]")
    roll = parse_gimbal(text.encode(), "good.toml").joints[2]
    tensor = roll.inertia_tensor()
    assert tensor[0, 1] == tensor[1, 0] == 1e-5     # Ixy
    assert tensor[0, 2] == tensor[2, 0] == -2e-5    # Ixz
    assert tensor[1, 2] == tensor[2, 1] == 3e-5     # Iyz


def test_isp_gimbals_lists_each_preset_on_one_line(capsys):
    assert cli.main(["gimbals"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(PRESETS)
    for line, name in zip(lines, preset_names()):
        assert line.split()[0] == name
        assert read_preset(name).chain_text() in line


# --- Bad files -------------------------------------------------------------------------

def _edit(old: str, new: str, text: str = GOOD) -> str:
    assert old in text
    return text.replace(old, new, 1)


ROLL_INERTIA = "inertia = [4e-4, 2.53e-4, 2.53e-4, 0.0, 0.0, 0.0]"
BAD_FILES = {
    # case: (file text, words the one error line must hold: the key and the problem)
    "unknown axis": (_edit('axis = "y"', 'axis = "w"'), ["joint[1] (pitch).axis", "unknown axis"]),
    "not positive definite": (
        _edit(ROLL_INERTIA, "inertia = [4e-4, 2.53e-4, 2.53e-4, 5e-4, 0.0, 0.0]"),
        ["joint[2] (roll).inertia", "not positive definite"]),
    "zero moment": (_edit(ROLL_INERTIA, "inertia = [4e-4, 2.53e-4, 0.0, 0.0, 0.0, 0.0]"),
                    ["joint[2] (roll).inertia", "not positive definite"]),
    "triangle inequality": (_edit(ROLL_INERTIA, "inertia = [6e-4, 2.53e-4, 2.53e-4, 0.0, 0.0, 0.0]"),
                            ["joint[2] (roll).inertia", "triangle inequality"]),
    "negative mass": (_edit("mass = 0.5", "mass = -0.5"), ["joint[0] (yaw).mass", "negative"]),
    "joints not tables": (GOOD.split("[[joint]]")[0] + "joint = [1, 2]\n",
                          ["joint", "must be [[joint]] tables"]),
    "parallel axes": (_edit('axis = "y"', 'axis = "-z"'),
                      ["joint[1] (pitch).axis", "parallel to joint[0] (yaw)'s axis"]),
    "one joint": ('[[joint]]\nname = "yaw"\naxis = "z"\ninertia = [1e-3, 1e-3, 1e-3, 0, 0, 0]\n',
                  ["joint", "2 or 3 joints"]),
    "four joints": (GOOD + '[[joint]]\nname = "extra"\naxis = "y"\n'
                    'inertia = [1e-3, 1e-3, 1e-3, 0.0, 0.0, 0.0]\n', ["joint", "2 or 3 joints"]),
    "no joints": ('name = "empty"\n', ["joint", "missing"]),
    "unknown top-level key": ("colour = \"red\"\n" + GOOD, ["colour", "unknown key"]),
    "unknown joint key": (_edit('name = "pitch"', 'name = "pitch"\nmotor = "big"'),
                          ["joint[1].motor", "unknown key"]),
    "mass not a number": (_edit("mass = 0.5", 'mass = "heavy"'),
                          ["joint[0] (yaw).mass", "must be a number"]),
    "mass a boolean": (_edit("mass = 0.5", "mass = true"), ["joint[0] (yaw).mass", "number"]),
    "inertia not a list": (_edit(ROLL_INERTIA, "inertia = 4e-4"),
                           ["joint[2] (roll).inertia", "list of 6"]),
    "inertia too short": (_edit(ROLL_INERTIA, "inertia = [4e-4, 2.53e-4, 2.53e-4]"),
                          ["joint[2] (roll).inertia", "list of 6"]),
    "com not finite": (_edit("com = [0.0, 0.0, -0.01]", "com = [0.0, nan, -0.01]"),
                       ["joint[0] (yaw).com[1]", "finite"]),
    "name not a string": (_edit('name = "test-gimbal"', "name = 3"), ["name", "string"]),
    "joint name not an identifier": (_edit('name = "pitch"', 'name = "pitch arm"'),
                                     ["joint[1].name", "letters"]),
    "duplicate joint names": (_edit('name = "pitch"', 'name = "yaw"'), ["joint[1].name", "already"]),
    "missing axis": (_edit('name = "roll"\naxis = "x"\n', 'name = "roll"\n'),
                     ["joint[2] (roll).axis", "missing"]),
    "negative friction": (_edit("viscous = 0.01", "viscous = -0.01"),
                          ["joint[0] (yaw).viscous", "negative"]),
    "unknown stabilize": (_edit('stabilize = "attitude"', 'stabilize = "everything"'),
                          ["stabilize", "one of"]),
    "direction with three joints": (_edit('stabilize = "attitude"', 'stabilize = "direction"'),
                                    ["stabilize", "2 joints"]),
    "line of sight along the inner axis": (_edit('axis = "y"', 'axis = "x"', TWO_JOINTS)
                                           .replace('stabilize = "direction"',
                                                    'stabilize = "direction"\nlos_axis = "-x"'),
                                           ["los_axis", "innermost joint's axis"]),
    "unknown line-of-sight axis": (_edit('los_axis = "x"', 'los_axis = "forward"'),
                                   ["los_axis", "unknown axis"]),
    "negative gravity": (_edit("gravity = 9.81", "gravity = -9.81"), ["gravity", "negative"]),
    "not TOML": ("name = \n", ["not valid TOML"]),
}


def _run_cli(capsys, argv):
    rc = cli.main(argv)
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def _assert_one_error_line(err: str, words):
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("isp: error: "), err
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert "Traceback" not in err


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_gimbal_file_is_one_error_line_and_exit_2(case, tmp_path, capsys):
    text, words = BAD_FILES[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out"
    rc, _, err = _run_cli(capsys, ["derive", "--gimbal", str(path), "--out", str(out)])
    assert rc == 2
    _assert_one_error_line(err, [str(path), *words])
    assert not out.exists()  # nothing written, not even an empty folder


def test_missing_and_non_utf8_files(tmp_path, capsys):
    missing = tmp_path / "nowhere.toml"
    rc, _, err = _run_cli(capsys, ["derive", "--gimbal", str(missing)])
    assert rc == 2
    _assert_one_error_line(err, [str(missing), "no such gimbal file"])
    latin1 = tmp_path / "latin1.toml"
    latin1.write_bytes(GOOD.replace("test-gimbal", "caméra").encode("latin-1"))
    rc, _, err = _run_cli(capsys, ["derive", "--gimbal", str(latin1)])
    assert rc == 2
    _assert_one_error_line(err, [str(latin1), "not UTF-8"])
    rc, _, err = _run_cli(capsys, ["derive", "--gimbal", "no-such-preset"])
    assert rc == 2
    _assert_one_error_line(err, ["no-such-preset", "neither a gimbal preset"])
    # A missing name that is not a .toml file is taken for a mistyped preset, whatever its
    # suffix (a .yaml sorts after .toml, a .json before it).
    for name in ("my-gimbal.yaml", "my-gimbal.json"):
        rc, _, err = _run_cli(capsys, ["derive", "--gimbal", name])
        assert rc == 2
        _assert_one_error_line(err, [name, "neither a gimbal preset"])


def test_bad_file_through_the_installed_command_has_no_traceback(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BAD_FILES["unknown axis"][0])
    proc = subprocess.run([sys.executable, "-m", "isp_codegen.cli", "derive", "--gimbal", str(path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    _assert_one_error_line(proc.stderr, [str(path), "unknown axis"])


def test_model_load_refuses_a_bad_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BAD_FILES["negative mass"][0])
    with pytest.raises(UserError, match="mass"):
        model.load("dynamics", gimbal=path)


def test_isp_gimbals_path_prints_each_presets_own_file(capsys):
    """`isp gimbals --path` adds each preset's TOML file in brackets: a file that exists
    and reads back as that preset (the same chain and content), not another preset's.
    Catches the flag ignored and the paths listed in another order."""
    assert cli.main(["gimbals", "--path"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(PRESETS)
    for line, name in zip(lines, preset_names()):
        assert line.endswith("]") and " [" in line
        path = line[line.rindex(" [") + 2:-1]
        assert path == str(PRESET_DIR / f"{name}.toml")
        described = read_gimbal_file(path)
        assert described.chain_text() == read_preset(name).chain_text()
        assert described.to_dict() == read_preset(name).to_dict()
