"""Export for people: run CSVs with named columns and a sidecar, log rates, metrics.csv,
a log that ends within a sample of the duration, and the base motion's statistics."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.config import Config, config_from_dict
from isp_codegen.errors import UserError
from isp_codegen.loop.simulate import DEFAULT_CSV_LOG_RATE, simulate
from isp_codegen.motion import BoatMotion, CsvMotion, SineMotion, require_duration
from isp_codegen.motion.boat import sea_steepness
from isp_codegen.params import AXES
from isp_codegen.results.metrics import base_motion_statistics

#: Statistics re-aggregated from a 1 kHz log against the same run logged at 100 Hz:
#: sums of a few hundred terms in another order.
AGGREGATE_RTOL = 1e-12
#: The CSV's numbers carry eight significant digits.
CSV_RTOL = 1e-7
#: The issue's bound on a 10-minute run's default CSV [bytes].
TEN_MINUTE_CSV_LIMIT = 50e6


def test_decimated_statistics_equal_a_run_logged_that_often():
    config = Config()
    fine = simulate("smc", SineMotion(), 0.5, config, log_every=10)    # 1 kHz
    coarse = simulate("smc", SineMotion(), 0.5, config, log_every=100)  # 100 Hz
    thinned = fine.decimated(10)
    np.testing.assert_allclose(thinned.t, coarse.t, rtol=0, atol=1e-15)  # k h either way
    np.testing.assert_array_equal(thinned.q, coarse.q)
    for name in ("tau_step_mean", "tau_step_ms", "tau_step_peak", "tau_step_tv"):
        a, b = thinned.extras[name], coarse.extras[name]
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        ok = ~np.isnan(b)
        np.testing.assert_allclose(a[ok], b[ok], rtol=AGGREGATE_RTOL, atol=1e-15, err_msg=name)


def test_csv_has_named_columns_numbers_only_and_a_sidecar(tmp_path):
    result = simulate("pid", SineMotion(), 1.0, Config())
    path = result.save(tmp_path / "run.csv")
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    assert header[0] == "t_s"
    for axis in AXES:
        for stem in ("joint_angle_{}_rad", "ref_angle_{}_rad", "error_{}_rad", "torque_{}_Nm",
                     "joint_rate_{}_rad_s", "error_integral_{}_rad_s"):
            assert stem.format(axis) in header
    for component in "pqr":   # the boat's rates are not joints: named p, q, r
        assert f"base_rate_{component}_rad_s" in header and f"base_accel_{component}_rad_s2" in header
    assert not any(name.startswith("q_") or name.startswith("w_") for name in header)
    assert all(float(cell) == float(cell) or cell == "nan" for row in body for cell in row)
    assert len(body) == int(round(1.0 * DEFAULT_CSV_LOG_RATE)) + 1
    side = json.loads((tmp_path / "run.csv.json").read_text())
    assert side["row_interval_s"] == pytest.approx(1 / DEFAULT_CSV_LOG_RATE)
    units = {c["name"]: c["unit"] for c in side["columns"]}
    assert units["torque_roll_Nm"] == "N m" and units["base_rate_q_rad_s"] == "rad/s"
    assert side["metadata"]["controller"] == "pid"
    column = np.array([float(r[header.index("torque_yaw_Nm")]) for r in body])
    np.testing.assert_allclose(column, result.tau[::10, 2], rtol=CSV_RTOL, atol=1e-12)


def test_a_ten_minute_default_csv_stays_under_50_mb(tmp_path):
    """Bytes per row of a shortened boat run of afsmc (the widest: 61 columns) times the
    rows of a 10-minute run at the default log rate."""
    result = simulate("afsmc", BoatMotion(), 3.0, Config())
    path = result.save(tmp_path / "run.csv")
    lines = path.read_bytes().splitlines(keepends=True)
    per_row = (len(path.read_bytes()) - len(lines[0])) / (len(lines) - 1)
    rows_10_min = 600 * DEFAULT_CSV_LOG_RATE + 1
    assert len(lines[0].split(b",")) == 61
    assert per_row * rows_10_min + len(lines[0]) < TEN_MINUTE_CSV_LIMIT, per_row


def test_log_rate_sets_the_rows(tmp_path, capsys):
    out = tmp_path / "run.csv"
    status = cli.main(["simulate", "--controller", "pid", "--motion", "sine", "--duration", "0.5",
                       "--log-rate", "200", "--out", str(out)])
    assert status == 0
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_allclose(np.diff(data[:, 0]), 1 / 200)
    assert len(data) == 101
    capsys.readouterr()
    status = cli.main(["simulate", "--controller", "pid", "--motion", "sine", "--duration", "0.5",
                       "--log-rate", "3000"])
    err = capsys.readouterr().err
    assert status == 2 and err.startswith("isp: error: --log-rate") and "whole number" in err


def test_an_imu_log_ending_within_one_sample_of_the_duration_runs(tmp_path):
    t = np.arange(200) * 0.005          # 200 Hz for 0.995 s
    log = tmp_path / "imu.csv"
    log.write_text("t,p,q,r\n" + "\n".join(f"{x:.3f},{np.sin(x):.6f},0,0" for x in t) + "\n")
    motion = CsvMotion(log)
    assert motion.end_time == pytest.approx(0.995) and motion.sample_interval == pytest.approx(0.005)
    require_duration(motion, 1.0)
    with pytest.raises(UserError, match="shorter than the requested duration"):
        require_duration(motion, 1.0 + 0.006)
    result = simulate("pid", motion, 1.0, Config())
    assert result.t[-1] == pytest.approx(1.0)
    assert result.metadata["motion"]["extrapolated_s"] == pytest.approx(0.005)


def test_metrics_csv_has_a_row_per_controller_and_joint(tmp_path, capsys):
    out = tmp_path / "out"
    status = cli.main(["compare", "--motion", "sine", "--duration", "0.3", "--out", str(out),
                       "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert status == 0
    with (out / "metrics.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [(r["controller"], r["joint"]) for r in rows] == [
        (c, a) for c in ("afsmc", "pid", "smc") for a in AXES]
    for row in rows:
        figures = payload["controllers"][row["controller"]]
        axis = row["joint"]
        assert float(row["mae_rad"]) == pytest.approx(figures["mae"][axis], rel=CSV_RTOL)
        assert float(row["torque_rms_Nm"]) == pytest.approx(figures["torque_rms"][axis],
                                                            rel=CSV_RTOL)
        assert float(row["pointing_max_rad"]) == pytest.approx(figures["pointing_error_max"],
                                                               rel=CSV_RTOL)
        assert row["status"] == "ok" and row["at_limit_share"] == ""   # no torque limit
    side = json.loads((out / "metrics.csv.json").read_text())
    assert [c["name"] for c in side["columns"]] == list(rows[0])
    assert side["record"]["command"] == "compare"


def test_base_motion_statistics_in_the_comparison(capsys):
    status = cli.main(["compare", "--motion", "boat", "--duration", "2", "--controllers", "pid",
                       "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert status == 0
    stats = payload["base_motion"]
    motion = BoatMotion()
    t = np.arange(2001) * 1e-3              # the run's log, 1 kHz
    attitude = motion.attitude(t)
    w, dw = motion.rates(t)
    for k, axis in enumerate(AXES):
        assert stats["attitude_rad"]["rms"][axis] == pytest.approx(
            math.sqrt(np.mean(attitude[:, k] ** 2)), rel=1e-12)
        assert stats["attitude_rad"]["peak"][axis] == pytest.approx(np.max(np.abs(attitude[:, k])))
    for k, name in enumerate("pqr"):
        assert stats["rate_rad_s"]["rms"][name] == pytest.approx(math.sqrt(np.mean(w[:, k] ** 2)),
                                                                 rel=1e-12)
        assert stats["accel_rad_s2"]["peak"][name] == pytest.approx(np.max(np.abs(dw[:, k])))
    assert stats["sea"]["steepness"] == pytest.approx(2 * math.pi * 1.0 / (9.80665 * 25.0))
    status = cli.main(["compare", "--motion", "boat", "--duration", "2", "--controllers", "pid"])
    text = capsys.readouterr().out
    assert "attitude rms [deg]" in text and "steepness Hs/L_p = 1/39" in text


def test_the_motion_scales_with_hs_and_follows_steepness():
    """The hull follows the wave slope: twice Hs at the same Tp is twice the motion;
    Hs 2 m, Tp 7 s is about as steep as Hs 1 m, Tp 5 s and moves the hull alike."""
    t = np.linspace(0.0, 600.0, 60001)

    def roll_rms(hs: float, tp: float) -> float:
        config = config_from_dict({"motion": {"boat": {"hs": hs, "tp": tp}}})
        return base_motion_statistics(t, *BoatMotion(config.motion.boat).rates(t),
                                      BoatMotion(config.motion.boat).attitude(t))[
            "attitude_rad"]["rms"]["roll"]

    base = roll_rms(1.0, 5.0)
    assert roll_rms(2.0, 5.0) == pytest.approx(2 * base, rel=1e-12)   # linear in Hs
    ratio = sea_steepness(2.0, 7.0)["steepness"] / sea_steepness(1.0, 5.0)["steepness"]
    assert ratio == pytest.approx(50 / 49)
    assert roll_rms(2.0, 7.0) == pytest.approx(base, rel=0.15)
