"""`isp sweep`: bodies drawn as a whole, the sensitivity ranking, and the figures' axes."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import pearsonr, rankdata

from isp_codegen.cli import main
from isp_codegen.config import config_from_dict, tomllib
from isp_codegen.errors import UserError
from isp_codegen.gimbal.gimbal_model import gimbal_model
from isp_codegen.params import PAPER_INERTIA
from isp_codegen.studies import sweep_bodies
from isp_codegen.studies.sweep import (
    draw_values,
    readable_value_axis,
    run_joint_tables,
    run_overrides_config,
    sweep_from_dict,
)
from isp_codegen.studies.sweep_sensitivity import rank_parameters, sensitivity_table

#: Draws of the +-20 % test: the issue's 200.
N_DRAWS = 200
#: Two columns' float products of one factor and a base value: exact to a few ulps.
FACTOR_RTOL = 1e-12


def _sweep(text: str, folder: Path = Path(".")):
    return sweep_from_dict(tomllib.loads(text), folder)


def _paper_inertia_sweep(distribution: str) -> str:
    return f"""
[sweep]
controllers = ["pid"]
runs = {N_DRAWS}
seed = 1
[sweep.vary]
"gimbal.inertia" = {{ {distribution} = 0.2 }}
"""


def _invalid_draws(sweep) -> int:
    invalid = 0
    for d in range(sweep.runs):
        try:
            config_from_dict(run_overrides_config(sweep, 0, d), source=f"draw {d}")
        except UserError:
            invalid += 1
    return invalid


# --- bodies drawn as a whole ---------------------------------------------------------------

def test_the_paper_bodies_scaled_as_a_whole_are_always_bodies():
    sweep = _sweep(_paper_inertia_sweep("scale_uniform"))
    assert _invalid_draws(sweep) == 0
    factors = []
    for d in range(N_DRAWS):
        drawn = np.array(draw_values(sweep, d)["gimbal.inertia"]) / np.array(PAPER_INERTIA)
        per_body = drawn.reshape(3, 3)   # one factor per body: I_R*, I_P*, I_Y*
        np.testing.assert_allclose(per_body, per_body[:, :1].repeat(3, axis=1),
                                   rtol=FACTOR_RTOL)
        factors.append(per_body[:, 0])
    factors = np.array(factors)
    assert np.all((factors >= 0.8) & (factors <= 1.2))
    # Each body its own factor, spread over the range (not one factor for all three).
    assert not np.allclose(factors[:, 0], factors[:, 1])
    assert factors.min() < 0.82 and factors.max() > 1.18


def test_each_moment_drawn_on_its_own_still_breaks_the_paper_bodies_as_before():
    # The yaw body (I_Yx 6.55e-3 <= I_Yy + I_Yz 6.92e-3) is within 6 % of a flat plate:
    # +-20 % on each moment breaks it in 122 of these 200 draws (seed 1).
    sweep = _sweep(_paper_inertia_sweep("relative_uniform"))
    assert _invalid_draws(sweep) == 122


def test_scale_normal_keeps_the_factor_positive_and_one_per_body():
    sweep = _sweep(_paper_inertia_sweep("scale_normal").replace("0.2", "0.3"))
    assert _invalid_draws(sweep) == 0
    drawn = np.array(draw_values(sweep, 7)["gimbal.inertia"]) / np.array(PAPER_INERTIA)
    np.testing.assert_allclose(drawn.reshape(3, 3), drawn.reshape(3, 3)[:, :1].repeat(3, 1),
                               rtol=FACTOR_RTOL)


def test_a_gimbal_files_body_scaled_as_a_whole_keeps_its_products_of_inertia():
    text = """
[sweep]
controllers = ["pid"]
runs = 200
seed = 2
gimbal = "pan-tilt"
[sweep.vary]
"joint.tilt.inertia" = { scale_uniform = 0.2 }
"""
    sweep = _sweep(text)
    nominal = gimbal_model("pan-tilt").description
    tilt = np.array(next(j for j in nominal.joints if j.name == "tilt").to_dict()["inertia"])
    for d in range(sweep.runs):
        drawn = np.array(draw_values(sweep, d)["joint.tilt.inertia"])
        factor = drawn[0] / tilt[0]
        assert 0.8 <= factor <= 1.2
        np.testing.assert_allclose(drawn, factor * tilt, rtol=FACTOR_RTOL, atol=0.0)
        # The gimbal file's own checks (triangle inequality, positive definite) pass.
        sweep_bodies.drawn_gimbal(nominal, run_joint_tables(sweep, 0, d), source=f"draw {d}")


@pytest.mark.parametrize("arg", [1.0, -0.1, "0.2", [0.1]])
def test_a_scale_outside_zero_to_one_is_refused_naming_the_key(arg):
    text = _paper_inertia_sweep("scale_uniform").replace("0.2", json.dumps(arg))
    with pytest.raises(UserError, match=r"sweep.vary.gimbal.inertia: scale_uniform"):
        _sweep(text)


# --- the ranking ---------------------------------------------------------------------------

def _synthetic(n: int = 60, seed: int = 5):
    rng = np.random.default_rng(seed)
    drives = rng.uniform(0.0, 1.0, n)
    weak = rng.uniform(0.0, 1.0, n)
    noise = rng.uniform(0.0, 1.0, n)
    # A monotone but not linear effect of `drives`, a tenth of it from `weak`.
    metric = np.exp(4 * drives) + 5 * weak + rng.normal(0, 0.1, n)
    return drives, weak, noise, metric


def test_the_parameter_that_drives_a_metric_ranks_first_and_the_rest_follow():
    drives, weak, noise, metric = _synthetic()
    ranked = rank_parameters({"noise": list(noise), "weak": list(weak), "drives": list(drives),
                              "fixed": [3.0] * drives.size}, list(metric))
    names = [e["parameter"] for e in ranked["ranking"]]
    assert names[0] == "drives" and ranked["ranking"][0]["spearman"] > 0.9
    assert ranked["ranking"][0]["p_value"] < 1e-10
    assert set(names) == {"drives", "weak", "noise"}
    noise_entry = next(e for e in ranked["ranking"] if e["parameter"] == "noise")
    assert noise_entry["p_value"] > 0.01     # seeded: no relation, and the test says so
    assert ranked["constant"] == ["fixed"] and ranked["n"] == drives.size
    # The bootstrap interval holds its rho, and tells the driver from the noise.
    for entry in ranked["ranking"]:
        lo, hi = entry["ci95"]
        assert lo <= entry["spearman"] <= hi, entry
    assert ranked["ranking"][0]["ci95"][0] > 0.8
    assert noise_entry["ci95"][0] < 0 < noise_entry["ci95"][1]


def test_ties_take_average_ranks():
    rng = np.random.default_rng(9)
    levels = rng.integers(0, 4, 40).astype(float)   # many ties
    metric = levels + rng.normal(0, 0.5, 40)
    ranked = rank_parameters({"level": list(levels)}, list(metric))
    expected = pearsonr(rankdata(levels), rankdata(metric))[0]
    assert ranked["ranking"][0]["spearman"] == pytest.approx(expected, rel=1e-12)


def test_columns_one_factor_drew_are_one_entry_and_constant_metrics_say_so():
    drives, _, _, metric = _synthetic()
    ranked = rank_parameters({"body.0": list(2 * drives), "body.1": list(7 * drives),
                              "body.2": list(0 * drives)}, list(metric))
    assert [e["parameter"] for e in ranked["ranking"]] == ["body.0"]
    assert ranked["ranking"][0]["same_as"] == ["body.1"] and ranked["constant"] == ["body.2"]
    assert rank_parameters({"a": list(drives)}, [1.0] * drives.size) == \
        {"n": drives.size, "constant": True}
    assert rank_parameters({"a": [1, 2]}, [1.0, 2.0])["too_few_runs"]


def test_the_table_names_the_strongest_parameters():
    drives, weak, noise, metric = _synthetic()
    ranked = rank_parameters({"noise": list(noise), "drives": list(drives)}, list(metric))
    text = sensitivity_table({"pid": {"mae_tilt": ranked, "pointing_max": {"n": 60,
                                                                          "constant": True}}})
    line = next(t for t in text.splitlines() if "mae_tilt" in t)
    assert line.split()[1] == "drives" and "*" in line.split()[2]
    assert "constant" in next(t for t in text.splitlines() if "pointing_max" in t)


# --- the axes ------------------------------------------------------------------------------

def _labels(ax) -> list[str]:
    ax.figure.canvas.draw()
    lo, hi = ax.get_ylim()
    return [t.get_text() for t in ax.get_yticklabels()
            if t.get_text() and lo <= t.get_position()[1] <= hi]


@pytest.mark.parametrize("values, scale", [
    ([2.1e-4, 2.6e-4, 3.4e-4, 4.4e-4], "linear"),   # less than a decade: linear
    ([1.3e-4, 6e-4, 4e-3, 2.2e-2], "log"),          # two decades: log, 1-2-5 ticks
    ([1e-7, 1e-5, 3e-3, 2e-1], "log"),              # six decades: log, a tick a decade
])
def test_every_value_axis_has_several_labelled_ticks(values, scale):
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.boxplot([values])
    readable_value_axis(ax, values)
    assert ax.get_yscale() == scale
    assert len(_labels(ax)) >= 3, _labels(ax)
    plt.close(fig)


# --- a sweep end to end ------------------------------------------------------------------

distributed = pytest.importorskip("distributed")

#: A two-axis gimbal the other tests do not fly: a heavy, imbalanced tilt body on a boat.
#: The tilt body's centre of mass off its axis (joint.tilt.com.0) loads the tilt joint
#: with gravity as the boat rolls; the pan body's inertia and the pid-irrelevant afsmc
#: gain are drawn beside it.
CAMERA = """
name = "camera-turret"
description = "a heavier pan-tilt camera, for the sensitivity test"
stabilize = "direction"
los_axis = "x"
gravity = 9.81

[[joint]]
name = "pan"
axis = "z"
mass = 1.2
com = [0.0, 0.0, -0.02]
inertia = [4.0e-3, 4.0e-3, 6.0e-3, 0.0, 0.0, 0.0]
viscous = 0.01
coulomb = 0.005

[[joint]]
name = "tilt"
axis = "y"
mass = 0.6
com = [0.002, 0.0, 0.0]
inertia = [1.0e-3, 1.5e-3, 1.5e-3, 0.0, 0.0, 0.0]
viscous = 0.005
coulomb = 0.003
"""

TILT_SWEEP = """
[sweep]
controllers = ["pid"]
motion = "boat"
duration = 0.4
runs = 10
seed = 11
gimbal = "camera.toml"
[sweep.vary]
"joint.tilt.com.0" = { uniform = [0.0, 0.02] }
"joint.pan.inertia" = { scale_uniform = 0.2 }
"afsmc.c.0" = { normal = [30.0, 2.0] }
"""


@pytest.fixture(scope="module")
def tilt_sweep(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sensitivity")
    (folder / "camera.toml").write_text(CAMERA)
    (folder / "sweep.toml").write_text(TILT_SWEEP)
    return folder


def test_the_sweep_says_which_parameter_drives_the_tilt_error(tilt_sweep, capsys):
    out = tilt_sweep / "out"
    code = main(["sweep", str(tilt_sweep / "sweep.toml"), "--out", str(out), "--workers", "1"])
    printed = capsys.readouterr().out
    assert code == 0, printed
    summary = json.loads((out / "summary.json").read_text())
    tilt = summary["sensitivity"]["pid"]["mae_tilt"]
    assert tilt["n"] == 10
    first = tilt["ranking"][0]
    assert first["parameter"] == "joint.tilt.com.0" and first["spearman"] > 0.8, tilt
    # The pan body's six components, scaled by one factor: one entry (its zero products
    # of inertia stay zero: constant).
    pan = next(e for e in tilt["ranking"] if e["parameter"].startswith("joint.pan.inertia"))
    assert len(pan["same_as"]) == 2
    assert {"joint.pan.inertia.3", "joint.pan.inertia.4", "joint.pan.inertia.5"} \
        <= set(tilt["constant"])
    line = next(t for t in printed.splitlines() if t.strip().startswith("mae_tilt"))
    assert line.split()[1] == "joint.tilt.com.0"
    for name in ("pointing.png", "sensitivity.png", "mae_distributions.png"):
        assert (out / name).stat().st_size > 10_000, name
    with (out / "runs.csv").open() as handle:
        assert all(r["status"] == "ok" for r in csv.DictReader(handle))


def test_the_guides_example_sweep_draws_only_bodies():
    # The sweeps guide's first sweep ("Many runs: isp sweep"), its grid's first point and
    # 200 of its draws: inertia +-20 % written as the guide says, none of them invalid.
    guide = (Path(__file__).resolve().parents[1] / "docs" / "guide" / "sweeps.md").read_text(
        encoding="utf-8")
    section = guide[guide.index("## Many runs: `isp sweep`"):]
    example = section[section.index("```toml") + len("```toml"):section.index("```\n", 8)]
    assert '"gimbal.inertia" = { scale_uniform = 0.2 }' in example
    sweep = _sweep(example.replace("runs = 100", f"runs = {N_DRAWS}"))
    assert sweep.runs == N_DRAWS and _invalid_draws(sweep) == 0
