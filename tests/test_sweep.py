"""`isp sweep`: the sweep file, the draws, the table, resume, reproduction, and Dask clusters."""
from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from isp_codegen.cli import main
from isp_codegen.config import Config, config_from_dict, load_config
from isp_codegen.config_toml import default_toml
from isp_codegen.errors import UserError
from isp_codegen.studies.sweep import (
    load_sweep,
    plan,
    run_config,
    run_sweep,
    sweep_from_dict,
)

distributed = pytest.importorskip("distributed")

#: A row and `isp simulate` of its parameters fly the same steps in the same order:
#: only the text round trip of the floats (repr, exact) lies between them.
REPRODUCE_RTOL = 1e-12

SWEEP = """
[sweep]
controllers = ["afsmc", "pid"]
motion = "boat"
duration = 0.2
runs = 3
seed = 4
[sweep.vary]
"gimbal.inertia" = { relative_uniform = 0.02 }
"gimbal.coulomb" = { uniform = [0.005, 0.02] }
"motion.boat.seed" = { integers = [0, 1000] }
"afsmc.c.2" = { normal = [30.0, 2.0] }
[sweep.grid]
"afsmc.a" = [[0.5, 0.5, 0.5], [1.0, 1.0, 1.0]]
"""


def _write(tmp_path: Path, text: str = SWEEP, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _sweep(text: str = SWEEP, **kwargs):
    from isp_codegen.config import tomllib  # tomli on Python 3.10
    return sweep_from_dict(tomllib.loads(text), **kwargs)


@pytest.fixture(scope="module")
def client():
    """One local cluster of two worker processes for the module's sweeps."""
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
    with distributed.Client(cluster) as c:
        yield c
    cluster.close()


@pytest.fixture(scope="module")
def finished(tmp_path_factory, client):
    """The example sweep, flown once, uninterrupted."""
    folder = tmp_path_factory.mktemp("sweep")
    path = _write(folder)
    outcome = run_sweep(load_sweep(path), folder / "out", client=client)
    return path, folder / "out", outcome


# --- the sweep file and the draws ----------------------------------------------------------

def test_the_runs_are_numbered_grid_point_draw_controller():
    sweep = _sweep()
    runs = plan(sweep)
    assert sweep.n_runs == len(runs) == 2 * 3 * 2
    assert [(r.grid_point, r.draw, r.controller) for r in runs[:4]] == \
        [(0, 0, "afsmc"), (0, 0, "pid"), (0, 1, "afsmc"), (0, 1, "pid")]
    assert runs[6].grid_point == 1 and runs[6].draw == 0


def test_draws_are_seeded_shared_across_controllers_and_within_their_bounds():
    # +-2% in the other tests keeps every drawn body a rigid body; +-20% here, as in
    # the contract's example, to see both the spread and the refused draws.
    wide = SWEEP.replace("runs = 3", "runs = 200").replace("relative_uniform = 0.02",
                                                          "relative_uniform = 0.2")
    sweep = _sweep(wide)
    base = np.array(Config().gimbal.inertia)
    runs = [r for r in plan(sweep) if r.grid_point == 0]
    configs, impossible = [], 0
    for r in runs:
        try:
            configs.append((r, run_config(sweep, r.run)))
        except UserError as exc:
            # Table 2's bodies are close to the triangle inequality of inertia (the yaw
            # body's I_Yx = 6.55e-3 against I_Yy + I_Yz = 6.92e-3, within 6%), so +-20%
            # drawn independently on each moment gives, about half the time, a body no
            # rigid body can be: such a draw is refused by name (an `invalid` row).
            assert "larger than the sum of the body's other two" in str(exc)
            impossible += 1
    assert 0 < impossible < 0.75 * len(runs)
    afsmc = [c for r, c in configs if r.controller == "afsmc"]
    pid = [c for r, c in configs if r.controller == "pid"]
    afsmc_draws = {r.draw for r, _ in configs if r.controller == "afsmc"}
    pid_draws = {r.draw for r, _ in configs if r.controller == "pid"}
    assert afsmc_draws == pid_draws   # the same draws are refused for every controller
    for a, p in zip(afsmc, pid):   # common random numbers
        np.testing.assert_array_equal(a.gimbal.inertia, p.gimbal.inertia)
    inertia = np.array([c.gimbal.inertia for c in afsmc])
    assert np.all(np.abs(inertia / base - 1) <= 0.2) and np.max(np.abs(inertia / base - 1)) > 0.15
    coulomb = np.array([c.gimbal.coulomb for c in afsmc])
    assert np.all((coulomb >= 0.005) & (coulomb <= 0.02))
    seeds = np.array([c.motion.boat.seed for c in afsmc])
    assert seeds.dtype.kind == "i" and seeds.min() >= 0 and seeds.max() <= 1000
    c2 = np.array([c.afsmc.c[2] for c in afsmc])
    assert abs(np.mean(c2) - 30.0) < 0.5 and 1.5 < np.std(c2) < 2.5
    assert all(np.array_equal(c.afsmc.c[:2], Config().afsmc.c[:2]) for c in afsmc)
    again = _sweep(wide)
    np.testing.assert_array_equal(run_config(again, 17).gimbal.inertia,
                                  run_config(sweep, 17).gimbal.inertia)


def test_grid_values_are_whole_values_of_their_key():
    sweep = _sweep()
    assert [run_config(sweep, r.run).afsmc.a.tolist() for r in plan(sweep)][::6] == \
        [[0.5, 0.5, 0.5], [1.0, 1.0, 1.0]]


@pytest.mark.parametrize("change,words", [
    (("[sweep.vary]", '[sweep.vary]\n"gimbal.mass" = { uniform = [0.0, 1.0] }'), "no key 'mass'"),
    (("relative_uniform = 0.02", "triangular = 0.02"), "unknown distribution"),
    (("uniform = [0.005, 0.02]", "uniform = [0.02, 0.005]"), "lo <= hi"),
    (("uniform = [0.005, 0.02]", "log_uniform = [-0.005, 0.02]"), "log_uniform needs lo > 0"),
    (("integers = [0, 1000]", "uniform = [0, 1000]"), "integer key"),
    (('"afsmc.c.2"', '"afsmc.c.5"'), "out of range"),
    (('"afsmc.a" = [[0.5, 0.5, 0.5]', '"afsmc.a" = [[0.5, 0.5]'), "not shaped like"),
    (('"afsmc.a"', '"gimbal.inertia"'), "set the same value"),
    # A whole key and one of its components, either way round, set one value twice.
    (('"afsmc.a" = [[0.5, 0.5, 0.5], [1.0, 1.0, 1.0]]', '"afsmc.c" = [[1.0, 1.0, 30.0]]'),
     "set the same value"),
    (('"afsmc.a" = [[0.5, 0.5, 0.5], [1.0, 1.0, 1.0]]', '"gimbal.coulomb.1" = [0.01]'),
     "set the same value"),
    (("runs = 3", "runs = 0"), "sweep.runs"),
    (("seed = 4", "seed = 4\nworkers = 3"), "unknown key sweep.workers"),
    (('"afsmc.a" = [[0.5, 0.5, 0.5]', '"afsmc.a" = [[-0.5, 0.5, 0.5]'), "must not be negative"),
])
def test_a_bad_sweep_file_is_refused_naming_the_key(change, words):
    with pytest.raises(UserError, match=words):
        _sweep(SWEEP.replace(*change))


# --- running --------------------------------------------------------------------------------

def _table(folder: Path) -> list[dict[str, str]]:
    with (folder / "runs.csv").open() as handle:
        return list(csv.DictReader(handle))


def test_a_sweep_writes_its_table_summary_and_figure(finished):
    _, out, outcome = finished
    assert outcome.done == outcome.total == 12 and outcome.failed == 0
    rows = _table(out)
    assert [int(r["run"]) for r in rows] == list(range(12))
    columns = list(rows[0])
    for column in ("run", "controller", "gimbal.inertia.0", "gimbal.inertia.8", "afsmc.c.2",
                   "motion.boat.seed", "afsmc.a.1", "mae_roll", "rmse_pitch", "torque_rms_yaw",
                   "pointing_mean", "status"):
        assert column in columns, column
    assert all(r["status"] == "ok" and float(r["mae_roll"]) > 0 for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    afsmc = summary["controllers"]["afsmc"]
    assert afsmc["runs"] == 6 and afsmc["ok"] == 6
    maes = sorted(float(r["mae_roll"]) for r in rows if r["controller"] == "afsmc")
    assert afsmc["metrics"]["mae_roll"]["min"] == maes[0]
    assert afsmc["metrics"]["mae_roll"]["max"] == maes[-1]
    assert len(summary["grid"]) == 2
    assert (out / "mae_distributions.png").stat().st_size > 10_000
    timing = json.loads((out / "timing.json").read_text())
    assert timing["runs"] == 12 and timing["workers"] == 2
    # Its figures hang together: runs over the flying time, and Dask's cost per run is
    # the workers' time per run beyond the run itself (the JSON's shortest repr: rounding).
    assert timing["runs_per_s"] == pytest.approx(12 / timing["flying_s"], rel=1e-12)
    assert timing["overhead_s_per_run"] == pytest.approx(
        timing["flying_s"] * 2 / 12 - timing["run_s_mean"], rel=1e-9, abs=1e-12)


def test_each_controllers_first_run_carries_its_step_convergence(finished):
    """summary.json's step_convergence: each controller's first run flown again at half
    the step, its MAE's change the one an independent pair of runs gives (the run's
    config printed by --config-of, flown at h and h/2 with the log at the same instants)."""
    from isp_codegen.loop.simulate import simulate
    from isp_codegen.motion import motion_from_spec
    from isp_codegen.results.metrics import compute_metrics
    from isp_codegen.studies.convergence import relative_change
    from isp_codegen.studies.sweep import plan, run_config

    path, out, outcome = finished
    summary = json.loads((out / "summary.json").read_text())
    sweep = load_sweep(path)
    firsts = {}
    for r in plan(sweep):
        firsts.setdefault(r.controller, r.run)
    assert set(summary["step_convergence"]) == {"afsmc", "pid"} == set(outcome.convergence)
    for controller, run in firsts.items():
        conv = summary["step_convergence"][controller]
        assert conv["run"] == run and conv["status"] == "ok"
        config = run_config(sweep, run)
        motion = motion_from_spec("boat", config)
        h, every = config.simulation.step, config.simulation.log_every
        coarse = compute_metrics(simulate(controller, motion, 0.2, config, step=h,
                                          log_every=every), skip=sweep.skip)
        fine = compute_metrics(simulate(controller, motion, 0.2, config, step=h / 2,
                                        log_every=2 * every), skip=sweep.skip)
        for joint in ("roll", "pitch", "yaw"):
            assert conv["mae"][joint] == pytest.approx(
                relative_change(fine["mae"][joint], coarse["mae"][joint]),
                rel=REPRODUCE_RTOL, abs=1e-15), (controller, joint)


def test_the_parquet_table_is_the_csv_table(finished):
    pq = pytest.importorskip("pyarrow.parquet")
    _, out, _ = finished
    table = pq.read_table(out / "runs.parquet").to_pylist()
    rows = _table(out)
    assert len(table) == len(rows)
    for a, b in zip(table, rows):
        assert a["controller"] == b["controller"] and a["mae_yaw"] == float(b["mae_yaw"])


def test_an_interrupted_sweep_resumed_gives_the_same_table(finished, client, tmp_path):
    path, complete, _ = finished
    out = tmp_path / "out"

    class Interrupt:
        def __call__(self, done, total):
            if done >= 5:
                raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(load_sweep(path), out, client=client, progress=Interrupt())
    kept = _table(out)
    assert 5 <= len(kept) < 12 and not (out / "summary.json").exists()
    # An interruption may also cut the last line short: resume drops it.
    with (out / "runs.csv").open("a") as handle:
        handle.write("99,afsmc,0,0,0.1")
    with pytest.raises(UserError, match="--resume"):
        run_sweep(load_sweep(path), out, client=client)
    outcome = run_sweep(load_sweep(path), out, client=client, resume=True)
    assert outcome.ran == 12 - len(kept)
    assert (out / "runs.csv").read_text() == (complete / "runs.csv").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads((complete / "summary.json").read_text())


def test_resume_refuses_a_folder_of_another_sweep(finished, client):
    path, complete, _ = finished
    other = load_sweep(_write(path.parent, SWEEP.replace("seed = 4", "seed = 5"), "other.toml"))
    with pytest.raises(UserError, match="another sweep"):
        run_sweep(other, complete, client=client, resume=True)


def test_a_row_reproduces_with_isp_simulate(finished, tmp_path):
    path, out, _ = finished
    row = _table(out)[7]
    sweep = load_sweep(path)
    # The row's own parameters, written into a config by hand, as a user would.
    config = Config().to_dict()
    for key, text in row.items():
        if key.split(".")[0] not in ("gimbal", "afsmc", "motion"):
            continue
        *names, last = key.split(".")
        index = None
        if last.isdigit():
            index, last = int(last), names.pop()
        node = config
        for name in names:
            node = node[name]
        value = int(text) if key == "motion.boat.seed" else float(text)
        if index is None:
            node[last] = value
        else:
            node[last][index] = value
    config_path = tmp_path / "row.toml"
    config_path.write_text(default_toml(config_from_dict(config)))
    npz = tmp_path / "row.npz"
    proc = subprocess.run([sys.executable, "-m", "isp_codegen.cli", "simulate",
                           "--controller", row["controller"], "--motion", sweep.motion,
                           "--duration", repr(sweep.duration), "--config", str(config_path),
                           "--out", str(npz)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    e = np.load(npz)["e"]
    for k, axis in enumerate(("roll", "pitch", "yaw")):
        np.testing.assert_allclose(np.mean(np.abs(e[:, k])), float(row[f"mae_{axis}"]),
                                   rtol=REPRODUCE_RTOL)


def test_config_of_prints_the_config_of_a_run(finished, capsys):
    path, _, _ = finished
    assert main(["sweep", str(path), "--config-of", "7"]) == 0
    text = capsys.readouterr().out
    assert "isp simulate --controller pid --motion boat" in text
    written = path.parent / "run7.toml"
    written.write_text(text)
    np.testing.assert_array_equal(load_config(written).gimbal.inertia,
                                  run_config(load_sweep(path), 7).gimbal.inertia)


def test_bad_input_is_one_error_line(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "missing.toml")]) == 2
    assert capsys.readouterr().err.startswith("isp: error:")
    bad = _write(tmp_path, SWEEP.replace("runs = 3", "runs = -1"))
    assert main(["sweep", str(bad)]) == 2
    assert "sweep.runs" in capsys.readouterr().err


def test_an_invalid_draw_is_a_row_not_a_crash(client, tmp_path):
    text = SWEEP.replace('"gimbal.coulomb" = { uniform = [0.005, 0.02] }',
                         '"gimbal.coulomb" = { uniform = [-0.02, 0.02] }').replace(
        "runs = 3", "runs = 2").replace("duration = 0.2", "duration = 0.05")
    outcome = run_sweep(load_sweep(_write(tmp_path, text)), tmp_path / "out", client=client)
    rows = _table(tmp_path / "out")
    assert outcome.failed == sum(r["status"] == "invalid" for r in rows) > 0
    bad = next(r for r in rows if r["status"] == "invalid")
    assert "gimbal.coulomb" in bad["message"] and bad["mae_roll"] == ""


# --- on a Dask cluster started by hand ------------------------------------------------------

def _dask(*args: str) -> list[str]:
    return [str(Path(sys.executable).with_name("dask")), *args]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("dask", path=str(Path(sys.executable).parent)) is None,
                    reason="the dask command line is not installed")
def test_a_sweep_on_a_scheduler_and_worker_started_by_hand_gives_the_same_table(finished,
                                                                                 tmp_path):
    path, complete, _ = finished
    scheduler_file = tmp_path / "scheduler.json"
    started = [subprocess.Popen(_dask("scheduler", "--host", "127.0.0.1", "--port", "0",
                                      "--no-dashboard", "--scheduler-file", str(scheduler_file)),
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        started.append(subprocess.Popen(_dask("worker", address, "--nworkers", "2",
                                              "--nthreads", "1", "--no-dashboard"),
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with distributed.Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        out = tmp_path / "out"
        proc = subprocess.run([sys.executable, "-m", "isp_codegen.cli", "sweep", str(path),
                               "--scheduler", address, "--out", str(out)],
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert (out / "runs.csv").read_text() == (complete / "runs.csv").read_text()
        assert json.loads((out / "timing.json").read_text())["workers"] == 2
    finally:
        for process in reversed(started):
            process.terminate()
        for process in reversed(started):
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()


def test_an_unreachable_scheduler_is_one_error_line(tmp_path, capsys, monkeypatch):
    import isp_codegen.studies.sweep as sweep_module

    monkeypatch.setattr(sweep_module, "SCHEDULER_TIMEOUT_S", 2.0)
    path = _write(tmp_path)
    assert main(["sweep", str(path), "--scheduler", "tcp://127.0.0.1:9",
                 "--out", str(tmp_path / "out")]) == 2
    assert "--scheduler" in capsys.readouterr().err


def test_summary_distributions_are_those_of_the_ok_rows_of_each_group():
    """summary.json's figures on hand-made rows: per controller and per grid point, n,
    mean, std (population), min, the quantiles (linear interpolation) and max of the rows
    that finished, the diverged and invalid ones counted but left out of the figures, a
    missing value skipped. Catches rows of another controller or grid point mixed in,
    failed rows averaged in, and a quantile taken at the wrong percent."""
    from isp_codegen.studies.sweep import METRIC_COLUMNS, summarize

    sweep = _sweep()
    values = {("afsmc", 0): [1.0, 2.0, 4.0], ("afsmc", 1): [8.0, 16.0, 32.0],
              ("pid", 0): [3.0, 5.0, 7.0], ("pid", 1): [10.0, 20.0, 40.0]}
    records = []
    for (controller, point), maes in values.items():
        for k, mae in enumerate(maes):
            row = {m: 100.0 + k for m in METRIC_COLUMNS}
            row.update(controller=controller, grid_point=point, status="ok", mae_roll=mae)
            if (controller, point, k) == ("pid", 1, 2):
                row["pointing_max"] = None          # a missing figure is skipped
            records.append(row)
        records.append({**{m: 1e6 for m in METRIC_COLUMNS}, "controller": controller,
                        "grid_point": point, "status": "diverged" if point else "invalid"})
    summary = summarize(sweep, records)
    assert summary["runs"] == len(records) == 16

    def expect(x):
        x = np.array(x)
        return {"n": x.size, "mean": x.mean(), "std": x.std(), "min": x.min(),
                "p05": np.interp(0.05 * (x.size - 1), range(x.size), np.sort(x)),
                "p25": np.interp(0.25 * (x.size - 1), range(x.size), np.sort(x)),
                "median": np.median(x),
                "p75": np.interp(0.75 * (x.size - 1), range(x.size), np.sort(x)),
                "p95": np.interp(0.95 * (x.size - 1), range(x.size), np.sort(x)), "max": x.max()}

    for controller in ("afsmc", "pid"):
        group = summary["controllers"][controller]
        assert (group["runs"], group["ok"], group["diverged"], group["invalid"]) == (8, 6, 1, 1)
        both = values[(controller, 0)] + values[(controller, 1)]
        assert group["metrics"]["mae_roll"] == pytest.approx(expect(both), rel=1e-12)
        for point in (0, 1):
            per_point = summary["grid"][point]["controllers"][controller]
            assert per_point["ok"] == 3 and per_point["runs"] == 4
            assert per_point["metrics"]["mae_roll"] == pytest.approx(
                expect(values[(controller, point)]), rel=1e-12)
    assert summary["controllers"]["pid"]["metrics"]["pointing_max"]["n"] == 5
    assert summary["controllers"]["afsmc"]["metrics"]["pointing_max"] == pytest.approx(
        expect([100.0, 101.0, 102.0] * 2), rel=1e-12)
    assert [g["values"] for g in summary["grid"]] == [{"afsmc.a": [0.5, 0.5, 0.5]},
                                                       {"afsmc.a": [1.0, 1.0, 1.0]}]


@pytest.mark.slow   # a local cluster takes ~5 s to start
def test_workers_sizes_the_local_cluster(tmp_path, capsys):
    """`isp sweep --workers 1` starts a local cluster of one worker process: timing.json
    says so, and the runs complete there. Catches --workers parsed but not passed to the
    cluster (which would start one a core)."""
    path = _write(tmp_path, '[sweep]\ncontrollers = ["pid"]\nmotion = "sine"\n'
                            'duration = 0.05\nruns = 2\nseed = 1\n'
                            '[sweep.vary]\n"pid.kp.0" = { uniform = [5.0, 7.0] }\n')
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--workers", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    timing = json.loads((out / "timing.json").read_text())
    assert timing["workers"] == 1 and timing["runs"] == 2


@pytest.mark.parametrize("sweep_skip, base_skip", [(0.1, None), (None, 0.15)])
def test_a_rows_skip_is_the_one_its_printed_config_measures_with(sweep_skip, base_skip,
                                                                 tmp_path, capsys):
    """A run's figures are measured with the sweep's skip, which defaults to the starting
    config's [metrics] skip; `--config-of` prints a config whose `isp simulate` gives the
    same figures, so it carries that skip. Flown here without a cluster (one task).
    Caught a bug: the sweep ignored the starting config's [metrics] skip, and the printed
    config left out the sweep's, so `isp simulate` with it measured another span than
    the row."""
    from isp_codegen.studies.sweep import fly_task, tasks

    text = '[sweep]\ncontrollers = ["pid"]\nmotion = "sine"\nduration = 0.3\nruns = 1\n'
    if sweep_skip is not None:
        text += f"skip = {sweep_skip!r}\n"
    if base_skip is not None:
        (tmp_path / "base.toml").write_text(f"[metrics]\nskip = {base_skip!r}\n")
        text += 'config = "base.toml"\n'
    text += '[sweep.vary]\n"pid.kp.0" = { uniform = [5.0, 7.0] }\n'
    path = _write(tmp_path, text)
    sweep = load_sweep(path)
    skip = sweep_skip if sweep_skip is not None else base_skip
    assert sweep.skip == skip
    row, _, _ = fly_task(tasks(sweep)[0])
    assert row["status"] == "ok"
    assert main(["sweep", str(path), "--config-of", "0"]) == 0
    printed = tmp_path / "run0.toml"
    printed.write_text(capsys.readouterr().out)
    assert load_config(printed).metrics.skip == skip
    assert main(["simulate", "--controller", "pid", "--motion", "sine", "--duration", "0.3",
                 "--config", str(printed), "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)["metrics"]
    assert figures["skip_s"] == skip
    for axis in ("roll", "pitch", "yaw"):
        assert figures["mae"][axis] == pytest.approx(row[f"mae_{axis}"], rel=REPRODUCE_RTOL)


def test_a_choice_draws_only_its_own_values():
    """choice picks among its values (here the spectrum's names), never an integer index."""
    text = SWEEP.replace('"motion.boat.seed" = { integers = [0, 1000] }',
                         '"motion.boat.spectrum" = { choice = ["jonswap", "pierson-moskowitz"] }')
    sweep = _sweep(text)
    drawn = {run_config(sweep, r.run).motion.boat.spectrum for r in plan(sweep)}
    assert drawn <= {"jonswap", "pierson-moskowitz"} and drawn
