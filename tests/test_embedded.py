"""The embedded controllers' C for every gimbal: strict compiles, no heap or CasADi, the joints
named, and the torques of a recorded closed-loop run against the Python controller (the
closed loop's CasADi law and the gimbal's los_rates), in double and in float.

Every test runs on each preset and on two unseen gimbal files, derived on first use into
the cache: two joints (tilt about -y of the base, then pan about z of the tilt body) and
three in roll -> pitch -> yaw order (products of inertia, imbalance).
"""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from isp_codegen.board import embedded
from isp_codegen.config import default_config
from isp_codegen.gimbal.gimbal_file import preset_names
from isp_codegen.gimbal.gimbal_model import GimbalModel, gimbal_model
from isp_codegen.loop.simulate import simulate
from isp_codegen.motion import BoatMotion
from isp_codegen.params import PidGains

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
PRECISIONS = {"double": [], "float": ["-DISP_REAL_FLOAT"]}
REPLAY = Path(__file__).parent / "c" / "replay.c"

#: A two-joint gimbal no preset resembles: the tilt joint (about -y, so a positive tilt
#: raises the line of sight) next to the base, the pan joint outside it, a product of
#: inertia and imbalance; the camera looks along x of the pan body.
UNSEEN_GIMBAL = """\
name = "tilt-pan"
stabilize = "direction"
los_axis = "x"

[[joint]]
name = "tilt"
axis = "-y"
inertia = [3e-4, 4e-4, 3.5e-4, 0.0, 0.0, 0.0]
mass = 0.2
com = [0.0, 0.0, -0.01]
viscous = 1e-3
coulomb = 2e-3

[[joint]]
name = "pan"
axis = "z"
inertia = [2e-4, 3e-4, 3e-4, 1e-5, 0.0, 0.0]
mass = 0.3
com = [1e-3, 0.0, 0.0]
viscous = 1e-3
coulomb = 2e-3
"""
#: A three-joint gimbal in the order no preset has, roll -> pitch (about -y) -> yaw from
#: the base outward, every body with products of inertia and off its centre of mass.
UNSEEN_THREE = """\
name = "roll-pitch-yaw"
stabilize = "attitude"
los_axis = "x"

[[joint]]
name = "outer_roll"
axis = "x"
inertia = [9e-4, 8e-4, 7e-4, 2e-5, 0.0, 1e-5]
mass = 0.4
com = [0.0, 0.01, 0.0]
viscous = 1e-3
coulomb = 2e-3

[[joint]]
name = "mid_pitch"
axis = "-y"
inertia = [5e-4, 6e-4, 4e-4, 0.0, 3e-5, 0.0]
mass = 0.3
com = [0.002, 0.0, -0.003]
viscous = 1e-3
coulomb = 2e-3

[[joint]]
name = "cam_yaw"
axis = "z"
inertia = [3e-4, 4e-4, 3.5e-4, 1e-5, 0.0, -2e-5]
mass = 0.5
com = [0.001, 0.0, 0.0005]
viscous = 1e-3
coulomb = 2e-3
"""
UNSEEN = "unseen tilt-pan file"
UNSEEN_3 = "unseen roll-pitch-yaw file"
GIMBALS = (*preset_names(), UNSEEN, UNSEEN_3)

#: The recorded run: each gimbal's default gains, synthetic boat motion, the controller
#: sampled at 10 kHz (the paper's gains diverge at 5 kHz) over RK4 steps of half that
#: period, so that the torque is held over two steps.
SAMPLE_TIME = 1e-4       # [s]
PLANT_STEP = 5e-5        # [s]
RECORD_DURATION = 0.2    # [s]

#: Double: the C and the CasADi twin evaluate the same expressions in different orders
#: (SymPy's cse against CasADi's graph), a few ulps of the torque; fed the same recorded
#: inputs they cannot drift apart. 1e-12 of the run's peak torque leaves 3-4 decades.
DOUBLE_TORQUE_RTOL = 1e-12
#: sign(s) is discontinuous at s = 0: where |s| is within the double rounding of s (the
#: C's line-of-sight rates and the twin's CasADi ones round differently; c |e| eps +
#: |de| eps ~ 1e-15 rad/s), either sign is a correct evaluation. The run starts there:
#: on the reference, s = 0 up to rounding.
DOUBLE_SWITCHING_BAND = 1e-12  # [rad/s]
#: The reference in double: the same Heun and Kahan steps on line-of-sight rates that
#: differ by rounding (SymPy's cancelled Cramer quotients against CasADi's), each
#: increment T_s dq_ref ~ 1e-5 rad wrong by ~1e-16 of itself: far below one ulp of q_ref
#: (~3e-17 rad at 0.2 rad) per sample, so a few ulps over the run.
DOUBLE_REFERENCE_ATOL = 1e-15  # [rad]
#: Float, on the paper's gains: angles near 0.1 rad carry 2^-24 relative rounding, ~1e-8
#: rad, in q and in the reference; the sliding surface multiplies the error by c (up to
#: 30 1/s) and the steepest fuzzy slope is 15 N m s/rad (pitch: Phi 1.5 -> 3 N m over s
#: 0.5 -> 0.6 rad/s), so about 30 * 1e-8 * 15 = 5e-6 N m. Twice that. A gimbal's default
#: gains are the paper's times each joint's inertia ratio r_k (gimbal_model), and so is
#: this bound: it is scaled by max(1, max r_k).
FLOAT_TORQUE_ATOL = 1e-5  # [N m], at r = 1
#: The reference in float: |q_ref| < 0.5 rad to 2^-24 relative (3e-8 rad), the
#: compensated sum keeps it there over the run.
FLOAT_REFERENCE_ATOL = 1e-7  # [rad]
#: sign(s) is discontinuous at s = 0: where |s| is within the float rounding of s
#: (c |e| eps + |de| eps, ~1e-6 rad/s with margin), either sign is a correct evaluation.
FLOAT_SWITCHING_BAND = 1e-6  # [rad/s]
#: The twin against the simulator's own sampled controller, which integrates the
#: reference with RK4 at the plant step instead of Heun's rule over T_s: both are
#: accurate to O(T_s^2) |d^2 q_ref/dt^2| ~ 1e-8 rad per second of boat motion.
REFERENCE_RULE_ATOL = 1e-8  # [rad]
#: ... times the largest gain from the reference to the torque, (a + |f| Phi') c ~ 100
#: N m/rad on the paper's gains (scaled by max(1, max r_k) as above).
REFERENCE_RULE_TORQUE_ATOL = 1e-6  # [N m], at r = 1

#: What an object file of the controller may call: <math.h> only (sincos: gcc pairs
#: sin and cos of one angle).
ALLOWED_UNDEFINED = {f"{name}{suffix}" for name in ("sin", "cos", "tan", "sincos", "floor",
                                                    "fabs", "sqrt") for suffix in ("", "f")}
#: A float build must not promote to double anywhere (soft-float double on a
#: single-precision FPU): gcc says so where it would. Neither build converts implicitly
#: where a value could change (-Wconversion: the notch's coefficients, the casts).
NO_PROMOTION = {"double": ["-Wconversion"], "float": ["-Wdouble-promotion", "-Wconversion"]}
#: The Cortex-M4F build of `make embedded-arm`.
CORTEX_M4F = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-Os",
              "-DISP_REAL_FLOAT"]


def _gcc() -> str:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not available")
    return gcc


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> dict[str, GimbalModel]:
    """Every preset's model and the unseen files' (their functions and C derived on first use)."""
    folder = tmp_path_factory.mktemp("gimbal")
    out = {name: gimbal_model(name) for name in preset_names()}
    for name, text, file in ((UNSEEN, UNSEEN_GIMBAL, "tilt-pan.toml"),
                             (UNSEEN_3, UNSEEN_THREE, "roll-pitch-yaw.toml")):
        (folder / file).write_text(text)
        out[name] = gimbal_model(folder / file)
    return out


def _folder(model: GimbalModel) -> Path:
    return embedded.source_files("pid", model)[0].parent


@pytest.fixture(scope="module")
def objects(models, tmp_path_factory) -> dict[tuple[str, str, str], Path]:
    gcc = _gcc()
    folder = tmp_path_factory.mktemp("embedded_objects")
    out = {}
    for name, model in models.items():
        for controller in embedded.CONTROLLERS:
            source = embedded.source_files(controller, model)[1]
            for precision, flags in PRECISIONS.items():
                obj = folder / f"{model.name}_{controller}_{precision}.o"
                proc = subprocess.run([gcc, *STRICT, *NO_PROMOTION[precision], "-O2", *flags,
                                       "-c", str(source), "-o", str(obj)],
                                      capture_output=True, text=True)
                assert proc.returncode == 0, f"{name} {controller} ({precision}):\n{proc.stderr}"
                assert proc.stderr == "", proc.stderr
                out[name, controller, precision] = obj
    return out


def test_every_controller_compiles_strictly_for_every_gimbal_in_double_and_float(objects):
    assert len(objects) == len(GIMBALS) * 2 * len(embedded.CONTROLLERS)


def test_objects_call_only_math_h_and_hold_no_mutable_data(objects):
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("nm is not available")
    for (gimbal, controller, precision), obj in objects.items():
        listing = subprocess.run([nm, str(obj)], capture_output=True, text=True,
                                 check=True).stdout
        assert not re.search(r"malloc|calloc|realloc|free|casadi", listing, re.IGNORECASE), listing
        undefined = {line.split()[-1] for line in listing.splitlines()
                     if line.split()[0] == "U"}
        assert undefined <= ALLOWED_UNDEFINED, (gimbal, controller, precision, undefined)
        # Data, BSS and common symbols are writable globals; constants are "r".
        writable = [line for line in listing.splitlines()
                    if len(line.split()) == 3 and line.split()[1] in "DdBbCG"]
        assert not writable, (gimbal, controller, precision, writable)
        defined = {line.split()[-1] for line in listing.splitlines()
                   if len(line.split()) == 3 and line.split()[1] == "T"}
        assert defined == {f"isp_{controller}_{name}" for name in
                           ("default_params", "init", "set_reference", "step")}


def test_the_cortex_m4f_build_does_no_double_arithmetic(models, tmp_path):
    """Where arm-none-eabi-gcc is installed: no soft-float double helper (__aeabi_d*) is
    called, so every operation runs on the single-precision FPU."""
    arm = shutil.which("arm-none-eabi-gcc")
    arm_nm = shutil.which("arm-none-eabi-nm")
    if arm is None or arm_nm is None:
        pytest.skip("arm-none-eabi-gcc is not installed (Debian: gcc-arm-none-eabi)")
    for model in models.values():
        for controller in embedded.CONTROLLERS:
            obj = tmp_path / f"{model.name}_{controller}.o"
            subprocess.run([arm, *STRICT, *CORTEX_M4F, "-c",
                            str(embedded.source_files(controller, model)[1]), "-o", str(obj)],
                           check=True, capture_output=True, text=True)
            undefined = subprocess.run([arm_nm, "-u", str(obj)], check=True,
                                       capture_output=True, text=True).stdout.split()
            symbols = {name for name in undefined if name != "U"}
            assert not any(name.startswith("__aeabi_d") for name in symbols), symbols
            assert symbols <= {f"{name}f" for name in ("sin", "cos", "tan", "sincos", "floor",
                                                       "fabs", "sqrt")}, symbols


def test_sources_include_only_math_h(models):
    for model in models.values():
        for controller in embedded.CONTROLLERS:
            for path in embedded.source_files(controller, model):
                includes = re.findall(r"^\s*#\s*include\s+(\S+)", path.read_text(), re.MULTILINE)
                assert set(includes) <= {"<math.h>", f'"isp_{controller}.h"'}, (path, includes)


@pytest.mark.parametrize("gimbal", GIMBALS)
def test_header_names_the_joints_and_sizes_every_array_by_them(gimbal, models):
    """ISP_<CTRL>_N_JOINTS, ISP_<CTRL>_JOINT_<NAME> = its index in state order, each
    joint documented with its axis, and every per-joint array of n entries."""
    model = models[gimbal]
    n = model.n
    for controller in embedded.CONTROLLERS:
        header, source = (p.read_text() for p in embedded.source_files(controller, model))
        prefix = f"ISP_{controller.upper()}"
        assert re.search(rf"^#define {prefix}_N_JOINTS {n}$", header, re.MULTILINE)
        macros = dict(re.findall(rf"^#define {prefix}_JOINT_(\w+)\s+(\d+)", header, re.MULTILINE))
        assert macros == {name.upper(): str(k) for k, name in enumerate(model.joints)}
        for k, joint in enumerate(model.description.state_joints):
            assert re.search(rf"q\[{k}\] {joint.name}\s+about {re.escape(joint.axis)} of ",
                             header), (controller, joint.name)
        assert f"[{', '.join(model.joints)}]" in header
        assert f"const isp_real q[{n}]" in header and f"isp_real tau[{n}])" in header
        assert f"const isp_real q_ref[{n}], const isp_real w[3], isp_real dq_ref[{n}]" in source
        info = embedded.manifest(controller, model)
        for field in info["params"] + info["state"]:
            if field["shape"]:
                assert field["shape"][0] == n, (controller, field["name"])


@pytest.mark.parametrize("gimbal", GIMBALS)
def test_manifest_defaults_are_the_gimbals_default_gains(gimbal, models):
    """The C's defaults are GimbalModel.law_defaults() (Table 3 on the paper's gimbal)."""
    model = models[gimbal]
    defaults = model.law_defaults()
    for controller in embedded.CONTROLLERS:
        expected = embedded.parameter_values(controller, defaults[controller], 1e-4,
                                             gimbal=model)
        fields = embedded.manifest(controller, model)["params"]
        assert [f["name"] for f in fields] == list(expected)
        for field in fields:
            np.testing.assert_array_equal(np.asarray(field["default"], dtype=float),
                                          expected[field["name"]],
                                          err_msg=f"{gimbal} {controller} {field['name']}")


def test_defaults_differ_where_the_gimbals_do(models):
    """Not the paper's gains everywhere: the pan-tilt's joints are lighter than the
    paper's, so its default kp are smaller, joint by joint."""
    paper = embedded.manifest("pid", models["paper"])["params"]
    pan_tilt = embedded.manifest("pid", models["pan-tilt"])["params"]
    kp = {f["name"]: f["default"] for f in pan_tilt}["kp"]
    assert len(kp) == 2 and all(0 < v < 6.0 for v in kp)
    assert {f["name"]: f["default"] for f in paper}["kp"] == [6.0, 6.0, 8.0]


# --- The recorded run ---------------------------------------------------------------

def _inertia_scale(model: GimbalModel) -> float:
    """max(1, max r_k): how much larger than the paper's the gimbal's default gains are."""
    return max(1.0, float(np.max(model.inertia_ratios())))


@pytest.fixture(scope="module")
def recordings(models) -> dict[tuple[str, str], dict]:
    """For each gimbal and controller: the measurements at each sample of a closed-loop run
    on the gimbal, the loop's own torques and reference, and the Python twin's on them."""
    out = {}
    every = int(round(SAMPLE_TIME / PLANT_STEP))
    for name, model in models.items():
        config = default_config(model)
        for controller in embedded.CONTROLLERS:
            run = simulate(controller, BoatMotion(), RECORD_DURATION, config, step=PLANT_STEP,
                           controller_rate=1.0 / SAMPLE_TIME, log_every=every, gimbal=model)
            twin = embedded.DiscreteController(controller, getattr(config, controller),
                                               SAMPLE_TIME, gimbal=model)
            tau, q_ref, s = [], [], []
            for k in range(len(run.t)):
                tau.append(twin.step(run.q[k], run.dq[k], run.w[k]))
                q_ref.append(twin.q_ref.copy())
                s.append(twin.s.copy())
            out[name, controller] = {
                "inputs": np.hstack([run.q, run.dq, run.w]), "loop_tau": run.tau,
                "loop_q_ref": run.q_ref, "tau": np.array(tau), "q_ref": np.array(q_ref),
                "s": np.array(s)}
    return out


def _replay(controller: str, precision: str, inputs: np.ndarray, folder: Path, include: Path,
            sample_time: float = SAMPLE_TIME) -> np.ndarray:
    """Torques (m, n) [N m] and references (m, n) [rad] of tests/c/replay.c on ``inputs``,
    rows [q (n), dq (n), w (3)], with the defaults of the controller's .c in ``include``."""
    gcc = _gcc()
    exe = folder / f"replay_{controller}_{precision}"
    proc = subprocess.run(
        [gcc, *STRICT, "-O2", *PRECISIONS[precision], f"-DISP_CTRL={controller}",
         f'-DISP_HEADER="isp_{controller}.h"', f"-DISP_N_JOINTS=ISP_{controller.upper()}_N_JOINTS",
         "-I", str(include), str(REPLAY), str(include / f"isp_{controller}.c"), "-o", str(exe),
         "-lm"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    text = f"{sample_time!r} {len(inputs)}\n" + "\n".join(
        " ".join(repr(float(v)) for v in row) for row in inputs) + "\n"
    run = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    return np.loadtxt(run.stdout.splitlines(), ndmin=2)


@pytest.mark.parametrize("controller", embedded.CONTROLLERS)
@pytest.mark.parametrize("gimbal", GIMBALS)
def test_c_matches_the_python_controller_in_double(gimbal, controller, models, recordings,
                                                   tmp_path):
    model, rec = models[gimbal], recordings[gimbal, controller]
    n = model.n
    out = _replay(controller, "double", rec["inputs"], tmp_path, _folder(model))
    assert out.shape == (len(rec["inputs"]), 2 * n)
    scale = np.max(np.abs(rec["tau"]))
    assert scale > 1e-3  # the run exercises the controller
    keep = np.ones(len(out), dtype=bool)
    if controller == "smc":
        keep = np.all(np.abs(rec["s"]) > DOUBLE_SWITCHING_BAND, axis=1)
        assert np.count_nonzero(~keep) <= 2  # the start, on the reference
    np.testing.assert_allclose(out[keep, :n], rec["tau"][keep], rtol=0,
                               atol=DOUBLE_TORQUE_RTOL * scale)
    np.testing.assert_allclose(out[:, n:], rec["q_ref"], rtol=0, atol=DOUBLE_REFERENCE_ATOL)


@pytest.mark.parametrize("controller", embedded.CONTROLLERS)
@pytest.mark.parametrize("gimbal", GIMBALS)
def test_c_matches_the_python_controller_in_float(gimbal, controller, models, recordings,
                                                  tmp_path):
    model, rec = models[gimbal], recordings[gimbal, controller]
    n = model.n
    out = _replay(controller, "float", rec["inputs"], tmp_path, _folder(model))
    keep = np.ones(len(out), dtype=bool)
    if controller == "smc":
        keep = np.all(np.abs(rec["s"]) > FLOAT_SWITCHING_BAND, axis=1)
        assert np.count_nonzero(~keep) <= 0.01 * len(keep)
    np.testing.assert_allclose(out[keep, :n], rec["tau"][keep], rtol=0,
                               atol=FLOAT_TORQUE_ATOL * _inertia_scale(model))
    np.testing.assert_allclose(out[:, n:], rec["q_ref"], rtol=0, atol=FLOAT_REFERENCE_ATOL)
    # ... and float is not double in disguise: the difference is there, and larger.
    assert np.max(np.abs(out[:, :n] - rec["tau"])) > DOUBLE_TORQUE_RTOL * np.max(np.abs(rec["tau"]))


@pytest.mark.parametrize("controller", embedded.CONTROLLERS)
@pytest.mark.parametrize("gimbal", GIMBALS)
def test_python_controller_is_the_simulators_sampled_controller(gimbal, controller, models,
                                                                recordings):
    """Same law and adaptation as closed_loop's sampled controller (on two joints, the
    same idle third axis); only the reference rule differs (Heun over T_s here, RK4 over
    the plant steps there)."""
    model, rec = models[gimbal], recordings[gimbal, controller]
    np.testing.assert_allclose(rec["q_ref"], rec["loop_q_ref"], rtol=0, atol=REFERENCE_RULE_ATOL)
    np.testing.assert_allclose(rec["tau"], rec["loop_tau"], rtol=0,
                               atol=REFERENCE_RULE_TORQUE_ATOL * _inertia_scale(model))
    # The first sample holds the measured angles: the loop starts on its reference.
    np.testing.assert_array_equal(rec["q_ref"][0], rec["inputs"][0, :model.n])


def test_the_paper_presets_c_is_the_paper_derivations(models, recordings, tmp_path):
    """generated/gimbals/paper/embedded (the gimbal route) against generated/embedded (the
    paper's own derivation, the files as they always were): the same structs and laws to
    the character, and the same torques and references on the recorded run to rounding."""
    preset, paper = _folder(models["paper"]), embedded.embedded_dir()
    for controller in embedded.CONTROLLERS:
        ours, theirs = (embedded._manifest(folder)["controllers"][controller]
                        for folder in (preset, paper))
        assert ours == theirs
        law = re.compile(rf"^static void isp_{controller}_law\(.*?^}}$", re.MULTILINE | re.DOTALL)
        texts = [law.search((folder / f"isp_{controller}.c").read_text()).group(0)
                 for folder in (preset, paper)]
        assert texts[0] == texts[1]
        for precision in PRECISIONS:
            rec = recordings["paper", controller]
            a, b = (_replay(controller, precision, rec["inputs"], tmp_path, folder)
                    for folder in (preset, paper))
            scale = np.max(np.abs(a[:, :3]))
            # Double: only the line-of-sight rates' rounding differs (above).
            # Float: the same, at float's rounding, amplified as FLOAT_TORQUE_ATOL says.
            double = precision == "double"
            atol = DOUBLE_TORQUE_RTOL * scale if double else FLOAT_TORQUE_ATOL
            keep = np.ones(len(a), dtype=bool)
            if controller == "smc":
                band = DOUBLE_SWITCHING_BAND if double else FLOAT_SWITCHING_BAND
                keep = np.all(np.abs(rec["s"]) > band, axis=1)
            np.testing.assert_allclose(a[keep, :3], b[keep, :3], rtol=0, atol=atol)
            np.testing.assert_allclose(a[:, 3:], b[:, 3:], rtol=0,
                                       atol=DOUBLE_REFERENCE_ATOL if precision == "double"
                                       else FLOAT_REFERENCE_ATOL)


@pytest.mark.parametrize("r", [2.0, -2.0])
def test_reference_wraps_and_errors_stay_small_across_pi(r, models, tmp_path):
    """A base yawing through 180 degrees, either way: the reference wraps to [-pi, pi]
    and the error of an encoder that wraps too stays small (no 2 pi jump in the torque),
    in the twin and in the C alike. Each way crosses pi from its own side, so the wrap
    of an angle above pi and of one below -pi are both exercised."""
    sample_time = 1e-3  # [s]; r: base yaw rate [rad/s], the yaw joint turns at -r
    sign = np.sign(r)
    start = -sign * (np.pi - 0.01)
    rows = []
    for k in range(40):
        q = np.array([0.0, 0.0, float(embedded.wrap_angle(start - r * sample_time * k))])
        rows.append(np.concatenate([q, [0.0, 0.0, -r], [0.0, 0.0, r]]))
    inputs = np.array(rows)
    assert sign * inputs[-1, 2] > 0 > sign * inputs[0, 2]  # the encoder wrapped
    twin = embedded.DiscreteController("pid", PidGains(), sample_time)
    tau = np.array([twin.step(row[:3], row[3:6], row[6:]) for row in inputs])
    assert np.all(np.abs(twin.q_ref) <= np.pi) and sign * twin.q_ref[2] > 0
    assert np.max(np.abs(tau)) < 1e-6
    out = _replay("pid", "double", inputs, tmp_path, _folder(models["paper"]), sample_time)
    np.testing.assert_allclose(out[:, :3], tau, rtol=0, atol=1e-12)
    assert np.max(np.abs(out[:, 3:])) <= np.pi
