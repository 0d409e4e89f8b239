"""`isp tune`: tuned gains beat the starting ones on the objective; files; `compare --tuned`."""
from __future__ import annotations

import json
import types

import numpy as np
import pytest

from isp_codegen import cli
from isp_codegen.analysis.fuzzy_usage import SETS, dominant_set, fuzzy_usage
from isp_codegen.analysis.tune import Objective, score, tune
from isp_codegen.config import Config, load_config
from isp_codegen.motion import motion_from_spec
from isp_codegen.params import AXES, AfsmcParams

#: A short tuning: 2 s of the sine motion, a dozen runs (a few seconds in all).
TUNE_MOTION, TUNE_DURATION, TUNE_BUDGET = "sine", "2", "12"
#: The tuned file, flown again, gives the J the tuner recorded: the same compiled
#: loop on the same inputs, so only the TOML round trip of the gains (repr of
#: doubles: exact) could move it.
REPLAY_RTOL = 1e-12


def _tune(tmp_path, capsys, controller: str) -> dict:
    out = tmp_path / f"tuned_{controller}.toml"
    status = cli.main(["tune", "--controller", controller, "--motion", TUNE_MOTION, "--duration",
                       TUNE_DURATION, "--budget", TUNE_BUDGET, "--out", str(out), "--json"])
    assert status == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("controller", ["pid", "afsmc"])
def test_tuned_gains_beat_the_papers_on_their_objective(controller, tmp_path, capsys):
    payload = _tune(tmp_path, capsys, controller)
    assert payload["evaluations"] == int(TUNE_BUDGET)
    assert payload["best"]["score"] < payload["start"]["score"]
    assert payload["start"]["score"] == pytest.approx(3 * 1.2)   # m (1 + W_TORQUE + W_CHATTER)
    assert min(payload["history"]) == payload["best"]["score"]
    for name in ("toml", "json"):
        assert (tmp_path / f"tuned_{controller}.{name}").exists()
    assert (tmp_path / f"tuned_{controller}_history.png").stat().st_size > 5_000

    # The written configuration reproduces the tuned score through `simulate`.
    config = Config()
    objective = Objective(controller, motion_from_spec(TUNE_MOTION), float(TUNE_DURATION), config)
    reference = objective.figures(getattr(config, controller))
    tuned = getattr(load_config(tmp_path / f"tuned_{controller}.toml"), controller)
    replay = score(objective.figures(tuned), reference)
    assert replay == pytest.approx(payload["best"]["score"], rel=REPLAY_RTOL)
    assert cli.main(["simulate", "--controller", controller, "--motion", "sine", "--duration",
                     "0.5", "--config", str(tmp_path / f"tuned_{controller}.toml")]) == 0


@pytest.mark.slow
def test_differential_evolution_is_seeded():
    runs = [tune("pid", motion_from_spec("sine"), 1.0, Config(), method="de", budget=10, seed=3)
            for _ in range(2)]
    assert runs[0].history == runs[1].history
    assert runs[0].best_score <= runs[0].start_score


def test_compare_tuned_adds_rows(tmp_path, capsys):
    for controller in ("pid", "afsmc"):
        _tune(tmp_path, capsys, controller)
    status = cli.main(["compare", "--motion", "sine", "--duration", "0.5", "--json",
                       "--tuned", str(tmp_path)])
    assert status == 0
    payload = json.loads(capsys.readouterr().out)
    assert list(payload["controllers"]) == ["afsmc", "pid", "smc", "tuned_pid", "tuned_afsmc"]
    assert set(payload["reduction_percent_tuned_afsmc_vs_tuned_pid"]) == set(AXES)
    assert "fuzzy_usage" in payload["controllers"]["tuned_afsmc"]


def test_compare_tuned_without_files_is_exit_2(tmp_path, capsys):
    status = cli.main(["compare", "--motion", "sine", "--duration", "0.3", "--tuned",
                       str(tmp_path)])
    assert status == 2
    assert capsys.readouterr().err.startswith("isp: error:")


@pytest.mark.parametrize("args", [
    ["--budget", "1"], ["--duration", "-1"], ["--out", "tuned.txt"], ["--torque-limit", "0"],
    ["--motion", "waves"], ["--method", "random"]])
def test_bad_input_is_exit_2_and_no_file(args, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    base = {"--controller": "pid", "--motion": "sine", "--duration": "1"}
    for flag, value in zip(args[::2], args[1::2]):
        base[flag] = value
    argv = ["tune", *[x for pair in base.items() for x in pair]]
    try:
        status = cli.main(argv)
    except SystemExit as exc:
        status = exc.code
    assert status == 2
    assert capsys.readouterr().err.strip().startswith("isp: error:")
    assert not any(tmp_path.rglob("*.toml"))


def test_dominant_set_changes_halfway_between_peaks():
    breakpoints = AfsmcParams().breakpoints[0]     # peaks -0.2, -0.1, 0, 0.1, 0.2
    s = np.array([-1.0, -0.16, -0.14, -0.04, 0.0, 0.06, 0.14, 0.16, 3.0])
    assert [SETS[k] for k in dominant_set(s, breakpoints)] == \
        ["NB", "NB", "NM", "ZO", "ZO", "PM", "PM", "PB", "PB"]


def test_fuzzy_usage_of_a_known_run():
    params = AfsmcParams()
    n = 10
    s = np.zeros((n, 3))
    s[:5, 0] = 0.04            # roll: half in ZO, all inside the linear region [-0.2, 0.2]
    s[5:, 0] = 0.3             # ... half saturated in PB
    sigma = np.outer(np.linspace(0, 1, n), [1.0, 2.0, 3.0])
    f = np.repeat(np.eye(3)[None], n, axis=0)
    f[-1, 0, 1] = 0.25
    run = types.SimpleNamespace(extras={"s": s}, states={"sigma": sigma, "f": f})
    usage = fuzzy_usage(run, params)
    roll = usage["joints"]["roll"]
    assert roll["set_share"]["ZO"] == 0.5 and roll["set_share"]["PB"] == 0.5
    assert roll["linear_share"] == 0.5 and roll["saturated_share"] == 0.5
    assert usage["joints"]["yaw"]["sigma_end"] == 3.0
    assert usage["f_max_change"] == 0.25
    for joint in AXES:
        assert sum(usage["joints"][joint]["set_share"].values()) == pytest.approx(1.0)


#: The tuner's starting run and simulate() with the same settings: the same loop, the
#: figures through JSON's shortest round-trip repr.
START_RTOL = 1e-12


def test_torque_limit_and_skip_reach_every_tuning_run(tmp_path, capsys):
    """`isp tune --torque-limit 0.005 --skip 0.2` measures its starting gains on the run
    that simulate() flies with every axis saturated at 0.005 N m, with the first 0.2 s left
    out: the same MAE, torque RMS and chattering per joint, which differ from the unlimited
    full run's. Catches either flag parsed but not passed to the runs (neither had an
    effect test)."""
    import dataclasses

    from isp_codegen.loop.simulate import simulate
    from isp_codegen.results.metrics import compute_metrics

    out = tmp_path / "tuned_pid.toml"
    status = cli.main(["tune", "--controller", "pid", "--motion", "sine", "--duration", "0.5",
                       "--budget", "2", "--torque-limit", "0.005", "--skip", "0.2",
                       "--out", str(out), "--json"])
    assert status == 0
    start = json.loads(capsys.readouterr().out)["start"]["figures"]
    config = Config()
    limited = dataclasses.replace(config, simulation=dataclasses.replace(
        config.simulation, torque_limit=np.full(3, 0.005)))
    expected = compute_metrics(simulate("pid", motion_from_spec("sine"), 0.5, limited), skip=0.2)
    plain = compute_metrics(simulate("pid", motion_from_spec("sine"), 0.5, config))
    for key in ("mae", "torque_rms", "chattering_motor"):
        for joint in AXES:
            assert start[key][joint] == pytest.approx(expected[key][joint], rel=START_RTOL)
            assert start[key][joint] != pytest.approx(plain[key][joint], rel=1e-3), (key, joint)
    assert max(start["torque_rms"].values()) <= 0.005


def test_method_and_seed_choose_the_search(tmp_path, capsys):
    """`--method de --seed S` searches by seeded differential evolution: the same seed
    gives the same history of J, another seed another one, and Nelder-Mead (the default)
    yet another, each within --budget runs. Catches --seed or --method parsed but not
    passed to the search (only a slow library test ran differential evolution)."""
    def history(*flags):
        out = tmp_path / "tuned_pid.toml"
        status = cli.main(["tune", "--controller", "pid", "--motion", "sine", "--duration",
                           "0.1", "--budget", "3", "--out", str(out), "--json", *flags])
        assert status == 0
        payload = json.loads(capsys.readouterr().out)
        assert payload["evaluations"] == 3
        return payload["method"], payload["history"]

    first = history("--method", "de", "--seed", "3")
    assert first[0] == "de"
    assert history("--method", "de", "--seed", "3") == first
    assert history("--method", "de", "--seed", "4")[1] != first[1]
    default = history()
    assert default[0] == "nelder-mead" and default[1] != first[1]


#: J worked by hand against score(): a sum of nine ratios, rounding only.
SCORE_RTOL = 1e-14


def test_score_of_figures_worked_by_hand():
    """J = sum_i mae_i / mae0_i + 0.1 sum_i torque_i / torque0_i + 0.1 sum_i chatter_i /
    chatter0_i, a still axis (reference 0) adding nothing: ratios 2, 3, 4 on the error,
    5, 6, 7 on the torque and 8, 9 (the third axis still) on the chattering give
    9 + 0.1 * 18 + 0.1 * 17 = 12.5. Catches the weights applied other than as factors
    (at the start every ratio is 1, where w * 1 = w ** 1)."""
    reference = np.array([[1.0, 2.0, 0.5], [1.0, 1.0, 2.0], [0.5, 1.0, 0.0]])
    ratios = np.array([[2.0, 3.0, 4.0], [5.0, 6.0, 7.0], [8.0, 9.0, 0.0]])
    figures = ratios * reference
    figures[2, 2] = 3.0         # a still axis's figure is not a ratio to anything
    assert score(figures, reference) == pytest.approx(12.5, rel=SCORE_RTOL)


def test_progress_reports_each_run_and_the_best_so_far():
    """``tune(progress=...)`` is called after every run with the number of runs so far
    and the lowest J up to then: the running minimum of the history (NumPy's). Catches
    the callback not called when given."""
    calls = []
    result = tune("pid", motion_from_spec("sine"), 0.1, Config(), budget=3,
                  progress=lambda runs, best: calls.append((runs, best)))
    best_so_far = np.minimum.accumulate(result.history)
    assert calls == [(k + 1, float(j)) for k, j in enumerate(best_so_far)]
    assert len(calls) == 3


#: Either side of the step at which the RK4 limit meets STEP_SAFETY times the step,
#: this far (relative) from it: clear of the boundary's and the eigenvalues' rounding.
GATE_SIDE = 0.05
#: The gate's run and simulate() with the same settings: the same compiled loop on the
#: same inputs, rounding only.
SAME_LOOP_RTOL = 1e-12


def test_a_continuous_law_is_gated_by_its_rk4_step_not_a_sample_period():
    """With controller_rate = 0, pid flies continuous: a candidate is flown when RK4's
    largest stable step for its fastest pole, 2.785 / |lambda| (lambda from NumPy's
    eigenvalues of the linearized loop; it is real), is at least STEP_SAFETY times the
    step, and not flown past that. The zero-order hold's limit (0.72 of RK4's here)
    does not apply: just below the gate a run is flown and gives simulate()'s figures.
    Catches a continuous law gated as a sampled one."""
    from dataclasses import replace

    from isp_codegen.analysis.linearize import linearize_config
    from isp_codegen.analysis.rk4 import RK4_REAL_LIMIT
    from isp_codegen.analysis.tune import STEP_SAFETY
    from isp_codegen.loop.simulate import simulate
    from isp_codegen.results.metrics import compute_metrics

    config = Config()
    assert config.simulation.controller_rate == 0
    linear = linearize_config("pid", config)
    keep = linear.moving()
    poles = np.linalg.eigvals(linear.A[np.ix_(keep, keep)])
    fastest = poles[np.argmax(np.abs(poles))]
    assert fastest.imag == 0.0
    limit = RK4_REAL_LIMIT / abs(fastest)
    motion, duration = motion_from_spec("sine"), 0.05
    for side, flown in ((1 - GATE_SIDE, True), (1 + GATE_SIDE, False)):
        step = side * limit / STEP_SAFETY
        run_config = replace(config, simulation=replace(config.simulation, step=step))
        figures = Objective("pid", motion, duration, run_config).figures(config.pid)
        if not flown:
            assert figures is None, step
            continue
        metrics = compute_metrics(simulate("pid", motion, duration, run_config))
        expected = [[metrics[key][j] for j in AXES] for key in ("mae", "torque_rms",
                                                                "chattering_motor")]
        assert figures == pytest.approx(np.array(expected), rel=SAME_LOOP_RTOL), step


class _FlatObjective:
    """Stands in for the closed-loop objective: every candidate of pid's 9 gains scores 1."""

    def __init__(self, controller, motion, duration, config, skip=0.0, gimbal=None):
        self.start = np.ones(9)
        self.reference = np.ones((3, 3))
        self.history: list[float] = []
        self.best = (np.inf, self.start, None, None)

    def __call__(self, log_ratio):
        self.history.append(1.0)
        if self.best[0] > 1.0:
            self.best = (1.0, self.start * np.exp(log_ratio), None, self.reference)
        return 1.0


def test_differential_evolution_sizes_its_population_to_the_budget(monkeypatch):
    """Differential evolution's population is the largest that lets the start, the first
    population and one generation fit in the budget. On a flat objective (every score
    equal) the search has converged after its first generation and stops there, so its
    runs show that size: with 9 gains and a budget of 37, two members per gain, 18,
    and 1 + 18 + 18 = 37 runs. Catches a population one member per gain short (1 + 9 +
    9 = 19 runs, 18 of the budget never used)."""
    import isp_codegen.analysis.tune as tune_module

    monkeypatch.setattr(tune_module, "Objective", _FlatObjective)
    result = tune("pid", None, 1.0, Config(), method="de", budget=37, seed=1)
    assert result.evaluations == 37


def test_an_unwritable_output_is_refused_before_the_runs(tmp_path, capsys, monkeypatch):
    """--out onto a folder in the way stops at once (exit 2, one line naming it), not
    after the budget's runs; the default out/ folder is made."""
    import isp_codegen.analysis.tune as tune_module

    flown = []

    class Flown(Exception):
        """The stand-in tuner was reached: every check before it passed."""

    def stand_in(*args, **kwargs):
        flown.append(args)
        raise Flown

    monkeypatch.setattr(tune_module, "tune", stand_in)
    (tmp_path / "in_the_way.toml").mkdir()
    status = cli.main(["tune", "--controller", "pid", "--motion", "sine", "--duration", "0.1",
                       "--out", str(tmp_path / "in_the_way.toml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and flown == []
    assert len(err) == 1 and "in_the_way.toml: is a directory" in err[0]
    monkeypatch.chdir(tmp_path)
    with pytest.raises(Flown):
        cli.main(["tune", "--controller", "pid", "--motion", "sine", "--duration", "0.1"])
    assert (tmp_path / "out").is_dir() and len(flown) == 1
