"""The embedded controllers' C: strict compiles, no heap or CasADi, and the torques of a
recorded closed-loop run against the Python controller, in double and in float."""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from isp_codegen import embedded
from isp_codegen.cli import main
from isp_codegen.config import Config
from isp_codegen.motion import BoatMotion
from isp_codegen.params import AfsmcParams, PidGains, SmcParams
from isp_codegen.simulate import simulate

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
PRECISIONS = {"double": [], "float": ["-DISP_REAL_FLOAT"]}
REPLAY = Path(__file__).parent / "c" / "replay.c"

#: The recorded run: the paper's gains, synthetic boat motion, the controller sampled
#: at 10 kHz (the paper's gains diverge at 5 kHz) over RK4 steps of half that period,
#: so that the torque is held over two steps.
SAMPLE_TIME = 1e-4       # [s]
PLANT_STEP = 5e-5        # [s]
RECORD_DURATION = 0.2    # [s]

#: Double: the C and the CasADi twin evaluate the same expressions in different orders
#: (SymPy's cse against CasADi's graph), a few ulps of the torque; fed the same recorded
#: inputs they cannot drift apart. 1e-12 of the run's peak torque leaves 3-4 decades.
DOUBLE_TORQUE_RTOL = 1e-12
#: Float: angles near 0.1 rad carry 2^-24 relative rounding, ~1e-8 rad, in q and in the
#: reference; the sliding surface multiplies the error by c (up to 30 1/s) and the
#: steepest fuzzy slope is 15 N m s/rad (pitch: Phi 1.5 -> 3 N m over s 0.5 -> 0.6
#: rad/s), so about 30 * 1e-8 * 15 = 5e-6 N m. Twice that.
FLOAT_TORQUE_ATOL = 1e-5  # [N m]
#: The reference in float: |q_ref| < 0.2 rad to 2^-24 relative, the compensated sum
#: keeps it there over the run.
FLOAT_REFERENCE_ATOL = 1e-7  # [rad]
#: sign(s) is discontinuous at s = 0: where |s| is within the float rounding of s
#: (c |e| eps + |de| eps, ~1e-6 rad/s with margin), either sign is a correct evaluation.
FLOAT_SWITCHING_BAND = 1e-6  # [rad/s]
#: The twin against the simulator's own sampled controller, which integrates the
#: reference with RK4 at the plant step instead of Heun's rule over T_s: both are
#: accurate to O(T_s^2) |d^2 q_ref/dt^2| ~ 1e-8 rad per second of boat motion.
REFERENCE_RULE_ATOL = 1e-8  # [rad]
#: ... times the largest gain from the reference to the torque, (a + |f| Phi') c ~ 100 N m/rad.
REFERENCE_RULE_TORQUE_ATOL = 1e-6  # [N m]

#: What an object file of the controller may call: <math.h> only (sincos: gcc pairs
#: sin and cos of one angle).
ALLOWED_UNDEFINED = {f"{name}{suffix}" for name in ("sin", "cos", "tan", "sincos", "floor",
                                                    "fabs", "sqrt") for suffix in ("", "f")}


def _gcc() -> str:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not available")
    return gcc


def _params(controller: str):
    return getattr(Config(), controller)


#: A float build must not promote to double anywhere (soft-float double on a
#: single-precision FPU): gcc says so where it would.
NO_PROMOTION = {"double": [], "float": ["-Wdouble-promotion"]}
#: The Cortex-M4F build of `make embedded-arm`.
CORTEX_M4F = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-Os",
              "-DISP_REAL_FLOAT"]


@pytest.fixture(scope="module")
def objects(tmp_path_factory) -> dict[tuple[str, str], Path]:
    gcc = _gcc()
    folder = tmp_path_factory.mktemp("embedded_objects")
    out = {}
    for controller in embedded.CONTROLLERS:
        source = embedded.embedded_dir() / f"isp_{controller}.c"
        for precision, flags in PRECISIONS.items():
            obj = folder / f"isp_{controller}_{precision}.o"
            proc = subprocess.run([gcc, *STRICT, *NO_PROMOTION[precision], "-O2", *flags, "-c",
                                   str(source), "-o", str(obj)], capture_output=True, text=True)
            assert proc.returncode == 0, f"{controller} ({precision}):\n{proc.stderr}"
            assert proc.stderr == "", proc.stderr
            out[controller, precision] = obj
    return out


def test_every_controller_compiles_strictly_in_double_and_float(objects):
    assert len(objects) == 2 * len(embedded.CONTROLLERS)


def test_objects_call_only_math_h_and_hold_no_mutable_data(objects):
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("nm is not available")
    for (controller, precision), obj in objects.items():
        listing = subprocess.run([nm, str(obj)], capture_output=True, text=True,
                                 check=True).stdout
        assert not re.search(r"malloc|calloc|realloc|free|casadi", listing, re.IGNORECASE), listing
        undefined = {line.split()[-1] for line in listing.splitlines()
                     if line.split()[0] == "U"}
        assert undefined <= ALLOWED_UNDEFINED, (controller, precision, undefined)
        # Data, BSS and common symbols are writable globals; constants are "r".
        writable = [line for line in listing.splitlines()
                    if len(line.split()) == 3 and line.split()[1] in "DdBbCG"]
        assert not writable, (controller, precision, writable)
        defined = {line.split()[-1] for line in listing.splitlines()
                   if len(line.split()) == 3 and line.split()[1] == "T"}
        assert defined == {f"isp_{controller}_{name}" for name in
                           ("default_params", "init", "set_reference", "step")}


def test_the_cortex_m4f_build_does_no_double_arithmetic(tmp_path):
    """Where arm-none-eabi-gcc is installed: no soft-float double helper (__aeabi_d*) is
    called, so every operation runs on the single-precision FPU."""
    arm = shutil.which("arm-none-eabi-gcc")
    arm_nm = shutil.which("arm-none-eabi-nm")
    if arm is None or arm_nm is None:
        pytest.skip("arm-none-eabi-gcc is not installed (Debian: gcc-arm-none-eabi)")
    for controller in embedded.CONTROLLERS:
        obj = tmp_path / f"isp_{controller}.o"
        subprocess.run([arm, *STRICT, *CORTEX_M4F, "-c",
                        str(embedded.embedded_dir() / f"isp_{controller}.c"), "-o", str(obj)],
                       check=True, capture_output=True, text=True)
        undefined = subprocess.run([arm_nm, "-u", str(obj)], check=True, capture_output=True,
                                   text=True).stdout.split()
        symbols = {name for name in undefined if name != "U"}
        assert not any(name.startswith("__aeabi_d") for name in symbols), symbols
        assert symbols <= {f"{name}f" for name in ("sin", "cos", "tan", "sincos", "floor",
                                                   "fabs", "sqrt")}, symbols


def test_sources_include_only_math_h():
    for controller in embedded.CONTROLLERS:
        for path in embedded.source_files(controller):
            includes = re.findall(r"^\s*#\s*include\s+(\S+)", path.read_text(), re.MULTILINE)
            assert set(includes) <= {"<math.h>", f'"isp_{controller}.h"'}, (path.name, includes)


def test_manifest_defaults_are_the_projects_parameters():
    """The C's defaults repeat the paper's Table 3 of isp_codegen.params."""
    sources = {"afsmc": AfsmcParams(), "smc": SmcParams(), "pid": PidGains()}
    for controller, law_params in sources.items():
        expected = embedded.parameter_values(controller, law_params, 1e-4)
        for field in embedded.manifest(controller)["params"]:
            np.testing.assert_array_equal(np.asarray(field["default"], dtype=float),
                                          expected[field["name"]], err_msg=field["name"])


# --- The recorded run ---------------------------------------------------------------

@pytest.fixture(scope="module")
def recordings() -> dict[str, dict]:
    """For each controller: the measurements at each sample of a Python closed-loop run,
    the loop's own torques and reference, and the Python twin's torques on them."""
    out = {}
    every = int(round(SAMPLE_TIME / PLANT_STEP))
    for controller in embedded.CONTROLLERS:
        run = simulate(controller, BoatMotion(), RECORD_DURATION, Config(), step=PLANT_STEP,
                       controller_rate=1.0 / SAMPLE_TIME, log_every=every)
        twin = embedded.DiscreteController(controller, _params(controller), SAMPLE_TIME)
        tau, q_ref, s = [], [], []
        for k in range(len(run.t)):
            tau.append(twin.step(run.q[k], run.dq[k], run.w[k]))
            q_ref.append(twin.q_ref.copy())
            s.append(twin.s.copy())
        out[controller] = {"inputs": np.hstack([run.q, run.dq, run.w]), "loop_tau": run.tau,
                           "loop_q_ref": run.q_ref, "tau": np.array(tau),
                           "q_ref": np.array(q_ref), "s": np.array(s)}
    return out


def _replay(controller: str, precision: str, inputs: np.ndarray, folder: Path,
            sample_time: float = SAMPLE_TIME) -> np.ndarray:
    """Torques (n, 3) [N m] and references (n, 3) [rad] of tests/c/replay.c on ``inputs``,
    rows [q, dq, w] (n, 9), with the controller's default parameters."""
    gcc = _gcc()
    exe = folder / f"replay_{controller}_{precision}"
    include = embedded.embedded_dir()
    proc = subprocess.run(
        [gcc, *STRICT, "-O2", *PRECISIONS[precision], f"-DISP_CTRL={controller}",
         f'-DISP_HEADER="isp_{controller}.h"', "-I", str(include), str(REPLAY),
         str(include / f"isp_{controller}.c"), "-o", str(exe), "-lm"],
        capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    text = f"{sample_time!r} {len(inputs)}\n" + "\n".join(
        " ".join(repr(float(v)) for v in row) for row in inputs) + "\n"
    run = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    return np.loadtxt(run.stdout.splitlines(), ndmin=2)


@pytest.mark.parametrize("controller", embedded.CONTROLLERS)
def test_c_matches_the_python_controller_in_double(controller, recordings, tmp_path):
    rec = recordings[controller]
    out = _replay(controller, "double", rec["inputs"], tmp_path)
    scale = np.max(np.abs(rec["tau"]))
    assert scale > 0.01  # the run exercises the controller
    np.testing.assert_allclose(out[:, :3], rec["tau"], rtol=0, atol=DOUBLE_TORQUE_RTOL * scale)
    np.testing.assert_allclose(out[:, 3:], rec["q_ref"], rtol=0, atol=1e-15)


@pytest.mark.parametrize("controller", embedded.CONTROLLERS)
def test_c_matches_the_python_controller_in_float(controller, recordings, tmp_path):
    rec = recordings[controller]
    out = _replay(controller, "float", rec["inputs"], tmp_path)
    keep = np.ones(len(out), dtype=bool)
    if controller == "smc":
        keep = np.all(np.abs(rec["s"]) > FLOAT_SWITCHING_BAND, axis=1)
        assert np.count_nonzero(~keep) <= 0.01 * len(keep)
    np.testing.assert_allclose(out[keep, :3], rec["tau"][keep], rtol=0, atol=FLOAT_TORQUE_ATOL)
    np.testing.assert_allclose(out[:, 3:], rec["q_ref"], rtol=0, atol=FLOAT_REFERENCE_ATOL)
    # ... and float is not double in disguise: the difference is there, and larger.
    assert np.max(np.abs(out[:, :3] - rec["tau"])) > DOUBLE_TORQUE_RTOL * np.max(np.abs(rec["tau"]))


@pytest.mark.parametrize("controller", embedded.CONTROLLERS)
def test_python_controller_is_the_simulators_sampled_controller(controller, recordings):
    """Same law and adaptation as closed_loop's sampled controller; only the reference
    rule differs (Heun over T_s here, RK4 over the plant steps there)."""
    rec = recordings[controller]
    np.testing.assert_allclose(rec["q_ref"], rec["loop_q_ref"], rtol=0, atol=REFERENCE_RULE_ATOL)
    np.testing.assert_allclose(rec["tau"], rec["loop_tau"], rtol=0,
                               atol=REFERENCE_RULE_TORQUE_ATOL)
    # The first sample holds the measured angles: the loop starts on its reference.
    np.testing.assert_array_equal(rec["q_ref"][0], rec["inputs"][0, :3])


def test_reference_wraps_and_errors_stay_small_across_pi(tmp_path):
    """A base yawing through 180 degrees: the reference wraps to [-pi, pi] and the error
    of an encoder that wraps too stays small (no 2 pi jump in the torque), in the twin
    and in the C alike."""
    sample_time, r = 1e-3, 2.0  # [s], base yaw rate [rad/s]; the yaw joint turns at -r
    start = -np.pi + 0.01
    rows = []
    for k in range(40):
        q = np.array([0.0, 0.0, float(embedded.wrap_angle(start - r * sample_time * k))])
        rows.append(np.concatenate([q, [0.0, 0.0, -r], [0.0, 0.0, r]]))
    inputs = np.array(rows)
    assert inputs[-1, 2] > 0 > inputs[0, 2]  # the encoder wrapped
    twin = embedded.DiscreteController("pid", PidGains(), sample_time)
    tau = np.array([twin.step(row[:3], row[3:6], row[6:]) for row in inputs])
    assert np.all(np.abs(twin.q_ref) <= np.pi) and twin.q_ref[2] > 0
    assert np.max(np.abs(tau)) < 1e-6
    out = _replay("pid", "double", inputs, tmp_path, sample_time)
    np.testing.assert_allclose(out[:, :3], tau, rtol=0, atol=1e-12)
    assert np.max(np.abs(out[:, 3:])) <= np.pi


def test_embed_writes_the_files_and_rejects_bad_output(tmp_path, capsys):
    out = tmp_path / "board"
    assert main(["embed", "--controller", "pid", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["isp_pid.c", "isp_pid.h"]
    assert (out / "isp_pid.c").read_bytes() == (embedded.embedded_dir() / "isp_pid.c").read_bytes()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["embed", "--controller", "afsmc", "--out", str(blocker)]) == 2
    assert main(["embed", "--controller", "afsmc", "--out", str(tmp_path / "no" / "dir")]) == 2
    err = capsys.readouterr().err
    assert err.count("isp: error:") == 2 and "Traceback" not in err
    assert not (tmp_path / "no").exists()
