"""Laws written in Python (``isp_codegen.law``): flown compiled, analyzed, tuned, embedded.

The laws here are written from the contract's "Your own controller" alone. The
figures they are held to are independent of the tool's own code:

- computed torque on the exact model makes each joint's error obey
  e'' + kd e' + kp e = 0, whose roots for kp = 300, kd = 40 are -10 and -30 rad/s;
  started on the reference the error stays at rounding;
- a PID written as a law with an integral state is the built-in PID, run for run;
- the embedded C of a law, replayed on recorded inputs, gives its Python twin's torques.
"""
from __future__ import annotations

import json
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest

from isp_codegen.cli import main
from isp_codegen.config import default_config, load_config
from isp_codegen.gimbal.gimbal_model import gimbal_model
from isp_codegen.laws import LawError, load_law
from isp_codegen.loop.simulate import simulate
from isp_codegen.motion import motion_from_spec
from isp_codegen.results.metrics import compute_metrics

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "laws"
REPLAY_LAW = Path(__file__).parent / "c" / "replay_law.c"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]

#: A three-joint gimbal no preset and no other test has: pitch(y) next to the base,
#: then roll(x), then yaw(z) carrying the camera; products of inertia and imbalance.
PITCH_ROLL_YAW = """
name = "pitch-roll-yaw"
stabilize = "attitude"
los_axis = "x"
gravity = 9.81

[[joint]]
name = "pitch"
axis = "y"
inertia = [5.1e-3, 2.2e-3, 3.9e-3, 1e-5, 0.0, -2e-5]
mass = 0.9
com = [1e-3, -5e-4, 2e-3]
viscous = 0.02
coulomb = 0.005

[[joint]]
name = "roll"
axis = "x"
inertia = [1.2e-3, 2.6e-3, 2.1e-3, 0.0, 3e-6, 0.0]
mass = 0.5
com = [0.0, 1e-3, 1e-3]
viscous = 0.01
coulomb = 0.005

[[joint]]
name = "yaw"
axis = "z"
inertia = [4e-4, 3e-4, 5e-4, 0.0, 0.0, 1e-6]
mass = 0.2
com = [2e-3, 0.0, -1e-3]
viscous = 0.005
coulomb = 0.002
"""

#: Laws written as a user of the contract would: computed torque, a PID with an
#: integral state (the built-in's law), one reading the time, and three impure ones.
LAWS = '''
import math

import casadi as ca
import numpy as np

from isp_codegen import law


@law(params={"kp": 300.0, "kd": 40.0})
def exact_model(x):
    M = x.gimbal.mass_matrix(q=x.q)["M"]
    h0 = x.gimbal.generalized_forces(q=x.q, dq=x.dq, w=x.w, dw=x.dw,
                                     specific_force=x.specific_force, tau=0 * x.q)["h"]
    return M @ (x.ddq_ref + x.p.kd * (x.dq_ref - x.dq) + x.p.kp * (x.q_ref - x.q)) - h0


@law(params={"kp": [6.0, 6.0, 8.0], "ki": [20.0, 6.0, 20.0], "kd": 2.0},
     states={"integral": 0.0})
def written_pid(x):
    tau = -(x.p.kp * x.e + x.p.ki * x.states.integral + x.p.kd * x.de)
    return tau, {"integral": x.e}


@law(params={"amplitude": 1e-3})
def clock(x):
    return x.p.amplitude * ca.sin(2 * ca.pi * x.t) + 0 * x.q


@law()
def branches(x):
    if x.q[0] > 0:
        return x.q
    return -x.q


@law()
def calls_numpy(x):
    return np.tanh(x.dq)


@law()
def calls_math(x):
    return math.cos(x.q[0]) * x.q
'''
#: Each impure law's offending statement in LAWS, and its line in the file written from it.
IMPURE = {"branches": "    if x.q[0] > 0:", "calls_numpy": "    return np.tanh(x.dq)",
          "calls_math": "    return math.cos(x.q[0]) * x.q"}
IMPURE_LINES = {name: LAWS.splitlines().index(line) + 1 for name, line in IMPURE.items()}

#: Rounding bound on the tracking error of exact computed torque [rad]: the error starts
#: at 0 and each step adds rounding of terms of order 1 (angles, rates).
EXACT_TRACKING_RAD = 1e-12
#: The roots of s^2 + 40 s + 300 are -10 and -30 exactly; the linearization of the loop
#: is exact to rounding of the model (a relative 1e-6 leaves room for eig's conditioning).
POLE_RTOL = 1e-6


@pytest.fixture(scope="module")
def law_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("laws") / "my_laws.py"
    path.write_text(LAWS)
    return path


@pytest.fixture(scope="module")
def unseen_gimbal(tmp_path_factory):
    path = tmp_path_factory.mktemp("gimbal") / "pitch_roll_yaw.toml"
    path.write_text(PITCH_ROLL_YAW)
    return path


def _status(argv: list[str]) -> int:
    """The exit status of ``isp ARGV`` (argparse's errors exit by SystemExit)."""
    try:
        return main(argv)
    except SystemExit as stop:
        return int(stop.code)


def _load(law_file: Path, name: str) -> str:
    return load_law(f"{law_file}:{name}").name


def test_computed_torque_tracks_more_than_100_times_better_than_pid(law_file, unseen_gimbal,
                                                                    capsys):
    law = f"{law_file}:exact_model"
    status = main(["compare", "--motion", "boat", "--duration", "4", "--gimbal",
                   str(unseen_gimbal), "--controllers", f"pid,{law}", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert status == 0
    rows = out["controllers"]
    assert set(rows) == {"pid", "exact_model"}
    for joint in ("pitch", "roll", "yaw"):
        assert rows["exact_model"]["mae"][joint] < rows["pid"]["mae"][joint] / 100
        assert rows["exact_model"]["max_abs"][joint] < EXACT_TRACKING_RAD


def test_analyze_gives_the_closed_form_poles_on_every_joint(law_file, unseen_gimbal, capsys):
    status = main(["analyze", "--controller", f"{law_file}:exact_model", "--gimbal",
                   str(unseen_gimbal), "--json"])
    out = json.loads(capsys.readouterr().out)["controllers"]["exact_model"]
    assert status == 0
    poles = np.array([complex(re, im) for re, im in out["poles"]])
    moving = np.sort(poles[np.abs(poles) > 1e-6].real)
    np.testing.assert_allclose(moving, [-30.0] * 3 + [-10.0] * 3, rtol=POLE_RTOL)
    assert np.all(np.abs(poles[np.abs(poles) > 1e-6].imag) < 1e-6)
    assert set(out["margins"]) == {"pitch", "roll", "yaw"}


def test_a_written_pid_is_the_built_in_pid(law_file):
    """Same gains, same motion: the law's integral state, integrated by the loop's RK4,
    gives the built-in's run to rounding, continuous and sampled."""
    name = _load(law_file, "written_pid")
    motion = motion_from_spec("sine", default_config())
    for rate in (None, 5000.0):   # sampled within pid's stable period (isp analyze: 4e-4 s)
        built_in = simulate("pid", motion, 1.0, controller_rate=rate)
        written = simulate(name, motion, 1.0, controller_rate=rate)
        np.testing.assert_allclose(written.q, built_in.q, rtol=0, atol=1e-13)
        np.testing.assert_allclose(written.tau, built_in.tau, rtol=0, atol=1e-11)
        np.testing.assert_allclose(written.states["integral"], built_in.states["integral"],
                                   rtol=0, atol=1e-14)


def test_a_law_that_reads_time_sees_the_runs_time(law_file):
    name = _load(law_file, "clock")
    result = simulate(name, motion_from_spec("sine", default_config()), 0.5)
    np.testing.assert_allclose(result.states["t"][:, 0], result.t, rtol=0, atol=1e-12)
    expected = 1e-3 * np.sin(2 * np.pi * result.t)
    np.testing.assert_allclose(result.tau[:, 0], expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", sorted(IMPURE_LINES))
def test_an_impure_law_is_refused_with_its_line(law_file, name, capsys):
    status = _status(["simulate", "--controller", f"{law_file}:{name}", "--motion", "sine",
                      "--duration", "0.1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1
    assert err[0].startswith(f"isp: error: {law_file}:{IMPURE_LINES[name]}: the law {name}")


def test_the_parameters_are_config_keys_and_a_records_law_must_not_change(law_file, tmp_path,
                                                                          capsys):
    copy = tmp_path / "copy_of_laws.py"
    copy.write_text(LAWS)
    config = tmp_path / "ct.toml"
    config.write_text("[exact_model]\nkp = 100.0\nkd = [20.0, 20.0, 20.0]\n")
    law = f"{copy}:exact_model"
    out = tmp_path / "run.csv"
    assert main(["simulate", "--controller", law, "--motion", "sine", "--duration", "0.2",
                 "--config", str(config), "--out", str(out)]) == 0
    record = json.loads(Path(f"{out}.json").read_text())["metadata"]["record"]
    assert record["laws"]["exact_model"]["sha256"] == __import__("hashlib").sha256(
        copy.read_bytes()).hexdigest()
    assert record["config"]["exact_model"] == {"kp": [100.0] * 3, "kd": [20.0] * 3}
    capsys.readouterr()
    assert main(["simulate", "--from-record", f"{out}.json"]) == 0
    copy.write_text(LAWS + "\n# edited\n")
    capsys.readouterr()
    assert main(["simulate", "--from-record", f"{out}.json"]) == 2
    assert "has changed since the record" in capsys.readouterr().err
    config.write_text("[exact_model]\nki = 1.0\n")
    assert main(["simulate", "--controller", f"{law_file}:exact_model", "--motion", "sine",
                 "--duration", "0.2", "--config", str(config)]) == 2
    assert "unknown key exact_model.ki" in capsys.readouterr().err


def test_tune_tunes_the_declared_parameters(law_file, tmp_path, capsys):
    out = tmp_path / "tuned.toml"
    status = main(["tune", "--controller", f"{law_file}:written_pid", "--motion", "sine",
                   "--duration", "1", "--budget", "8", "--out", str(out)])
    assert status == 0
    capsys.readouterr()
    _load(law_file, "written_pid")
    tuned = load_config(out).params_of("written_pid")
    assert set(vars(tuned)) == {"kp", "ki", "kd"}
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["best"]["score"] <= summary["start"]["score"]
    assert set(summary["best"]["gains"]) == {"kp", "ki", "kd"}


def test_none_flies_the_passive_gimbal():
    """No torque: an imbalanced gimbal's joints swing under gravity alone."""
    model = gimbal_model("paper-imbalanced")
    result = simulate("none", motion_from_spec("sine", default_config(model)), 0.5,
                      default_config(model), gimbal=model)
    assert np.all(result.tau == 0.0)
    assert np.max(np.abs(result.e)) > 1e-3


def test_a_law_may_not_take_a_built_in_name(tmp_path, capsys):
    path = tmp_path / "clash.py"
    path.write_text("from isp_codegen import law\n\n@law()\ndef pid(x):\n    return 0 * x.q\n")
    with pytest.raises(LawError, match="built-in"):
        load_law(f"{path}:pid")
    with pytest.raises(SystemExit) as stop:
        main(["simulate", "--controller", f"{path}:nothing", "--motion", "sine"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no 'nothing' in it" in err[0]


def test_the_examples_fly():
    for name in ("computed_torque", "disturbance_observer"):
        law = load_law(f"{EXAMPLES / name}.py:{name}").name
        figures = compute_metrics(simulate(law, motion_from_spec("boat", default_config()), 2.0))
        assert all(v < 2e-3 for v in figures["mae"].values())


# --- The board ---------------------------------------------------------------------------

def _built(folder: Path, law: str, n: int, precision: str) -> Path:
    exe = folder / f"replay_{law}_{precision}"
    flags = ["-DISP_REAL_FLOAT"] if precision == "float" else []
    subprocess.run(["gcc", *STRICT, "-O2", *flags, f"-I{folder}",
                    f'-DLAW_HEADER="isp_{law}.h"', f"-DLAW=isp_{law}", f"-DN={n}",
                    str(REPLAY_LAW), str(folder / f"isp_{law}.c"), "-lm", "-o", str(exe)],
                   check=True, capture_output=True)
    return exe


#: The float build against the double twin: float's 6e-8 relative rounding, grown by
#: the gains (kp e with e a rounding of angles of 0.1 rad) to a few 1e-6 of the torques.
FLOAT_RTOL = 1e-4


@pytest.mark.parametrize("law", ["exact_model", "written_pid"])
def test_embed_writes_strict_heap_free_c_that_replays_the_twin(law, law_file, unseen_gimbal,
                                                               tmp_path, capsys):
    from isp_codegen.board.law_c import LawTwin

    name = _load(law_file, law)
    out = tmp_path / "c"
    assert main(["embed", "--controller", f"{law_file}:{law}", "--gimbal", str(unseen_gimbal),
                 "--out", str(out)]) == 0
    capsys.readouterr()
    model = gimbal_model(unseen_gimbal)
    config = default_config(model)
    for precision in ("double", "float"):
        flags = ["-DISP_REAL_FLOAT"] if precision == "float" else []
        obj = tmp_path / f"{law}_{precision}.o"
        subprocess.run(["gcc", *STRICT, *flags, "-O2", "-c", str(out / f"isp_{name}.c"),
                        "-o", str(obj)], check=True, capture_output=True)
        symbols = subprocess.run(["nm", str(obj)], capture_output=True, text=True).stdout
        kinds = {line.split()[-2] for line in symbols.splitlines() if len(line.split()) >= 2}
        assert not kinds & set("BbDdCG"), symbols      # no mutable data, no heap
        undefined = {line.split()[-1] for line in symbols.splitlines() if " U " in line}
        assert not undefined - {"sin", "cos", "sincos", "sinf", "cosf", "sincosf", "floor",
                                "floorf", "fmin", "fmax", "fminf", "fmaxf",
                                "tan", "tanf"}, undefined   # tan: the notch's init()
    # Recorded inputs: a sampled run of the law on the boat, at the C's default T_s.
    sample = config.simulation.step
    run = simulate(name, motion_from_spec("boat", config), 0.3, config, gimbal=model,
                   controller_rate=1 / sample, log_every=1)
    force = run.specific_force
    inputs = np.hstack([run.q, run.dq, run.w, run.dw, force])
    twin = LawTwin(name, model, config.params_of(name), sample)
    n = model.n
    expected = np.array([twin.step(*np.split(row, [n, 2 * n, 2 * n + 3, 2 * n + 6]))
                         for row in inputs])
    text = "\n".join(" ".join(repr(float(v)) for v in row) for row in inputs)
    scale = np.max(np.abs(expected))
    for precision, rtol in (("double", 1e-12), ("float", FLOAT_RTOL)):
        exe = _built(out, name, n, precision)
        lines = subprocess.run([str(exe)], input=text, capture_output=True, text=True,
                               check=True).stdout.splitlines()
        replayed = np.array([[float(v) for v in line.split()] for line in lines])[:, :n]
        np.testing.assert_allclose(replayed, expected, rtol=0, atol=rtol * scale)
    # The twin is the simulator's sampled controller, up to the reference's integration
    # (Heun over T_s on the board, RK4 in the loop: O(T_s^3) per sample).
    np.testing.assert_allclose(expected, run.tau, rtol=0, atol=1e-6 * scale)


def test_law_c_escapes_what_reaches_a_comment(tmp_path):
    from isp_codegen.board.law_c import _comment

    assert "*/" not in _comment("cam */ oops /* x")
    assert textwrap.dedent(_comment("a")) == "a"


def test_the_hardware_loop_flies_a_laws_embedded_c_as_the_simulator_samples_it(law_file):
    """With ideal sensors, the hardware loop (the law's C, sampled every step, fed the true
    dw and specific force) is the simulated loop sampled at 1/step, to the C's rounding."""
    from isp_codegen.board.hardware import simulate_hardware

    name = _load(law_file, "exact_model")
    model = gimbal_model("paper-imbalanced")
    config = default_config(model)
    motion = motion_from_spec("boat", config)
    board = simulate_hardware(name, motion, 0.05, config, log_every=1, gimbal=model)
    flown = simulate(name, motion, 0.05, config, controller_rate=1 / config.simulation.step,
                     log_every=1, gimbal=model)
    scale = np.max(np.abs(flown.tau))
    np.testing.assert_allclose(board.tau, flown.tau[:len(board.tau)], rtol=0, atol=1e-8 * scale)
