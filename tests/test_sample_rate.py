"""`isp sample-rate`: what each flag and the config's [hardware] hand to the search.

The search itself (isp_codegen.board.sample_rate.slowest_sample_rate) takes minutes; here it
is replaced by a recorder, so that these tests check what the command asks of it and
the continuous reference it measures, in well under a second.
"""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.board import sample_rate as search
from isp_codegen.config import CONTROLLER_HARDWARE_KEYS, SMALL_GIMBAL, HardwareSettings, load_config
from isp_codegen.loop.simulate import simulate
from isp_codegen.motion import motion_from_spec
from isp_codegen.results.metrics import compute_metrics

#: The command's continuous run and simulate() with the same settings: the same loop,
#: the figures through JSON's shortest round-trip repr.
SAME_RUN_RTOL = 1e-12


def _record(monkeypatch) -> list[tuple]:
    calls = []

    def slowest(controller, hardware, motion, duration, config=None, sensors="", report=None,
                gimbal=None):
        assert gimbal is not None and gimbal.is_paper   # --gimbal's default, passed on
        calls.append((controller, sensors, hardware, motion.name, duration, config))
        return search.SlowestRate(controller, sensors, 1000.0, 1e-3, ())

    monkeypatch.setattr(search, "slowest_sample_rate", slowest)
    return calls


def _same(a: HardwareSettings, b: HardwareSettings) -> bool:
    """Field by field (the gyro bias is an array)."""
    return all(np.array_equal(getattr(a, f.name), getattr(b, f.name))
               for f in dataclasses.fields(HardwareSettings))


@pytest.mark.parametrize("hardware_section", [True, False])
def test_flags_and_the_hardware_section_reach_the_search(hardware_section, monkeypatch,
                                                         tmp_path, capsys):
    """--controller (repeated) picks the controllers in order, --motion and --duration go
    to every search, each controller is searched with ideal sensors, the small-gimbal
    preset and, only when the config sets [hardware], the config's sensors; the
    continuous reference is simulate() at the search's plant step with the config's
    gains (PID's kp changed here). Catches a flag or the config ignored and the config's
    sensors dropped or always added."""
    calls = _record(monkeypatch)
    path = tmp_path / "board.toml"
    text = "[pid]\nkp = [4.0, 7.0, 9.0]\n"
    if hardware_section:
        text += ("[hardware]\nencoder_counts = 8192\ngyro_bias = [1e-3, -2e-3, 5e-4]\n"
                 "derivative_filter = 300.0\ncontroller_notch_frequency = [150.0, 0.0, 0.0]\n")
    path.write_text(text)
    status = cli.main(["sample-rate", "--controller", "smc", "--controller", "pid", "--motion",
                       "sine", "--duration", "0.05", "--config", str(path), "--json"])
    assert status == 0
    payload = json.loads(capsys.readouterr().out)
    config = load_config(path)
    sets = ["ideal", "small-gimbal"] + (["config"] if hardware_section else [])
    assert [(c[0], c[1]) for c in calls] == [(c, s) for c in ("smc", "pid") for s in sets]
    # Every set flies the config's controller (its filters and notch) on its own sensors.
    own = {key: getattr(config.hardware, key) for key in CONTROLLER_HARDWARE_KEYS}
    sensors = {"ideal": dataclasses.replace(HardwareSettings(), **own),
               "small-gimbal": dataclasses.replace(SMALL_GIMBAL, **own),
               "config": config.hardware}
    for _, name, hardware, motion, duration, used in calls:
        assert _same(hardware, sensors[name]) and motion == "sine" and duration == 0.05
        assert list(used.pid.kp) == [4.0, 7.0, 9.0]
        assert hardware.derivative_filter == (300.0 if hardware_section else 0.0)
        assert hardware.encoder_counts == (8192 if name == "config" else
                                           sensors[name].encoder_counts)
    if hardware_section:
        assert sensors["config"].encoder_counts == 8192
        assert SMALL_GIMBAL.encoder_counts != 8192 and HardwareSettings().encoder_counts != 8192
    assert [r["controller"] for r in payload["results"]] == [c[0] for c in calls]
    expected = compute_metrics(simulate("pid", motion_from_spec("sine", config), 0.05, config,
                                        step=search.BASE_STEP, log_every=search.LOG_EVERY))
    continuous = payload["continuous"]["pid"]
    assert continuous["mae"] == pytest.approx(expected["mae"], rel=SAME_RUN_RTOL)
    assert continuous["pointing_max"] == pytest.approx(expected["pointing_error_max"],
                                                       rel=SAME_RUN_RTOL)


def test_a_probe_holds_when_its_pointing_error_is_within_the_threshold():
    """One probe at 10 kHz: it holds with no threshold (the fastest rate's own probe), and
    against a threshold just above its pointing error, not just below it."""
    config = load_config(None)
    motion = motion_from_spec("sine", config)
    hardware = config.hardware
    free = search._probe("pid", 10, hardware, motion, 0.05, config, None)
    assert free.holds and free.pointing_max > 0 and free.rate_hz == pytest.approx(1e4)
    above = search._probe("pid", 10, hardware, motion, 0.05, config, 1.001 * free.pointing_max)
    below = search._probe("pid", 10, hardware, motion, 0.05, config, 0.999 * free.pointing_max)
    assert above.holds and not below.holds
    assert above.pointing_max == free.pointing_max == below.pointing_max   # seeded: the same run
