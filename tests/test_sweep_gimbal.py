"""`isp sweep` on any gimbal: sweep.gimbal, its joints' columns and panels, drawn bodies
(joint.<joint>.<field> keys) that reach the loop's p, impossible bodies, bad files."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from isp_codegen.cli import main
from isp_codegen.config import config_from_dict, default_config, tomllib
from isp_codegen.config_toml import default_toml
from isp_codegen.errors import UserError
from isp_codegen.gimbal.gimbal_file import PRESET_DIR
from isp_codegen.gimbal.gimbal_model import gimbal_model
from isp_codegen.studies.sweep import fly_task, load_sweep, plan, run_sweep, sweep_from_dict, tasks
from isp_codegen.studies.sweep_bodies import free_components

distributed = pytest.importorskip("distributed")

#: A row and `isp simulate` of a gimbal file holding its drawn bodies fly one loop:
#: the file is derived anew, but into the same expressions (the derivation keeps the
#: bodies symbolic) with the same structural zeros, so the same steps in the same
#: order; only the text round trip of the floats (repr, exact) lies between them.
REPRODUCE_RTOL = 1e-12

PAN_TILT = """
[sweep]
controllers = ["afsmc", "pid"]
motion = "boat"
duration = 0.3
runs = 2
seed = 3
gimbal = "pan-tilt"
[sweep.vary]
"joint.tilt.mass" = { relative_uniform = 0.3 }
"joint.tilt.com.0" = { uniform = [0.0, 0.003] }
"joint.tilt.com.1" = { uniform = [-0.001, 0.001] }    # zero in the file: freed in p
"joint.pan.inertia.2" = { relative_uniform = 0.1 }
"joint.tilt.coulomb" = { uniform = [0.002, 0.006] }
"afsmc.c.0" = { normal = [30.0, 2.0] }
"motion.boat.seed" = { integers = [0, 1000] }
"""

#: The pan-tilt preset's joints in state order (from the camera inward).
JOINTS = ("tilt", "pan")


def _write(folder: Path, text: str, name: str = "sweep.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def _sweep(text: str, folder: Path = Path(".")):
    return sweep_from_dict(tomllib.loads(text), folder)


def _table(folder: Path) -> list[dict[str, str]]:
    with (folder / "runs.csv").open() as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def client():
    """One local cluster of one worker process (the machine's cores are shared)."""
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
    with distributed.Client(cluster) as c:
        yield c
    cluster.close()


@pytest.fixture(scope="module")
def flown(tmp_path_factory, client):
    """The pan-tilt sweep, flown once."""
    folder = tmp_path_factory.mktemp("sweep_gimbal")
    path = _write(folder, PAN_TILT)
    outcome = run_sweep(load_sweep(path), folder / "out", client=client)
    return path, folder / "out", outcome


# --- the columns, the summary, the figure ---------------------------------------------------

def test_the_columns_summary_and_figure_follow_the_gimbals_joints(flown):
    _, out, outcome = flown
    assert outcome.done == outcome.total == 4 and outcome.failed == 0
    rows = _table(out)
    columns = list(rows[0])
    for joint in JOINTS:
        for metric in ("mae", "rmse", "max_abs", "torque_rms"):
            assert f"{metric}_{joint}" in columns
    assert not any(c.endswith(("_roll", "_pitch", "_yaw")) for c in columns)
    for key in ("joint.tilt.mass", "joint.tilt.com.0", "joint.tilt.com.1",
                "joint.pan.inertia.2", "joint.tilt.coulomb", "afsmc.c.0", "motion.boat.seed"):
        assert key in columns
    assert all(r["status"] == "ok" and float(r["mae_pan"]) > 0 for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["gimbal"]["name"] == "pan-tilt"
    assert summary["gimbal"]["joints"] == list(JOINTS)
    metrics = summary["controllers"]["pid"]["metrics"]
    assert set(metrics) == {f"{m}_{j}" for m in ("mae", "rmse", "max_abs", "torque_rms")
                            for j in JOINTS} | {"pointing_mean", "pointing_rms", "pointing_max"}
    maes = [float(r["mae_tilt"]) for r in rows if r["controller"] == "pid"]
    assert metrics["mae_tilt"]["max"] == max(maes) and metrics["mae_tilt"]["n"] == 2
    sweep_json = json.loads((out / "sweep.json").read_text())
    assert sweep_json["gimbal"] == "pan-tilt" and len(sweep_json["gimbal_sha256"]) == 64


def test_the_figure_has_one_panel_per_joint(flown, monkeypatch):
    import isp_codegen.results.plots as plots
    from isp_codegen.studies.sweep import plot_mae

    path, out, _ = flown
    saved = {}

    def keep(fig, where):   # the figure itself, instead of its file
        saved["fig"] = fig
        return where

    monkeypatch.setattr(plots, "_save", keep)
    records = [{k: (float(v) if k.startswith("mae_") else v) for k, v in r.items()}
               for r in _table(out)]
    plot_mae(load_sweep(path), records, out / "again.png")
    titles = [ax.get_title() for ax in saved["fig"].axes]
    assert [t.split(":")[0] for t in titles] == list(JOINTS)
    assert "pan-tilt" in saved["fig"].get_suptitle()


def test_the_draws_are_the_gimbals_bodies_and_within_their_bounds():
    sweep = _sweep(PAN_TILT.replace("runs = 2", "runs = 50"))
    nominal = gimbal_model("pan-tilt").description
    tilt = next(j for j in nominal.joints if j.name == "tilt")
    pan = next(j for j in nominal.joints if j.name == "pan")
    drawn = [t.joints["joint"] for t in tasks(sweep) if t.run.controller == "pid"]
    mass = np.array([d["tilt"]["mass"] for d in drawn])
    assert np.all(np.abs(mass / tilt.mass - 1) <= 0.3) and np.std(mass) > 0
    izz = np.array([d["pan"]["inertia"][2] for d in drawn])
    assert np.all(np.abs(izz / pan.inertia[2] - 1) <= 0.1) and np.std(izz) > 0
    for d in drawn:   # what no key varies is the file's
        assert d["pan"]["inertia"][:2] == list(pan.inertia[:2])
        assert d["tilt"]["com"][2] == tilt.com[2] and d["pan"]["mass"] == pan.mass
    # Common random numbers: each controller of a draw flies the same body.
    by_draw = {}
    for t in tasks(sweep):
        by_draw.setdefault(t.run.draw, []).append(t.joints)
    assert all(a == b for a, b in by_draw.values())


# --- the bodies reach the loop's p ----------------------------------------------------------

def test_varied_components_are_freed_and_one_loop_flies_every_draw():
    from isp_codegen.loop import loops

    sweep = _sweep(PAN_TILT.replace("duration = 0.3", "duration = 0.02"))
    free = free_components(gimbal_model("pan-tilt").description,
                           ["joint.tilt.com.1", "joint.pan.inertia", "afsmc.c.0"])
    # State order: tilt is joint 0, pan joint 1.
    assert free["com"] == [False, True, False, False, False, False]
    assert free["body_inertia"] == [False] * 6 + [True] * 6
    assert free["mass"] == [False, False]
    model = sweep.model
    assert model.key == gimbal_model("pan-tilt").key          # the configs of pan-tilt
    assert model.loop_key != model.key                        # a loop of its own
    before = set(loops._LOOPS)
    rows = [fly_task(t)[0] for t in tasks(sweep) if t.run.controller == "pid"]
    added = set(loops._LOOPS) - before
    assert len(added) <= 1 and all(key[-1] == model.loop_key for key in added)
    loop = loops.closed_loop("pid", "full", False, model)
    assert loop.structure["com"].tolist() == [True, True, True, False, False, True]
    # The file's own loop cannot fly a tilt body off its y axis; the sweep's can.
    from isp_codegen.loop.run_spec import loop_options

    config = default_config(model)
    drawn = {**model.body_parameters(), "com": [5e-4, 1e-3, 2e-4, 0.0, 0.0, -0.015]}
    own = loops.closed_loop("pid", "full", False, gimbal_model("pan-tilt"))
    with pytest.raises(ValueError, match="structural zeros"):
        own.parameter_vector(drawn, config.pid, loop_options(config))
    p = loop.parameter_vector(drawn, config.pid, loop_options(config))
    assert loop.params.split(p)["com"].tolist() == drawn["com"]
    assert all(r["status"] == "ok" for r in rows)
    assert rows[0]["mae_tilt"] != rows[1]["mae_tilt"]


def test_a_runs_own_bodies_must_be_a_gimbals_and_sized_like_its_file():
    from isp_codegen.loop.run_spec import RunSpec

    model = gimbal_model("pan-tilt")
    config = default_config(model)
    bodies = model.body_parameters()
    spec = RunSpec.build("pid", config, duration=0.01, gimbal=model,
                         bodies={**bodies, "mass": [0.4, 0.3]})
    assert spec.bodies["mass"].tolist() == [0.4, 0.3]
    own = RunSpec.build("pid", config, duration=0.01, gimbal=model).bodies
    assert own.keys() == bodies.keys()      # without bodies of its own: the file's
    for name, value in bodies.items():
        np.testing.assert_array_equal(own[name], value)
    with pytest.raises(ValueError, match="mass.. needs 2 values"):
        RunSpec.build("pid", config, duration=0.01, gimbal=model, bodies={**bodies, "mass": [1.0]})
    with pytest.raises(ValueError, match="bodies needs"):
        RunSpec.build("pid", config, duration=0.01, gimbal=model, bodies={"mass": [1.0, 1.0]})
    with pytest.raises(ValueError, match="needs 18 values"):   # the paper preset's 3 joints
        RunSpec.build("pid", duration=0.01, bodies=bodies)


def _hand_gimbal_file(row: dict[str, str], path: Path) -> Path:
    """The pan-tilt preset with the row's drawn values typed in, as a user would."""
    data = tomllib.loads((PRESET_DIR / "pan-tilt.toml").read_text())
    joints = {j["name"]: j for j in data["joint"]}
    for key, text in row.items():
        if not key.startswith("joint."):
            continue
        _, joint, name, *index = key.split(".")
        if index:
            joints[joint][name][int(index[0])] = float(text)
        else:
            joints[joint][name] = float(text)

    def toml(value) -> str:
        if isinstance(value, list):
            return "[" + ", ".join(repr(float(v)) for v in value) + "]"
        return json.dumps(value) if isinstance(value, str) else repr(value)

    lines = [f"{k} = {toml(v)}" for k, v in data.items() if k != "joint"]
    for joint in data["joint"]:
        lines += ["[[joint]]"] + [f"{k} = {toml(v)}" for k, v in joint.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def _simulate_mae(tmp_path: Path, gimbal: Path, config: Path, row: dict[str, str],
                  duration: float, capsys) -> np.ndarray:
    npz = tmp_path / f"row{row['run']}.npz"
    assert main(["simulate", "--gimbal", str(gimbal), "--controller", row["controller"],
                 "--motion", "boat", "--duration", repr(duration), "--config", str(config),
                 "--out", str(npz)]) == 0
    capsys.readouterr()
    return np.mean(np.abs(np.load(npz)["e"]), axis=0)


def test_rows_reproduce_with_isp_simulate_of_their_values_set_by_hand(flown, tmp_path, capsys):
    path, out, _ = flown
    sweep = load_sweep(path)
    for row in _table(out)[1:3]:          # one pid row, one afsmc row
        gimbal = _hand_gimbal_file(row, tmp_path / f"gimbal{row['run']}.toml")
        config = default_config(gimbal_model("pan-tilt")).to_dict()
        config.pop("gimbal")
        config["afsmc"]["c"][0] = float(row["afsmc.c.0"])
        config["motion"]["boat"]["seed"] = int(row["motion.boat.seed"])
        config_path = tmp_path / f"config{row['run']}.toml"
        config_path.write_text(default_toml(config_from_dict(config, gimbal=gimbal_model(
            "pan-tilt")), gimbal_model("pan-tilt")))
        mae = _simulate_mae(tmp_path, gimbal, config_path, row, sweep.duration, capsys)
        np.testing.assert_allclose(mae, [float(row[f"mae_{j}"]) for j in JOINTS],
                                   rtol=REPRODUCE_RTOL)


def test_config_of_and_gimbal_of_print_what_reproduces_a_row(flown, tmp_path, capsys):
    path, out, _ = flown
    row = _table(out)[3]
    assert main(["sweep", str(path), "--config-of", "3"]) == 0
    config_text = capsys.readouterr().out
    assert "--gimbal-of 3 > run3_gimbal.toml" in config_text
    assert "isp simulate --gimbal run3_gimbal.toml --controller pid --motion boat" in config_text
    assert main(["sweep", str(path), "--gimbal-of", "3"]) == 0
    gimbal = tmp_path / "run3_gimbal.toml"
    gimbal.write_text(capsys.readouterr().out)
    config = tmp_path / "run3.toml"
    config.write_text(config_text)
    mae = _simulate_mae(tmp_path, gimbal, config, row, load_sweep(path).duration, capsys)
    np.testing.assert_allclose(mae, [float(row[f"mae_{j}"]) for j in JOINTS],
                               rtol=REPRODUCE_RTOL)


def test_a_sweep_of_the_file_as_it_is_reproduces_with_the_preset(tmp_path, client, capsys):
    text = """
[sweep]
controllers = ["pid"]
motion = "boat"
duration = 0.2
runs = 2
seed = 1
gimbal = "pan-tilt"
[sweep.vary]
"pid.kp.1" = { relative_uniform = 0.2 }
"""
    path = _write(tmp_path, text)
    run_sweep(load_sweep(path), tmp_path / "out", client=client)
    row = _table(tmp_path / "out")[1]
    assert main(["sweep", str(path), "--config-of", "1"]) == 0
    config_text = capsys.readouterr().out
    assert "isp simulate --gimbal pan-tilt --controller pid" in config_text
    assert main(["sweep", str(path), "--gimbal-of", "1"]) == 2   # no body is varied
    assert capsys.readouterr().err.startswith("isp: error: --gimbal-of")
    config = tmp_path / "run1.toml"
    config.write_text(config_text)
    npz = tmp_path / "run1.npz"
    assert main(["simulate", "--gimbal", "pan-tilt", "--controller", "pid", "--motion", "boat",
                 "--duration", "0.2", "--config", str(config), "--out", str(npz)]) == 0
    mae = np.mean(np.abs(np.load(npz)["e"]), axis=0)
    np.testing.assert_allclose(mae, [float(row[f"mae_{j}"]) for j in JOINTS],
                               rtol=REPRODUCE_RTOL)


# --- the physics ----------------------------------------------------------------------------

def test_more_imbalance_on_a_moving_base_is_more_error(tmp_path, client):
    # The tilt body's centre of mass moved forward of the tilt axis: gravity, turning
    # with the boat's roll and pitch, loads the tilt joint m g c_x (0.35 kg, 9.81 m/s^2,
    # 0.5 mm: 1.7e-3 N m; 10 mm: 3.4e-2 N m) and the controllers must hold it.
    text = """
[sweep]
controllers = ["afsmc", "pid"]
motion = "boat"
duration = 0.5
runs = 1
seed = 1
gimbal = "pan-tilt"
[sweep.grid]
"joint.tilt.com.0" = [5e-4, 1e-2]
"joint.tilt.mass" = [0.35, 0.7]
"""
    run_sweep(load_sweep(_write(tmp_path, text)), tmp_path / "out", client=client)
    rows = _table(tmp_path / "out")
    assert all(r["status"] == "ok" for r in rows)
    for controller in ("afsmc", "pid"):
        mine = {(float(r["joint.tilt.com.0"]), float(r["joint.tilt.mass"])): r
                for r in rows if r["controller"] == controller}
        mae = {k: float(r["mae_tilt"]) for k, r in mine.items()}
        torque = {k: float(r["torque_rms_tilt"]) for k, r in mine.items()}
        for mass in (0.35, 0.7):   # further off the axis: more error, more torque
            assert mae[(1e-2, mass)] > mae[(5e-4, mass)], (controller, mass)
            assert torque[(1e-2, mass)] > torque[(5e-4, mass)], (controller, mass)
        assert mae[(1e-2, 0.7)] > mae[(1e-2, 0.35)], controller   # heavier: more error


def test_an_impossible_body_is_an_invalid_row_that_says_why(tmp_path, client):
    # The tilt body's Iyy + Izz = 7.94e-4 kg m^2: an Ixx above it breaks the triangle
    # inequality, one at or below 0 is not positive definite; a mass below 0 is refused.
    text = """
[sweep]
controllers = ["pid"]
motion = "boat"
duration = 0.02
runs = 16
seed = 2
gimbal = "pan-tilt"
[sweep.vary]
"joint.tilt.inertia.0" = { uniform = [-3e-4, 1.5e-3] }
"joint.pan.mass" = { normal = [0.3, 0.3] }
"""
    outcome = run_sweep(load_sweep(_write(tmp_path, text)), tmp_path / "out", client=client)
    rows = _table(tmp_path / "out")
    seen = set()
    for r in rows:
        ixx, mass = float(r["joint.tilt.inertia.0"]), float(r["joint.pan.mass"])
        # The file's order: the pan joint (the base's) is checked before the tilt joint.
        if mass < 0:
            expected = ("pan", "mass", "must not be negative")
        elif ixx <= 0:
            expected = ("tilt", "inertia", "not positive definite")
        elif ixx > 3.97e-4 + 3.97e-4:
            expected = ("tilt", "inertia", "triangle inequality")
        else:
            expected = None
        if expected is None:
            assert r["status"] == "ok" and r["message"] == "", r
        else:
            assert r["status"] == "invalid" and r["mae_tilt"] == "", r
            assert all(word in r["message"] for word in expected), (expected, r["message"])
        seen.add(expected)
    assert len(seen) == 4   # every case met (the seed is chosen so)
    assert outcome.failed == sum(r["status"] == "invalid" for r in rows)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["controllers"]["pid"]["invalid"] == outcome.failed


# --- bad sweep files ------------------------------------------------------------------------

@pytest.mark.parametrize("change,words", [
    (('gimbal = "pan-tilt"', 'gimbal = "no-such-gimbal"'), "neither a gimbal preset"),
    (('gimbal = "pan-tilt"', 'gimbal = "missing.toml"'), "no such gimbal file"),
    (('gimbal = "pan-tilt"', "gimbal = 3"), "sweep.gimbal must be"),
    (('"joint.tilt.mass"', '"joint.roll.mass"'), "no key 'roll' in joint (known: pan, tilt)"),
    (('"joint.tilt.mass"', '"joint.tilt.masses"'), "no key 'masses' in joint.tilt"),
    (('"joint.tilt.com.1"', '"joint.tilt.com.3"'), "index 3 is out of range"),
    (('"joint.pan.inertia.2"', '"joint.pan.inertia.6"'), "index 6 is out of range"),
    (('"joint.tilt.mass"', '"joint.tilt"'), "is a section"),
    (('"afsmc.c.0"', '"gimbal.inertia.0"'), "takes its bodies from its file"),
    (('gimbal = "pan-tilt"', ""), "name the gimbal in sweep.gimbal"),
    (('gimbal = "pan-tilt"', 'gimbal = "paper"'),
     "joint.tilt.mass: the paper's gimbal takes its bodies from the config's [gimbal]"),
    (('gimbal = "pan-tilt"', ""), "joint.tilt.mass: joint keys vary a gimbal file's bodies"),
    (('"afsmc.c.0"', '"afsmc.c.2"'), "index 2 is out of range"),   # two joints: c has 2
    (("[sweep.vary]", '[sweep.grid]\n"joint.pan.mass" = [0.3, -0.1]\n[sweep.vary]'),
     "grid point 1"),
])
def test_a_bad_sweep_file_is_refused_naming_the_key(change, words):
    with pytest.raises(UserError) as caught:
        _sweep(PAN_TILT.replace(*change))
    assert words in str(caught.value)   # literal words: the messages hold brackets


def test_a_bad_gimbal_in_a_sweep_is_one_error_line(tmp_path, capsys):
    path = _write(tmp_path, PAN_TILT.replace('"joint.tilt.mass"', '"joint.roll.mass"'))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("isp: error:") and err.count("\n") == 1 and "roll" in err
    assert not (tmp_path / "out").exists()


def test_a_gimbal_file_is_found_from_the_sweep_files_folder(tmp_path):
    (tmp_path / "gimbals").mkdir()
    (tmp_path / "gimbals" / "mine.toml").write_text((PRESET_DIR / "pan-tilt.toml").read_text())
    sweep = _sweep(PAN_TILT.replace('gimbal = "pan-tilt"', 'gimbal = "gimbals/mine.toml"'),
                   tmp_path)
    assert sweep.gimbal == str((tmp_path / "gimbals" / "mine.toml").resolve())
    assert sweep.joints == JOINTS
    assert [r.controller for r in plan(sweep)[:2]] == ["afsmc", "pid"]


def test_the_gimbal_flag_flies_another_gimbal_than_the_sweep_files(tmp_path, monkeypatch):
    """``isp sweep --gimbal`` replaces sweep.gimbal: a file from the current folder."""
    from isp_codegen.studies.sweep import load_sweep

    path = _write(tmp_path, PAN_TILT)
    assert load_sweep(path).gimbal == "pan-tilt"
    mine = tmp_path / "here" / "mine.toml"
    mine.parent.mkdir()
    mine.write_text((PRESET_DIR / "pan-tilt.toml").read_text())
    monkeypatch.chdir(mine.parent)
    sweep = load_sweep(path, gimbal="mine.toml")
    assert sweep.gimbal == str(mine.resolve()) and sweep.joints == JOINTS
    assert load_sweep(path, gimbal="pan-tilt").gimbal == "pan-tilt"


#: The paper preset's functions and the paper's own are one model printed two ways, in
#: different orders of operations: their runs agree to rounding (observed 3e-14 on
#: these MAEs; test_any_gimbal holds whole runs to the same bound).
PAPER_ROUTE_RTOL = 1e-12


def test_the_paper_preset_takes_its_bodies_from_the_config_as_the_default_sweep_does():
    text = """
[sweep]
controllers = ["pid"]
motion = "boat"
duration = 0.1
runs = 2
seed = 5
gimbal = "paper"
[sweep.vary]
"gimbal.inertia" = { relative_uniform = 0.02 }
"""
    preset = _sweep(text)
    default = _sweep(text.replace('gimbal = "paper"\n', ""))
    assert preset.columns() == default.columns()      # roll, pitch, yaw as before
    assert "gimbal" not in default.describe()         # the default sweep describes as it did
    rows = [(fly_task(a)[0], fly_task(b)[0]) for a, b in zip(tasks(preset), tasks(default))]
    for a, b in rows:
        assert a["status"] == b["status"] == "ok"
        for joint in ("roll", "pitch", "yaw"):
            np.testing.assert_allclose(a[f"mae_{joint}"], b[f"mae_{joint}"],
                                       rtol=PAPER_ROUTE_RTOL)
    assert rows[0][0]["mae_roll"] != rows[1][0]["mae_roll"]   # the drawn inertia flies
