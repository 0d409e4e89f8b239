"""A user's gimbal file: derived on first use into the cache, and by `isp derive --gimbal`."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("sympy")
from isp_codegen import cli, model
from isp_codegen.gimbal.gimbal_file import read_gimbal_file
from isp_codegen.gimbal.gimbal_functions import cache_folder, publish

GIMBAL = """\
# A two-axis head for the cache tests.
name = "little-head"
stabilize = "direction"
los_axis = "x"
[[joint]]
name = "pan"
axis = "z"
inertia = [6e-4, 4e-4, 5e-4, 0.0, 0.0, 1e-5]
mass = 0.2
com = [0.0, 0.001, -0.01]
viscous = 0.002
coulomb = 0.002
[[joint]]
name = "tilt"
axis = "y"
inertia = [2e-4, 4e-4, 4e-4, 0.0, -4e-6, 0.0]
mass = 0.3
com = [0.0005, 0.0, 0.0002]
viscous = 0.002
coulomb = 0.002
"""
FILES = ["functions.json", "isp_gimbal.c", "isp_gimbal.h"]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("ISP_CODEGEN_CACHE", str(folder))
    return folder


@pytest.fixture
def gimbal_path(tmp_path):
    path = tmp_path / "head.toml"
    path.write_text(GIMBAL)
    return path


def test_first_use_derives_into_the_cache_and_says_so_once(cache, gimbal_path, capsys):
    f = model.load("dynamics", gimbal=gimbal_path)
    err = capsys.readouterr().err
    folder = cache_folder(read_gimbal_file(gimbal_path))
    assert folder.parent == cache / "gimbals"
    assert err.count("\n") == 1 and err.startswith("isp: deriving the gimbal 'little-head'")
    assert str(folder) in err
    assert sorted(p.name for p in folder.iterdir()) == FILES
    assert list(f.name_out()) == ["ddq"]
    # Every later use, of any function and by str or Path, reads the cache silently.
    model.load("los_rates", gimbal=str(gimbal_path))
    model.load("mass_matrix", gimbal=gimbal_path)
    assert capsys.readouterr().err == ""
    assert [p.name for p in (cache / "gimbals").iterdir()] == [folder.name]  # no leftovers


def test_cache_key_follows_the_content_not_the_path(cache, gimbal_path, tmp_path):
    copy = tmp_path / "elsewhere" / "same.toml"
    copy.parent.mkdir()
    shutil.copy(gimbal_path, copy)
    key = cache_folder(read_gimbal_file(gimbal_path))
    assert cache_folder(read_gimbal_file(copy)) == key
    gimbal_path.write_text(GIMBAL.replace("mass = 0.3", "mass = 0.35"))
    assert cache_folder(read_gimbal_file(gimbal_path)) != key


def test_a_changed_file_is_derived_again(cache, gimbal_path, capsys):
    x = {"q": [0.2, -0.1], "dq": [0.0, 0.0], "w": np.zeros(3), "dw": np.zeros(3),
         "specific_force": [0.0, 0.0, -9.81], "tau": [0.0, 0.0]}
    before = read_gimbal_file(gimbal_path).parameters()
    h_before = model.load("generalized_forces", gimbal=gimbal_path)(**x, **before)["h"]
    gimbal_path.write_text(GIMBAL.replace("com = [0.0005, 0.0, 0.0002]", "com = [0.005, 0.0, 0.0]"))
    after = read_gimbal_file(gimbal_path).parameters()
    h_after = model.load("generalized_forces", gimbal=gimbal_path)(**x, **after)["h"]
    assert capsys.readouterr().err.count("isp: deriving") == 2
    assert abs(float(h_after[0]) - float(h_before[0])) > 1e-3  # the heavier nose is felt


def test_publish_keeps_the_copy_that_arrived_first(tmp_path):
    """Two first uses race: the second rename finds the folder there and uses it."""
    first, second, folder = tmp_path / "a", tmp_path / "b", tmp_path / "key"
    for staging, text in ((first, "first"), (second, "second")):
        staging.mkdir()
        (staging / "functions.json").write_text(text)
    publish(first, folder)
    publish(second, folder)
    assert (folder / "functions.json").read_text() == "first"
    assert not first.exists()


def test_publish_reports_other_failures(tmp_path):
    staging = tmp_path / "staging"
    staging.mkdir()
    with pytest.raises(OSError):
        publish(staging, tmp_path / "no" / "such" / "parent")


@pytest.mark.slow
def test_concurrent_first_uses_share_one_folder(cache, gimbal_path):
    code = ("import sys; from isp_codegen import model; "
            f"model.load('dynamics', gimbal={str(gimbal_path)!r}); print('ok')")
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], results
    assert all(out.strip() == "ok" for out, _ in results)
    entries = sorted(p.name for p in (cache / "gimbals").iterdir())
    assert entries == [cache_folder(read_gimbal_file(gimbal_path)).name]  # no staging left


def test_isp_derive_gimbal_out_writes_a_stamped_folder(gimbal_path, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["derive", "--gimbal", str(gimbal_path), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == FILES
    doc = json.loads((out / "functions.json").read_text())
    assert doc["state"] == ["tilt", "pan"]
    assert doc["gimbal"]["name"] == "little-head"
    banner = " ".join(doc["banner"])
    assert str(gimbal_path) in banner and "Do not edit" in banner and "SymPy" in banner
    assert (out / "isp_gimbal.c").read_text().startswith("/*\n * Generated by `isp derive`")
    capsys.readouterr()
    assert cli.main(["derive", "--gimbal", str(gimbal_path), "--out", str(out), "--check"]) == 0
    gimbal_path.write_text(GIMBAL.replace("viscous = 0.002", "viscous = 0.003", 1))
    assert cli.main(["derive", "--gimbal", str(gimbal_path), "--out", str(out), "--check"]) == 1
    assert "stale" in capsys.readouterr().err


def test_isp_derive_gimbal_without_out_fills_the_cache(cache, gimbal_path, capsys):
    assert cli.main(["derive", "--gimbal", str(gimbal_path)]) == 0
    folder = cache_folder(read_gimbal_file(gimbal_path))
    assert capsys.readouterr().out.strip() == str(folder)
    model.load("dynamics", gimbal=gimbal_path)
    assert capsys.readouterr().err == ""  # already derived


def test_isp_derive_out_must_be_a_folder(gimbal_path, tmp_path, capsys):
    target = tmp_path / "a-file"
    target.write_text("")
    assert cli.main(["derive", "--gimbal", str(gimbal_path), "--out", str(target)]) == 2
    assert capsys.readouterr().err.startswith("isp: error: ")


def test_presets_load_without_sympy():
    code = ("import sys; from isp_codegen import model; "
            "[model.load(f, gimbal=g) for f in ('dynamics', 'los_rates') "
            "for g in ('paper', 'pan-tilt', 'yaw-roll-pitch', 'paper-imbalanced')]; "
            "assert 'sympy' not in sys.modules, 'sympy imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_unknown_function_of_a_gimbal_names_the_known_ones():
    with pytest.raises(KeyError, match="generalized_forces"):
        model.load("generalized_torques", gimbal="pan-tilt")
