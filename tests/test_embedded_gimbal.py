"""`isp embed --gimbal G [--config FILE]` and the embedded API around it: the files written
byte for byte, a config's defaults, a gimbal file derived once into the cache, the
freshness of the presets' files, and bad input answered in one line."""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_embedded import PRECISIONS, STRICT, UNSEEN_GIMBAL, _replay

from isp_codegen.board import embedded
from isp_codegen.cli import main
from isp_codegen.config import load_config
from isp_codegen.derive.embedded import (
    PAPER_GIMBAL,
    EmbeddedGimbal,
    diff_gimbal_embedded,
    gimbal_defaults_note,
)
from isp_codegen.gimbal.gimbal_file import preset_names
from isp_codegen.gimbal.gimbal_model import gimbal_model

#: The replay of a config's C against the twin on the same config: as test_embedded's
#: DOUBLE_TORQUE_RTOL, a few ulps of the peak torque, with margin.
DOUBLE_TORQUE_RTOL = 1e-12


@pytest.fixture(scope="module")
def unseen_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("gimbal") / "tilt-pan.toml"
    path.write_text(UNSEEN_GIMBAL)
    return path


@pytest.mark.parametrize("gimbal", preset_names())
def test_embed_writes_the_gimbals_generated_files_byte_for_byte(gimbal, tmp_path):
    for controller in embedded.CONTROLLERS:
        out = tmp_path / controller
        assert main(["embed", "--controller", controller, "--gimbal", gimbal,
                     "--out", str(out)]) == 0
        sources = embedded.source_files(controller, gimbal)
        assert sources[0].parent == embedded.embedded_folder(gimbal)
        assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in sources)
        for source in sources:
            assert (out / source.name).read_bytes() == source.read_bytes()


def test_embed_defaults_to_the_paper_preset(tmp_path):
    assert main(["embed", "--controller", "pid", "--out", str(tmp_path)]) == 0
    preset = embedded.source_files("pid", "paper")
    assert (tmp_path / "isp_pid.c").read_bytes() == preset[1].read_bytes()
    assert embedded.source_files("pid") == preset


@pytest.mark.parametrize("gimbal", preset_names())
def test_the_run_times_defaults_are_written_as_the_derivation_writes_them(gimbal):
    """Rewriting default_params with the gimbal's own default gains changes no byte: what
    `isp embed --config` writes is formatted as `make derive` formats it."""
    model = gimbal_model(gimbal)
    defaults = model.law_defaults()
    note = gimbal_defaults_note(model.description.to_dict())
    for controller in embedded.CONTROLLERS:
        text = embedded.source_files(controller, model)[1].read_text()
        fields = embedded.manifest(controller, model)["params"]
        values = embedded.parameter_values(controller, defaults[controller], 1e-4,
                                           gimbal=model)
        assert embedded.with_defaults(text, controller, fields, values, note) == text
        values["sample_time"] = np.asarray(2e-4)
        assert embedded.with_defaults(text, controller, fields, values, note) != text


def test_embed_with_a_config_writes_its_gains_sample_period_and_torque_limit(tmp_path):
    """The config's [pid] for the pan-tilt's two joints, T_s = 1 / [hardware] sample_rate
    and the torque limit (inf: 0, none) become default_params; the C then flies as the
    twin of that config."""
    config_path = tmp_path / "board.toml"
    config_path.write_text("[pid]\nkp = [1.5, 2.5]\n[hardware]\nsample_rate = 5000.0\n"
                           "[simulation]\ntorque_limit = [0.004, inf]\n")
    out = tmp_path / "board"
    assert main(["embed", "--controller", "pid", "--gimbal", "pan-tilt", "--config",
                 str(config_path), "--out", str(out)]) == 0
    header, source = (out / "isp_pid.h").read_text(), (out / "isp_pid.c").read_text()
    assert header == embedded.source_files("pid", "pan-tilt")[0].read_text()
    assert "p->sample_time = ISP_R(0.0002);" in source
    assert "p->kp[0] = ISP_R(1.5);" in source and "p->kp[1] = ISP_R(2.5);" in source
    assert "p->torque_limit[0] = ISP_R(0.004);" in source
    assert "p->torque_limit[1] = ISP_R(0.0);" in source
    # The note is wrapped at 88 columns, a long path at its hyphens (pytest-xdist's
    # workers' folders are longer): read it with the comment's line breaks taken out.
    assert str(config_path) in re.sub(r"\n   \* ", "", source)
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not available")
    for flags in PRECISIONS.values():
        subprocess.run([gcc, *STRICT, *flags, "-c", str(out / "isp_pid.c"), "-o",
                        str(tmp_path / "pid.o")], check=True, capture_output=True)
    model = gimbal_model("pan-tilt")
    config = load_config(config_path, gimbal=model)
    twin = embedded.DiscreteController("pid", config.pid, 2e-4, config.simulation.torque_limit,
                                       gimbal=model)
    rng = np.random.default_rng(21)
    inputs = np.hstack([rng.uniform(-0.3, 0.3, (50, 2)), rng.uniform(-1, 1, (50, 2)),
                        rng.uniform(-0.5, 0.5, (50, 3))])
    tau = np.array([twin.step(row[:2], row[2:4], row[4:]) for row in inputs])
    assert np.any(np.abs(tau[:, 0]) == 0.004)  # the limit binds on the tilt joint
    replayed = _replay("pid", "double", inputs, tmp_path, out, 2e-4)
    np.testing.assert_allclose(replayed[:, :2], tau, rtol=0,
                               atol=DOUBLE_TORQUE_RTOL * np.max(np.abs(tau)))


def test_a_gimbal_file_is_derived_once_into_the_cache(unseen_file, tmp_path, monkeypatch, capsys):
    """First use derives (one line on stderr), the next reads the cache; the header names
    the file's joints in state order (from the camera inward: pan, tilt)."""
    monkeypatch.setenv("ISP_CODEGEN_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "board"
    assert main(["embed", "--controller", "afsmc", "--gimbal", str(unseen_file),
                 "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.count("deriving the embedded controllers of the gimbal 'tilt-pan'") == 1
    folder = embedded.embedded_folder(unseen_file)
    assert folder.is_relative_to(tmp_path / "cache")
    assert "deriving" not in capsys.readouterr().err
    header = (out / "isp_afsmc.h").read_text()
    assert "#define ISP_AFSMC_JOINT_PAN  0" in header
    assert "#define ISP_AFSMC_JOINT_TILT 1" in header
    assert re.search(r"q\[1\] tilt\s+about -y of the base B", header)
    assert (out / "isp_afsmc.c").read_bytes() == (folder / "isp_afsmc.c").read_bytes()
    assert main(["embed", "--controller", "pid", "--gimbal", str(unseen_file),
                 "--out", str(out)]) == 0
    assert "deriving" not in capsys.readouterr().err


def test_the_freshness_check_covers_the_presets_embedded_files(tmp_path):
    """`isp derive --check` regenerates each preset's embedded files: an edited copy
    differs, and the diff names the file."""
    model = gimbal_model("pan-tilt")
    desc = model.description.to_dict()
    defaults = embedded.law_defaults_fields(model)
    copy = tmp_path / "embedded"
    shutil.copytree(embedded.embedded_folder(model), copy)
    source = "isp_codegen/gimbals/pan-tilt.toml"
    assert diff_gimbal_embedded(desc, defaults, copy, source) == ""
    path = copy / "isp_pid.c"
    path.write_text(path.read_text().replace("p->kp[0] = ", "p->kp[0] = 2 * "))
    diff = diff_gimbal_embedded(desc, defaults, copy, source)
    assert "isp_pid.c" in diff and "p->kp[0] = 2 * " in diff


def test_the_paper_route_names_the_paper_presets_joints():
    assert EmbeddedGimbal.from_description(gimbal_model("paper").description.to_dict()) \
        == PAPER_GIMBAL
    assert embedded._manifest(embedded.embedded_dir())["gimbal"] == PAPER_GIMBAL.to_dict()


def test_parameters_of_another_gimbal_are_refused():
    paper = gimbal_model("paper").law_defaults()
    with pytest.raises(ValueError, match="kp: 3 values for the 2 joints"):
        embedded.parameter_values("pid", paper["pid"], 1e-4, gimbal="pan-tilt")
    with pytest.raises(TypeError, match="PidGains"):
        embedded.parameter_values("pid", paper["afsmc"], 1e-4)


@pytest.mark.parametrize("argv, problem", [
    (["--controller", "lqr"], "unknown controller 'lqr'"),
    (["--controller", "pid", "--gimbal", "no/such/gimbal.toml"], "no such gimbal file"),
    (["--controller", "pid", "--gimbal", "pan-tlit"], "neither a gimbal preset"),
])
def test_bad_input_is_one_line_and_exit_2(argv, problem, tmp_path, capsys):
    try:
        status = main(["embed", *argv, "--out", str(tmp_path / "out")])
    except SystemExit as exc:  # a usage error: argparse exits
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err
    assert err.startswith("isp: error:") and err.count("\n") == 1 and problem in err, err
    assert not (tmp_path / "out").exists()


def test_joints_that_differ_only_in_case_are_refused(unseen_file, tmp_path, capsys):
    """Their macros ISP_<CTRL>_JOINT_<NAME> would be one: refused in one line."""
    path = tmp_path / "cases.toml"
    path.write_text(unseen_file.read_text().replace('name = "pan"', 'name = "Tilt"'))
    assert main(["embed", "--controller", "pid", "--gimbal", str(path), "--out",
                 str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[-1].startswith("isp: error:") and "differ only in case" in err[-1]
    assert "Traceback" not in "".join(err) and not (tmp_path / "out").exists()


def test_embed_rejects_bad_output(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["embed", "--controller", "afsmc", "--out", str(blocker)]) == 2
    assert main(["embed", "--controller", "afsmc", "--out", str(tmp_path / "no" / "dir")]) == 2
    err = capsys.readouterr().err
    assert err.count("isp: error:") == 2 and "Traceback" not in err
    assert not (tmp_path / "no").exists()
