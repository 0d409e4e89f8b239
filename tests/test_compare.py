"""`isp compare`: the contract's JSON, the paper-shaped table, and bad input."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.commands.compare import format_table
from isp_codegen.config import Config, load_config
from isp_codegen.metrics import DEFAULT_HF_CUTOFF, compute_metrics
from isp_codegen.motion import motion_from_spec
from isp_codegen.paper_values import TABLE1_MAE
from isp_codegen.simulate import simulate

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
        assert 0 <= figures["pointing_error_mean"] <= figures["pointing_error_max"]
    mae = {name: payload["controllers"][name]["mae"] for name in ("afsmc", "pid")}
    for a in AXES:
        assert payload["reduction_percent_afsmc_vs_pid"][a] == pytest.approx(
            100 * (1 - mae["afsmc"][a] / mae["pid"][a]), rel=SAME_RUN_RTOL)


def _check_figures_of_the_same_runs(payload: dict, motion_spec: str, duration: float,
                                    config=None, skip: float = 0.0,
                                    hf_cutoff: float = DEFAULT_HF_CUTOFF) -> None:
    """Every figure in the payload equals those of the same runs flown by simulate()
    and measured by compute_metrics with the given skip and cutoff."""
    config = config or Config()
    motion = motion_from_spec(motion_spec, config)
    for name, figures in payload["controllers"].items():
        expected = compute_metrics(simulate(name, motion, duration, config), skip=skip,
                                   hf_cutoff=hf_cutoff)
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
                   and "/" in line)   # pointing mean and max, the HF share in percent r/p/y
        share = "/".join(f"{100 * f['torque_hf_share'][a]:.2g}" for a in AXES)
        assert row.split()[1:] == [f"{f['pointing_error_mean']:.2e}",
                                   f"{f['pointing_error_max']:.2e}", share]


def test_out_and_plots_write_every_file(tmp_path, capsys):
    out_dir = tmp_path / "out"
    status, out, err = _compare(capsys, "--motion", "sine", "--duration", SHORT, "--json",
                                "--out", str(out_dir), "--plots")
    assert status == 0
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == sorted(["compare.json", "compare.txt", "base_motion.png", "tracking_error.png",
                            "torques.png", "mae_bars.png", "chattering_zoom.png"])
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

    from isp_codegen.commands.compare import comparison_payload
    from isp_codegen.motion import SineMotion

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
