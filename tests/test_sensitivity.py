"""`isp sensitivity`: the comparison moves with f0 and sigma0 as the equivalent gains say."""
from __future__ import annotations

import json

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.analysis.sensitivity import format_sensitivity, sensitivity
from isp_codegen.config import Config
from isp_codegen.motion import motion_from_spec
from isp_codegen.results.metrics import compute_metrics

#: Short runs: the ordering of the errors shows within a second of the sine motion.
DURATION = 1.0


def test_a_stiffer_equivalent_pd_tracks_better():
    variants = (("f0 = 0", 0.0, 0.0), ("f0 = I", 1.0, 0.0), ("sigma0 = 1", 1.0, 1.0))
    payload = sensitivity(motion_from_spec("sine"), DURATION, Config(), variants)
    mae = np.array([[v["mae"][j] for j in ("roll", "pitch", "yaw")] for v in payload["variants"]])
    # kd = a + sigma0 + f0 k grows down the list on every axis, and the error falls.
    assert np.all(np.diff(mae, axis=0) < 0)
    steps = [v["max_stable_rk4_step_s"] for v in payload["variants"]]
    assert steps[0] > steps[1] > steps[2]


def test_a_variant_past_the_step_limit_is_flown_at_half_the_step_or_reported_diverged():
    """f0 = 3 I puts the linearized loop's stable RK4 step (7.0e-5 s) between h/2 and h:
    it diverges in the integrator only, and its row is the run at h/2, the same figures
    as simulate's at that step, saying so. f0 = 20 I (1.1e-5 s) diverges at h/2 too: the
    loop's, reported as diverged."""
    from dataclasses import replace

    from isp_codegen.loop.simulate import simulate

    config = Config()
    h = config.simulation.step
    payload = sensitivity(motion_from_spec("sine"), DURATION, config,
                          (("f0 = 3 I", 3.0, 0.0), ("f0 = 20 I", 20.0, 0.0)))
    integrator, loop = payload["variants"]
    assert h / 2 < integrator["max_stable_rk4_step_s"] < h
    assert integrator["divergence"]["verdict"] == "integrator" and integrator["step_s"] == h / 2
    at_half = replace(config, afsmc=replace(config.afsmc, f0=3.0 * np.eye(3)))
    expected = compute_metrics(simulate("afsmc", motion_from_spec("sine"), DURATION, at_half,
                                        step=h / 2,
                                        log_every=2 * config.simulation.log_every))["mae"]
    assert integrator["mae"] == pytest.approx(expected, rel=SAME_RUN_RTOL)
    assert integrator["convergence"]["status"] == "ok"
    assert "completes at 5e-05 s" in format_sensitivity(payload, "sine", DURATION)
    assert loop["max_stable_rk4_step_s"] < h / 2
    assert loop["diverged"] and "diverges at half the step" in loop["diverged"]
    assert all(v is None for v in loop["mae"].values())


def test_cli_json(capsys):
    assert cli.main(["sensitivity", "--motion", "sine", "--duration", "0.3", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["variants"][0]["label"].startswith("f0 = I")
    assert set(payload["pid_mae"]) == {"roll", "pitch", "yaw"}


@pytest.mark.parametrize("args", [["--duration", "0"], ["--motion", "waves"]])
def test_bad_input_is_exit_2(args, capsys):
    base = {"--motion": "sine", "--duration": "1"}
    base.update(dict(zip(args[::2], args[1::2])))
    assert cli.main(["sensitivity", *[x for kv in base.items() for x in kv]]) == 2
    assert capsys.readouterr().err.strip().startswith("isp: error:")


#: The command's runs and simulate() with the same settings: the same loop, the figures
#: through JSON's shortest round-trip repr.
SAME_RUN_RTOL = 1e-12


def test_each_variant_is_afsmc_flown_with_its_f0_and_sigma0_and_the_configs_skip(tmp_path,
                                                                                 capsys):
    """Every row of `isp sensitivity` is afsmc flown with f0 = scale x I and sigma0 on each
    axis, measured with the config's [metrics] skip (0.1 s here), against PID measured
    alike; its reduction is 100 (1 - MAE_afsmc / MAE_pid) per joint. Catches a variant
    flown with the default f0 or sigma0, the skip ignored, and the reduction's ratio
    inverted."""
    import dataclasses

    from isp_codegen.config import load_config
    from isp_codegen.loop.simulate import simulate
    from isp_codegen.results.metrics import compute_metrics

    path = tmp_path / "skip.toml"
    path.write_text("[metrics]\nskip = 0.1\n")
    assert cli.main(["sensitivity", "--motion", "sine", "--duration", "0.3", "--config",
                     str(path), "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    config = load_config(path)
    motion = motion_from_spec("sine", config)
    pid = compute_metrics(simulate("pid", motion, 0.3, config), skip=0.1)["mae"]
    assert payload["pid_mae"] == pytest.approx(pid, rel=SAME_RUN_RTOL)
    unskipped = compute_metrics(simulate("pid", motion, 0.3, config))["mae"]
    assert payload["pid_mae"]["roll"] != pytest.approx(unskipped["roll"], rel=1e-3)
    maes = set()
    for row in payload["variants"]:
        params = dataclasses.replace(config.afsmc, f0=row["f0_scale"] * np.eye(3),
                                     sigma0=np.full(3, row["sigma0"]))
        run = simulate("afsmc", motion, 0.3, dataclasses.replace(config, afsmc=params))
        mae = compute_metrics(run, skip=0.1)["mae"]
        assert row["mae"] == pytest.approx(mae, rel=SAME_RUN_RTOL), row["label"]
        for joint in ("roll", "pitch", "yaw"):
            assert row["reduction_percent"][joint] == pytest.approx(
                100 * (1 - mae[joint] / pid[joint]), rel=SAME_RUN_RTOL)
        maes.add(round(mae["roll"], 12))
    assert len(maes) == len(payload["variants"])    # each variant flies its own gains


#: What each label of the default table says it flies: (f0 as a multiple of I, sigma0);
#: a gain the label leaves out is the config's default (f0 = I, sigma0 = 0).
LABELLED_GAINS = {
    "f0 = I, sigma0 = 0 (default)": (1.0, 0.0),
    "f0 = 0": (0.0, 0.0),
    "f0 = 0.5 I": (0.5, 0.0),
    "f0 = 2 I": (2.0, 0.0),
    "sigma0 = 1": (1.0, 1.0),
    "f0 = 0, sigma0 = 1": (0.0, 1.0),
}


def test_each_default_variant_flies_the_gains_its_label_names():
    """Each row of the default table has the MAE of afsmc flown with the f0 and sigma0
    its label names (written out above; the config's default sigma0 is 0), and reports
    those gains. Catches a row whose numbers disagree with its label, which a re-run
    from the row's own reported gains cannot see."""
    import dataclasses

    from isp_codegen.loop.simulate import simulate
    from isp_codegen.results.metrics import compute_metrics

    config, duration = Config(), 0.3
    assert np.all(config.afsmc.sigma0 == 0.0) and np.all(config.afsmc.f0 == np.eye(3))
    motion = motion_from_spec("sine", config)
    payload = sensitivity(motion, duration, config)
    assert [row["label"] for row in payload["variants"]] == list(LABELLED_GAINS)
    for row in payload["variants"]:
        f0_scale, sigma0 = LABELLED_GAINS[row["label"]]
        assert (row["f0_scale"], row["sigma0"]) == (f0_scale, sigma0), row["label"]
        params = dataclasses.replace(config.afsmc, f0=f0_scale * np.eye(3),
                                     sigma0=np.full(3, sigma0))
        run = simulate("afsmc", motion, duration, dataclasses.replace(config, afsmc=params))
        mae = compute_metrics(run, skip=config.metrics.skip)["mae"]
        assert row["mae"] == pytest.approx(mae, rel=SAME_RUN_RTOL), row["label"]
