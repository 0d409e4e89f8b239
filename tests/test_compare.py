"""`isp compare`: the contract's JSON, the paper-shaped table, and bad input."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.config import Config, load_config
from isp_codegen.gimbal.gimbal_model import gimbal_model
from isp_codegen.loop.simulate import simulate
from isp_codegen.motion import motion_from_spec
from isp_codegen.paper_values import TABLE1_MAE
from isp_codegen.results.metrics import DEFAULT_HF_CUTOFF, compute_metrics
from isp_codegen.studies.comparison import format_table

CONTRACT_KEYS = ("mae", "rmse", "max_abs", "torque_rms", "chattering")
AXES = ("roll", "pitch", "yaw")
#: Short runs keep the suite quick; the figures' shape does not depend on the length.
SHORT = "0.3"


def _compare(capsys, *args: str) -> tuple[int, str, str]:
    status = cli.main(["compare", *args])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


#: compare flies each controller through the same RunSpec and fly() as simulate(), on
#: the same motion: the figures agree to rounding (summation order only).
SAME_RUN_RTOL = 1e-12
#: metrics.csv holds eight significant digits (half a unit in the eighth: 5e-8 relative).
CSV_RTOL = 1e-7


def _check_contract(payload: dict, motion: str, duration: float) -> None:
    """The contract's keys, and the relations every set of figures obeys."""
    assert payload["motion"] == motion
    assert payload["duration_s"] == duration
    assert set(payload["controllers"]) == {"afsmc", "pid", "smc"}
    for figures in payload["controllers"].values():
        for key in CONTRACT_KEYS:
            assert set(figures[key]) == set(AXES)
            assert all(math.isfinite(figures[key][a]) for a in AXES)
        for a in AXES:
            # mean |e| <= RMS e <= max |e|, and the torque's RMS <= its peak.
            assert 0 < figures["mae"][a] <= figures["rmse"][a] <= figures["max_abs"][a]
            assert 0 < figures["torque_rms"][a] <= figures["torque_peak"][a]
        # mean <= RMS <= max of the same angles.
        assert 0 <= figures["pointing_error_mean"] <= figures["pointing_error_rms"] \
            <= figures["pointing_error_max"]
    mae = {name: payload["controllers"][name]["mae"] for name in ("afsmc", "pid")}
    for a in AXES:
        assert payload["reduction_percent_afsmc_vs_pid"][a] == pytest.approx(
            100 * (1 - mae["afsmc"][a] / mae["pid"][a]), rel=SAME_RUN_RTOL)


def _check_figures_of_the_same_runs(payload: dict, motion_spec: str, duration: float,
                                    config=None, skip: float = 0.0,
                                    hf_cutoff: float = DEFAULT_HF_CUTOFF) -> None:
    """Every figure in the payload equals those of the same runs flown by simulate()
    and measured by compute_metrics with the given skip and cutoff (on the paper preset,
    which compare flies by default: its functions, not the paper's own)."""
    config = config or Config()
    motion = motion_from_spec(motion_spec, config)
    paper = gimbal_model("paper")
    for name, figures in payload["controllers"].items():
        expected = compute_metrics(simulate(name, motion, duration, config, gimbal=paper),
                                   skip=skip, hf_cutoff=hf_cutoff, gimbal=paper)
        assert figures["skip_s"] == skip and figures["hf_cutoff_hz"] == hf_cutoff
        assert figures["samples"] == expected["samples"]
        for key, value in expected.items():
            if isinstance(value, dict):
                for a in AXES:
                    assert figures[key][a] == pytest.approx(value[a], rel=SAME_RUN_RTOL), \
                        (name, key, a)
            else:
                assert figures[key] == pytest.approx(value, rel=SAME_RUN_RTOL), (name, key)


def test_json_follows_the_contract(capsys):
    status, out, _ = _compare(capsys, "--motion", "sine", "--duration", SHORT, "--json")
    assert status == 0
    payload = json.loads(out)
    _check_contract(payload, "sine", float(SHORT))
    _check_figures_of_the_same_runs(payload, "sine", float(SHORT))
    assert payload["paper"]["table1_mae"]["PID"] == TABLE1_MAE["PID"]


def test_metrics_section_sets_what_compare_measures(tmp_path, capsys):
    """[metrics] skip and hf_cutoff reach every figure (and --skip overrides the skip):
    each figure is that of the same run measured with them, and differs from the
    defaults' (so a key that were ignored would show)."""
    path = tmp_path / "metrics.toml"
    path.write_text("[metrics]\nskip = 0.1\nhf_cutoff = 50.0\n")
    status, out, _ = _compare(capsys, "--motion", "sine", "--duration", SHORT, "--json",
                              "--config", str(path))
    assert status == 0
    payload = json.loads(out)
    config = load_config(path)
    _check_figures_of_the_same_runs(payload, "sine", float(SHORT), config, skip=0.1,
                                    hf_cutoff=50.0)
    plain = compute_metrics(simulate("pid", motion_from_spec("sine"), float(SHORT), Config()))
    pid = payload["controllers"]["pid"]
    assert pid["samples"] < plain["samples"]
    assert pid["mae"]["roll"] != pytest.approx(plain["mae"]["roll"], rel=1e-3)
    assert pid["torque_hf_share"]["roll"] != pytest.approx(plain["torque_hf_share"]["roll"],
                                                            rel=1e-3)
    status, out, _ = _compare(capsys, "--motion", "sine", "--duration", SHORT, "--json",
                              "--config", str(path), "--skip", "0.2")
    _check_figures_of_the_same_runs(json.loads(out), "sine", float(SHORT), config, skip=0.2,
                                    hf_cutoff=50.0)


def test_table_has_the_paper_values_beside_ours(capsys):
    status, out, _ = _compare(capsys, "--motion", "boat", "--duration", SHORT)
    assert status == 0
    header = next(line for line in out.splitlines() if line.startswith("Algorithm"))
    assert header.index("Yaw") < header.index("Pitch") < header.index("Roll")   # as Table 1
    for text in ("4.80e-02", "1.20e-02", "2.20e-02",      # PID, yaw/pitch/roll
                 "2.70e-03", "1.20e-03", "3.10e-03",      # fuzzy-adaptive, simulation
                 "AFSMC (ours", "PID (ours", "SMC (ours"):
        assert text in out
    reduction = next(line for line in out.splitlines() if line.startswith("paper, simulation"))
    assert reduction.split()[-3:] == ["94", "90", "86"]   # yaw, pitch, roll as the paper states


def test_table_rows_are_the_json_figures(capsys):
    """Our rows of the table print the JSON's MAE in the paper's column order."""
    _, out, _ = _compare(capsys, "--motion", "sine", "--duration", SHORT, "--json")
    payload = json.loads(out)
    table = format_table(payload)
    for name in ("afsmc", "pid", "smc"):
        row = next(line for line in table.splitlines()
                   if line.startswith(f"{name.upper()} (ours"))
        mae = payload["controllers"][name]["mae"]
        assert row.split()[-3:] == [f"{mae[c]:.2e}" for c in ("yaw", "pitch", "roll")]
        f = payload["controllers"][name]
        for a in AXES:   # the per-axis table: RMSE, max |e|, torque RMS, peak, TV
            row = next(line for line in table.splitlines() if line.startswith(f"{name} {a} "))
            assert row.split()[2:] == [f"{f[k][a]:.2e}" for k in ("rmse", "max_abs", "torque_rms",
                                                                  "torque_peak", "chattering")]
        row = next(line for line in table.splitlines() if line.startswith(f"{name} ")
                   and "/" in line)   # pointing mean, RMS, max, the HF share in % r/p/y
        share = "/".join(f"{100 * f['torque_hf_share'][a]:.2g}" for a in AXES)
        assert row.split()[1:] == [f"{f['pointing_error_mean']:.2e}",
                                   f"{f['pointing_error_rms']:.2e}",
                                   f"{f['pointing_error_max']:.2e}", share]


def test_out_and_plots_write_every_file(tmp_path, capsys):
    out_dir = tmp_path / "out"
    status, out, err = _compare(capsys, "--motion", "sine", "--duration", SHORT, "--json",
                                "--out", str(out_dir), "--plots")
    assert status == 0
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == sorted(["compare.json", "compare.txt", "metrics.csv", "metrics.csv.json",
                            "base_motion.png", "tracking_error.png", "torques.png", "mae_bars.png",
                            "chattering_zoom.png", "fuzzy_usage.png"])
    assert json.loads((out_dir / "compare.json").read_text()) == json.loads(out)
    assert (out_dir / "compare.txt").read_text() == format_table(json.loads(out))
    assert "wrote" in err


def test_an_imu_log_runs(tmp_path, capsys):
    t = np.arange(0.0, 1.0 + 1e-9, 0.005)
    rows = [f"{x:.3f},{10 * np.sin(2 * np.pi * 0.5 * x):.6f},{3 * np.cos(x):.6f},0.5"
            for x in t]
    log = tmp_path / "boat_imu.csv"
    log.write_text("time [s],p [deg/s],q [deg/s],r [deg/s],ax\n" + "\n".join(rows) + "\n")
    status, out, _ = _compare(capsys, "--motion", f"csv:{log}", "--duration", "0.5", "--json")
    assert status == 0
    payload = json.loads(out)
    _check_contract(payload, f"csv:{log}", 0.5)
    _check_figures_of_the_same_runs(payload, f"csv:{log}", 0.5)
    table = format_table(payload)
    assert "AFSMC (ours, csv)" in table and "ours, boat" not in table


def _bad_log(tmp_path: Path, text: str, name: str) -> str:
    path = tmp_path / f"{name}.csv"
    path.write_text(text)
    return f"csv:{path}"


@pytest.mark.parametrize("case", ["nan", "missing", "backwards", "short", "too_long", "config",
                                  "motion", "skip", "negative_skip"])
def test_bad_input_is_one_line_exit_2_and_no_output(tmp_path, capsys, case):
    good = "t,p,q,r\n" + "\n".join(f"{0.1 * k:.1f},0,0,0" for k in range(11)) + "\n"
    args = {
        "nan": ["--motion", _bad_log(tmp_path, good.replace("0.3,0,0,0", "0.3,nan,0,0"), "nan")],
        "missing": ["--motion", _bad_log(tmp_path, good.replace("t,p,q,r", "t,p,q,rr"), "missing")],
        "backwards": ["--motion", _bad_log(tmp_path, good.replace("0.4,0", "0.2,0"), "backwards")],
        "short": ["--motion", _bad_log(tmp_path, "t,p,q,r\n0,0,0,0\n0.1,0,0,0\n", "short")],
        "too_long": ["--motion", _bad_log(tmp_path, good, "too_long"), "--duration", "5"],
        "config": ["--motion", "sine", "--config", str(tmp_path / "c.toml")],
        "motion": ["--motion", "waves"],
        "skip": ["--motion", "sine", "--skip", "1"],
        "negative_skip": ["--motion", "sine", "--skip", "-0.1"],
    }[case]
    (tmp_path / "c.toml").write_text("[gimbal]\ninertia = [0, 1, 1, 1, 1, 1, 1, 1, 1]\n")
    if "--duration" not in args:
        args += ["--duration", SHORT]
    out_dir = tmp_path / "out"
    status, out, err = _compare(capsys, *args, "--json", "--out", str(out_dir), "--plots")
    assert status == 2
    assert err.startswith("isp: error:") and err.count("\n") == 1 and "Traceback" not in err
    assert out == ""
    assert not out_dir.exists()
    if case in ("nan", "missing", "backwards", "short", "too_long"):
        assert f"{case}.csv" in err
    expected = {"nan": "line 5", "missing": "missing column r", "backwards": "line 6",
                "short": "too short", "too_long": "shorter than the requested duration",
                "motion": "unknown motion", "skip": "--skip", "negative_skip": "--skip"}
    if case in expected:
        assert expected[case] in err
    if case == "config":
        assert "gimbal.inertia" in err and "c.toml" in err


@pytest.mark.slow
def test_boat_sixty_seconds_json(capsys):
    status, out, _ = _compare(capsys, "--motion", "boat", "--duration", "60", "--json")
    assert status == 0
    payload = json.loads(out)
    _check_contract(payload, "boat", 60.0)
    # The paper's finding, on our boat: AFSMC's error is below PID's on every axis.
    for a in AXES:
        assert payload["reduction_percent_afsmc_vs_pid"][a] > 0, a


def test_payload_without_both_afsmc_and_pid_has_no_reduction():
    """The reduction AFSMC vs PID is there only when both rows are."""
    from types import SimpleNamespace

    from isp_codegen.motion import SineMotion
    from isp_codegen.studies.comparison import comparison_payload

    figures = {"pid": {"mae": {a: 1e-3 for a in AXES}}}
    results = {"pid": SimpleNamespace(metadata={"step_s": 1e-4, "log_every": 10,
                                                "plant": "full", "backend": "casadi"})}
    payload = comparison_payload("sine", 1.0, figures, results, SineMotion(), Config())
    assert "reduction_percent_afsmc_vs_pid" not in payload
    assert payload["settings"]["plant"] == "full" and payload["settings"]["step_s"] == 1e-4


def test_progress_names_each_row_in_order(capsys, monkeypatch):
    """Each run's progress line says which row of how many it is."""
    import isp_codegen.progress as progress

    labels = []

    class Recorder(progress.Progress):
        def __init__(self, label, *args, **kwargs):
            labels.append(label)
            super().__init__(label, *args, **kwargs)

    monkeypatch.setattr(progress, "Progress", Recorder)
    status, _, _ = _compare(capsys, "--motion", "sine", "--duration", "0.05", "--hardware",
                            "--json")
    assert status == 0
    assert labels == [f"compare {name} ({k}/3)" for k, name in enumerate(("afsmc", "pid", "smc"),
                                                                          start=1)] + \
        [f"compare {name}@hardware ({k}/3)" for k, name in enumerate(("afsmc", "pid", "smc"),
                                                                      start=1)]


# --- every controller that can complete does; requirements --------------------------------

def _toml(tmp_path: Path, text: str) -> str:
    path = tmp_path / "c.toml"
    path.write_text(text)
    return str(path)


def test_a_diverged_controller_gets_a_row_and_the_others_complete(tmp_path, capsys):
    # kd = 20 on roll puts PID's pole at kd / I_Rx = 5e4 rad/s: RK4 at 1e-4 s diverges.
    # Without the half-step rerun (which would find it the integrator's and fly it at
    # 5e-5 s: tests/test_convergence.py), the row stays diverged.
    config = _toml(tmp_path, "[pid]\nkd = [20.0, 2.0, 2.0]\n[health]\nstep_convergence = false\n")
    out_dir = tmp_path / "out"
    status, out, err = _compare(capsys, "--motion", "sine", "--duration", SHORT, "--config",
                                config, "--json", "--out", str(out_dir), "--plots")
    assert status == 1
    payload = json.loads(out)
    pid = payload["controllers"]["pid"]
    assert pid["status"] == "diverged" and 0 < pid["diverged_at_s"] < float(SHORT)
    assert "kd = 20" in pid["message"] and "--step" in pid["message"]
    assert payload["diverged"] == {"pid": pid["message"]}
    for name in ("afsmc", "smc"):
        assert payload["controllers"][name]["status"] == "ok"
        assert all(math.isfinite(v) for v in payload["controllers"][name]["mae"].values())
    text = (out_dir / "compare.txt").read_text()
    assert "PID (ours, sine)" in text and "diverged at t =" in text
    assert "pid: diverged: the simulation diverged at t =" in text
    assert (out_dir / "torques.png").exists()   # the figures of those that completed
    assert "Traceback" not in err
    # The health problems of the runs that completed are in the JSON, message by message.
    expected_problems = [p["message"] for name in ("afsmc", "smc")
                         for p in payload["controllers"][name]["health"]["problems"]]
    assert payload["problems"] == expected_problems
    # smc's chattering is its sign(s) law's design: a note in its health, not a problem.
    assert [n["kind"] for n in payload["controllers"]["smc"]["health"]["notes"]] == ["chattering"]
    # metrics.csv: the completed rows carry the JSON's figures, the diverged one only its status.
    import csv
    with open(out_dir / "metrics.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 9
    for row in rows:
        figures = payload["controllers"][row["controller"]]
        if row["controller"] == "pid":
            assert row["status"] == "diverged" and row["mae_rad"] == "" and row["rmse_rad"] == ""
        else:
            assert row["status"] == "ok"
            assert float(row["mae_rad"]) == pytest.approx(figures["mae"][row["joint"]], rel=CSV_RTOL)
            assert float(row["torque_rms_Nm"]) == pytest.approx(figures["torque_rms"][row["joint"]],
                                                                rel=CSV_RTOL)
            assert row["at_limit_share"] == ""   # no torque limit: no share, an empty cell


def test_divergence_advice_fits_the_controller(tmp_path, capsys):
    config = _toml(tmp_path, "[simulation]\ncontroller_rate = 2000.0\n")
    status, out, _ = _compare(capsys, "--motion", "sine", "--duration", SHORT, "--config", config,
                              "--controllers", "afsmc,pid", "--json")
    payload = json.loads(out)
    assert status == 1
    afsmc, pid = payload["controllers"]["afsmc"]["message"], payload["controllers"]["pid"]["message"]
    # afsmc's gain on s is a + sigma plus the fuzzy output's slope at s = 0 (0.5 / 0.1 on
    # roll), over I_Rx = 4e-4: 6 / 4e-4 = 1.5e4 rad/s, times T_s = 5e-4 s is 7.5 > 2.
    assert "a + sigma + f dPhi/ds = 6 " in afsmc and "(here 7.5)" in afsmc
    assert "kd" not in afsmc and "I/kd" not in afsmc
    assert "pid's kd = 2 " in pid and "(here 2.5)" in pid and "lower pid.kd" in pid   # 5e3 x 5e-4


def test_requirements_set_the_exit_status_and_are_listed(capsys):
    status, out, _ = _compare(capsys, "--motion", "sine", "--duration", SHORT, "--json",
                              "--require", "pointing_max=1", "--require", "pid:mae_roll=1")
    payload = json.loads(out)
    assert status == 0
    assert [(r["controller"], r["name"], r["met"]) for r in payload["requirements"]] == [
        ("afsmc", "pointing_max", True), ("pid", "pointing_max", True),
        ("smc", "pointing_max", True), ("pid", "mae_roll", True)]
    for r in payload["requirements"]:
        f = payload["controllers"][r["controller"]]
        expected = f["pointing_error_max"] if r["name"] == "pointing_max" else f["mae"]["roll"]
        assert r["value"] == expected
    # A bound between the controllers' values: the ones above it fail, exit 1.
    values = sorted(f["pointing_error_max"] for f in payload["controllers"].values())
    bound = 0.5 * (values[0] + values[1])
    status, out, _ = _compare(capsys, "--motion", "sine", "--duration", SHORT, "--json",
                              "--require", f"pointing_max={bound!r}")
    payload = json.loads(out)
    assert status == 1 and payload["exit_status"] == 1
    failed = {r["controller"] for r in payload["requirements"] if not r["met"]}
    assert failed == {n for n, f in payload["controllers"].items()
                      if f["pointing_error_max"] > bound}
    assert len(failed) == 2


@pytest.mark.parametrize("text, words", [("pointing=1e-3", "unknown name"),
                                         ("mae_roll", "expected NAME=VALUE"),
                                         ("mae_roll=-1", "positive"),
                                         ("lqr:mae_roll=1", "unknown controller"),
                                         ("mae_roll=abc", "not a number")])
def test_a_bad_requirement_is_bad_input(tmp_path, capsys, text, words):
    status, out, err = _compare(capsys, "--motion", "sine", "--duration", SHORT,
                                "--require", text, "--out", str(tmp_path / "out"))
    assert status == 2 and out == "" and err.startswith("isp: error: --require")
    assert words in err and err.count("\n") == 1 and not (tmp_path / "out").exists()


def test_simulate_takes_requirements_too(capsys):
    status = cli.main(["simulate", "--controller", "pid", "--motion", "sine", "--duration", SHORT,
                       "--require", "mae_max=1e-12", "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert status == 1
    (entry,) = summary["requirements"]
    assert not entry["met"] and entry["value"] == max(summary["metrics"]["mae"].values())


def test_controllers_and_window_choose_what_is_drawn(tmp_path, capsys):
    out_dir = tmp_path / "out"
    status, out, _ = _compare(capsys, "--motion", "sine", "--duration", "1", "--controllers",
                              "pid,afsmc", "--window", "0.2", "0.6", "--out", str(out_dir),
                              "--plots", "--json")
    payload = json.loads(out)
    assert status == 0 and list(payload["controllers"]) == ["afsmc", "pid"]
    assert payload["record"]["arguments"]["window"] == [0.2, 0.6]
    status, _, err = _compare(capsys, "--motion", "sine", "--duration", "1", "--window", "0.5",
                              "2", "--plots", "--out", str(tmp_path / "other"))
    assert status == 2 and "--window 0.5 2" in err and not (tmp_path / "other").exists()


#: A [simulation] and [motion.sine] section with every run setting away from its default
#: and unequal per axis, on a gimbal where I_Ry != I_Rz (the two plants differ there).
_RUN_SETTINGS_TOML = """[gimbal]
inertia = [0.0004, 0.000253, 0.0005, 0.00498, 0.00202, 0.00346, 0.00655, 0.00146, 0.00546]

[simulation]
step = 1.25e-4
log_every = 4
plant = "simplified"
controller_rate = 8000.0
torque_limit = [0.02, inf, 0.015]
friction_smoothing = 0.05
start = "rest"

[motion.sine]
amplitude_deg = [4.0, 2.5, 3.0]
frequency = [0.3, 0.2, 0.25]
phase_deg = [20.0, 70.0, -40.0]
"""


def test_compare_flies_every_simulation_setting_of_the_config(tmp_path, capsys):
    """Each controller's figures in `isp compare` are those of simulate() with the
    config's [simulation] (step, log_every, plant, controller rate, per-axis torque
    limits, smooth friction, start) and [motion.sine], and not the default run's.
    Catches compare building its runs from the defaults for any one of them, as a
    setting read but ignored by one command."""
    path = tmp_path / "run.toml"
    path.write_text(_RUN_SETTINGS_TOML)
    status, out, _ = _compare(capsys, "--motion", "sine", "--duration", SHORT, "--json",
                              "--config", str(path))
    assert status == 0
    payload = json.loads(out)
    config = load_config(path)
    _check_figures_of_the_same_runs(payload, "sine", float(SHORT), config)
    for name in ("afsmc", "pid", "smc"):
        plain = compute_metrics(simulate(name, motion_from_spec("sine"), float(SHORT), Config()))
        assert payload["controllers"][name]["samples"] != plain["samples"]   # log_every, step
        assert payload["controllers"][name]["mae"]["roll"] != pytest.approx(
            plain["mae"]["roll"], rel=1e-2)
    # Roll and yaw saturate at their own limits; pitch is unlimited.
    peak = {a: payload["controllers"]["pid"]["torque_peak"][a] for a in AXES}
    assert peak["roll"] == pytest.approx(0.02) and peak["yaw"] == pytest.approx(0.015)
    assert peak["pitch"] > 0.02


#: metrics.csv prints 8 significant digits.
CSV_DIGITS_RTOL = 1e-7


def test_every_metrics_csv_column_is_its_figure_for_its_row(tmp_path, capsys):
    """Each column of metrics.csv, row by row, is the JSON figure it names for that row's
    controller and joint, written here by hand: the tracking and torque figures, the
    health's share at the limit, swings and oscillation, the run's pointing figures and
    the problem kinds on that joint. Limits per axis (roll 5 mN m, yaw 3 mN m, pitch free)
    make the health columns differ by joint. Catches a column filled from another figure,
    joint or controller (only three columns had a value test)."""
    import csv

    path = tmp_path / "limits.toml"
    path.write_text("[simulation]\ntorque_limit = [0.005, inf, 0.003]\n")
    out = tmp_path / "out"
    status, text, _ = _compare(capsys, "--motion", "sine", "--duration", SHORT, "--json",
                               "--config", str(path), "--out", str(out))
    assert status == 0
    payload = json.loads(text)
    with (out / "metrics.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [(r["controller"], r["joint"]) for r in rows] == [
        (c, a) for c in ("afsmc", "pid", "smc") for a in AXES]
    by_hand = {"mae_rad": ("mae",), "rmse_rad": ("rmse",), "max_abs_error_rad": ("max_abs",),
               "torque_rms_Nm": ("torque_rms",), "torque_peak_Nm": ("torque_peak",),
               "torque_tv_Nm_s": ("chattering",), "torque_hf_share": ("torque_hf_share",),
               "at_limit_share": ("health", "joints", "at_limit_share"),
               "switching_rate_hz": ("health", "joints", "switching_rate_hz")}
    shares = set()
    for row in rows:
        f, joint = payload["controllers"][row["controller"]], row["joint"]
        for column, keys in by_hand.items():
            value = f[keys[0]][keys[1]][joint][keys[2]] if keys[0] == "health" else \
                f[keys[0]][joint]
            if value is None:
                assert row[column] == "", column
            else:
                assert float(row[column]) == pytest.approx(value, rel=CSV_DIGITS_RTOL), column
        oscillation = f["health"]["joints"][joint]["oscillation"]
        assert row["oscillation"] == (oscillation or "")
        assert float(row["pointing_mean_rad"]) == pytest.approx(f["pointing_error_mean"],
                                                                rel=CSV_DIGITS_RTOL)
        assert float(row["pointing_max_rad"]) == pytest.approx(f["pointing_error_max"],
                                                               rel=CSV_DIGITS_RTOL)
        assert float(row["pointing_rms_rad"]) == pytest.approx(f["pointing_error_rms"],
                                                               rel=CSV_DIGITS_RTOL)
        kinds = [p["kind"] for p in f["health"]["problems"] if joint in p["where"]]
        assert row["problems"] == ";".join(kinds)
        shares.add(row["at_limit_share"])
        assert (row["at_limit_share"] == "") is (joint == "pitch")
    assert any(r["problems"] for r in rows)     # the limits make problems to report
    assert len(shares) > 3                       # the shares differ by controller and joint


def test_pointing_rms_can_be_required_and_simulate_prints_it(capsys):
    """``--require pointing_rms=B`` reads the JSON's ``pointing_error_rms``, in compare and
    in simulate, and simulate's text prints mean, RMS and max. Catches the requirement
    reading another pointing figure and a text line without the RMS."""
    status, out, _ = _compare(capsys, "--motion", "sine", "--duration", SHORT, "--json",
                              "--controllers", "pid", "--require", "pointing_rms=1")
    payload = json.loads(out)
    (entry,) = payload["requirements"]
    assert status == 0 and entry["name"] == "pointing_rms" and entry["unit"] == "rad"
    assert entry["value"] == payload["controllers"]["pid"]["pointing_error_rms"]
    run = ["simulate", "--controller", "pid", "--motion", "sine", "--duration", SHORT,
           "--require", "pointing_rms=1e-12"]
    assert cli.main([*run, "--json"]) == 1
    summary = json.loads(capsys.readouterr().out)
    (entry,) = summary["requirements"]
    f = summary["metrics"]
    assert not entry["met"] and entry["value"] == f["pointing_error_rms"]
    assert cli.main(run) == 1
    text = capsys.readouterr().out
    assert (f"pointing error mean {f['pointing_error_mean']:.3e} rad, RMS "
            f"{f['pointing_error_rms']:.3e} rad, max {f['pointing_error_max']:.3e} rad") in text


#: A difference is one subtraction of the two figures beside it, a percent one division
#: more: rounding only.
DIFFERENCE_RTOL = 1e-12


def test_beside_differences_are_the_two_gimbals_own_figures(capsys, tmp_path):
    """``--beside G2``: ``beside.difference.C.F.J`` is G2's figure minus the main gimbal's,
    absolute and in percent of the main one's, and G2's figures are those of G2 flown as
    the main gimbal with the same gains (the second run that the difference saves).
    The table prints the same numbers. Catches the difference's sign or base reversed, a
    joint or controller mixed up, and beside figures that are not G2's own run."""
    twin = "paper-imbalanced"
    status, out, err = _compare(capsys, "--motion", "boat", "--duration", SHORT, "--json",
                                "--beside", twin, "--out", str(tmp_path))
    assert status == 0, err
    payload = json.loads(out)
    # The twin flown as the main gimbal, with the main gimbal's gains as --beside flies it
    # (the twin's own defaults are scaled to its slightly larger inertia).
    from dataclasses import replace

    from isp_codegen.config import default_config
    from isp_codegen.studies.comparison import compare

    paper = default_config(gimbal_model("paper"))
    gains = replace(default_config(gimbal_model(twin)), afsmc=paper.afsmc, pid=paper.pid,
                    smc=paper.smc)
    alone = compare("boat", float(SHORT), gimbal=twin, config=gains).to_json()["controllers"]
    beside, main = payload["beside"], payload["controllers"]
    per_joint = ("mae", "rmse", "max_abs", "torque_rms", "torque_peak", "chattering")
    pointing = ("pointing_error_mean", "pointing_error_rms", "pointing_error_max")
    assert set(beside["difference"]) == {"afsmc", "pid", "smc"}
    for name, change in beside["difference"].items():
        theirs, ours = beside["controllers"][name], main[name]
        for figure in (*per_joint, *pointing):
            assert theirs[figure] == pytest.approx(alone[name][figure], rel=SAME_RUN_RTOL)
        pairs = [(change[k][j], ours[k][j], theirs[k][j]) for k in per_joint for j in AXES]
        pairs += [(change[k], ours[k], theirs[k]) for k in pointing]
        load = beside["load_torque_rms"][name]
        pairs += [(change["load_torque_rms"][j], load["paper"][j], load[twin][j]) for j in AXES]
        for d, m, b in pairs:
            assert d["absolute"] == pytest.approx(b - m, rel=DIFFERENCE_RTOL, abs=0)
            if m == 0:       # the balanced gimbal's load: no percent of nothing
                assert d["percent"] is None
            else:
                assert d["percent"] == pytest.approx(100 * (b - m) / m, rel=DIFFERENCE_RTOL)
    # The imbalance adds a load on the twin and none on the balanced gimbal.
    assert all(change["load_torque_rms"][j]["absolute"] > 0
               for change in beside["difference"].values() for j in AXES)
    table = (tmp_path / "compare.txt").read_text()
    lines = table.splitlines()
    mae_at = next(i for i, line in enumerate(lines) if line.startswith(f"{twin} beside paper")
                  and "MAE" in line)
    row = next(line for line in lines[mae_at:] if line.startswith("pid roll "))
    d = beside["difference"]["pid"]["mae"]["roll"]
    assert row.split()[2:] == [f"{main['pid']['mae']['roll']:.2e}",
                               f"{beside['controllers']['pid']['mae']['roll']:.2e}",
                               f"{d['absolute']:+.2e}", f"{d['percent']:+.3g}"]
    torque_at = next(i for i, line in enumerate(lines) if line.startswith(f"{twin} beside")
                     and "torque RMS" in line)
    row = next(line for line in lines[torque_at:] if line.startswith("smc yaw "))
    d = beside["difference"]["smc"]["torque_rms"]["yaw"]
    assert row.split()[2:] == [f"{main['smc']['torque_rms']['yaw']:.2e}",
                               f"{beside['controllers']['smc']['torque_rms']['yaw']:.2e}",
                               f"{d['absolute']:+.2e}", f"{d['percent']:+.3g}",
                               f"{beside['load_torque_rms']['smc']['paper']['yaw']:.2e}",
                               f"{beside['load_torque_rms']['smc'][twin]['yaw']:.2e}"]
    row = next(line for line in lines if line.startswith("afsmc RMS "))
    d = beside["difference"]["afsmc"]["pointing_error_rms"]
    assert row.split()[2:] == [f"{main['afsmc']['pointing_error_rms']:.2e}",
                               f"{beside['controllers']['afsmc']['pointing_error_rms']:.2e}",
                               f"{d['absolute']:+.2e}", f"{d['percent']:+.3g}"]


def test_beside_difference_by_hand():
    """Hand numbers: 3 beside 2 is +1, +50 %; 1 beside 4 is -3, -75 %; beside a zero the
    percent is None. Catches main minus beside and a percent of the second gimbal's."""
    from isp_codegen.studies.comparison import beside_difference, difference

    assert difference(2.0, 3.0) == {"absolute": 1.0, "percent": 50.0}
    assert difference(4.0, 1.0) == {"absolute": -3.0, "percent": -75.0}
    assert difference(0.0, 1e-4) == {"absolute": 1e-4, "percent": None}
    assert difference(None, 1.0) == {"absolute": None, "percent": None}
    per_joint = ("mae", "rmse", "max_abs", "torque_rms", "torque_peak", "chattering")
    main = {**{k: {"roll": 2.0, "pitch": 4.0} for k in per_joint},
            "pointing_error_mean": 1.0, "pointing_error_rms": 2.0, "pointing_error_max": 4.0}
    other = {**{k: {"roll": 3.0, "pitch": 1.0} for k in per_joint},
             "pointing_error_mean": 1.5, "pointing_error_rms": 1.0, "pointing_error_max": 4.0}
    out = beside_difference(main, other, {"main": {"roll": 0.0, "pitch": 1.0},
                                          "beside": {"roll": 2.0, "pitch": 1.5}})
    assert out["torque_rms"] == {"roll": {"absolute": 1.0, "percent": 50.0},
                                 "pitch": {"absolute": -3.0, "percent": -75.0}}
    assert out["pointing_error_mean"] == {"absolute": 0.5, "percent": 50.0}
    assert out["pointing_error_rms"] == {"absolute": -1.0, "percent": -50.0}
    assert out["pointing_error_max"] == {"absolute": 0.0, "percent": 0.0}
    assert out["load_torque_rms"] == {"roll": {"absolute": 2.0, "percent": None},
                                      "pitch": {"absolute": 0.5, "percent": 50.0}}


def test_the_text_explains_its_units_and_abbreviations_once(capsys):
    """A legend under the tables says what Eq. (43), TV [N m/s], swings [1/s] and the
    pointing figures are, once, and the beside columns' diff when there are any."""
    status, out, _ = _compare(capsys, "--motion", "sine", "--duration", SHORT)
    assert status == 0
    assert out.count("Legend:") == 1
    legend = out[out.index("Legend:"):]
    for words in ("MAE, Eq. (43): mean absolute error", "TV [N m/s]: the torque's total "
                  "variation per second", "swings [1/s]: full swings of the torque per second",
                  "RMS = sqrt(mean angle^2)", "torque power > 20 Hz:", "q_ref span:"):
        assert words in legend, words
    assert "diff:" not in legend                 # no beside gimbal, no diff columns
    # Every unit and abbreviation of a table header is explained in the legend.
    for head in ("Eq. (43)", "TV [N m/s]", "swings [1/s]", "at limit [%]", "pointing RMS"):
        assert head in out[:out.index("Legend:")], head


def test_beside_a_gimbal_of_the_same_name_keeps_both_loads(capsys, tmp_path):
    """A gimbal file named like the main gimbal (a copy of the imbalanced preset named
    "paper"): the load's keys are then main and beside, not one name for both, and the
    difference is that of the two, and the table tells the two apart. Catches the two
    loads collapsed into one key."""
    from importlib.resources import files

    text = (files("isp_codegen") / "gimbals" / "paper-imbalanced.toml").read_text()
    path = tmp_path / "twin.toml"
    path.write_text(text.replace('name = "paper-imbalanced"', 'name = "paper"', 1))
    status, out, err = _compare(capsys, "--motion", "boat", "--duration", SHORT, "--json",
                                "--controllers", "pid", "--beside", str(path),
                                "--out", str(tmp_path / "out"))
    assert status == 0, err
    text = (tmp_path / "out" / "compare.txt").read_text()
    assert "load RMS paper (main) [N m]" in text and "load RMS paper (beside) [N m]" in text
    beside = json.loads(out)["beside"]
    load = beside["load_torque_rms"]["pid"]
    assert set(load) == {"main", "beside"}
    assert all(v == 0 for v in load["main"].values()) and all(v > 0 for v in load["beside"].values())
    assert beside["difference"]["pid"]["load_torque_rms"]["roll"]["absolute"] == \
        pytest.approx(load["beside"]["roll"], rel=DIFFERENCE_RTOL)


#: Percent differences are worked from the same two floats the command read.
AGAINST_RTOL = 1e-12


def test_against_an_earlier_comparison_gives_each_figures_difference(tmp_path, capsys):
    """``--against compare.json``: this run minus the earlier one, per controller and joint;
    a run set against itself differs by exactly zero."""
    args = ["compare", "--gimbal", "pan-tilt", "--motion", "sine", "--duration", "0.1",
            "--controllers", "pid"]
    assert cli.main([*args, "--out", str(tmp_path / "a")]) == 0
    earlier = json.loads((tmp_path / "a" / "compare.json").read_text())
    capsys.readouterr()
    assert cli.main([*args, "--json", "--against", str(tmp_path / "a" / "compare.json")]) == 0
    same = json.loads(capsys.readouterr().out)["against"]
    assert same["difference"]["pid"]["mae"]["tilt"] == {"absolute": 0.0, "percent": 0.0}
    config = tmp_path / "gains.toml"
    config.write_text("[pid]\nkp = [3.0, 3.0]\n")
    assert cli.main([*args, "--json", "--config", str(config), "--against",
                     str(tmp_path / "a" / "compare.json")]) == 0
    payload = json.loads(capsys.readouterr().out)
    change = payload["against"]["difference"]["pid"]
    for joint in ("tilt", "pan"):
        now, then = payload["controllers"]["pid"]["mae"][joint], earlier["controllers"]["pid"]["mae"][joint]
        assert change["mae"][joint]["absolute"] == pytest.approx(now - then, rel=AGAINST_RTOL)
        assert change["mae"][joint]["percent"] == pytest.approx(100 * (now - then) / then,
                                                                rel=AGAINST_RTOL)
    assert change["mae"]["tilt"]["absolute"] != 0.0     # the gains changed the run
    assert payload["against"]["command_line"] == earlier["record"]["command_line"]


@pytest.mark.parametrize("text, words", [
    ('{"controllers": {}, "gimbal": {"joints": ["roll", "pitch", "yaw"]}}', "joints"),
    ("[1, 2]", "not a comparison"),
    ("{", "not a comparison"),
])
def test_against_a_file_that_is_not_a_comparison_of_these_joints_is_one_line(tmp_path, capsys,
                                                                                text, words):
    other = tmp_path / "other.json"
    other.write_text(text)
    status = cli.main(["compare", "--gimbal", "pan-tilt", "--motion", "sine", "--duration",
                       "0.1", "--against", str(other)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and err[0].startswith("isp: error:")
    assert str(other) in err[0] and words in err[0]
