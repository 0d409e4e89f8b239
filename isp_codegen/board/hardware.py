"""Hardware in the loop: the embedded C controller flown against the gimbal's plant through
modelled sensors and motors.

The hardware loop is a mode of the one closed loop (``closed_loop.ClosedLoop``,
``hardware=True``): the same plant (any gimbal's, with its body parameters and, for
an imbalanced one, the base's specific force), the same reference and the same RK4
step of a sampled controller with held torque, compiled to C by
``compiled.c_source``. What it adds lies between the plant and the controller: the
controller is the generated embedded C (``embedded.source_files``, in double or in
float), sampled by the driver ``c/hardware.c`` through the sensor models below, and
the motor's lag, a state of the loop. The run is flown as ``simulate.fly`` flies:
validated by ``run_spec.RunSpec``, in the same chunks, on the motion's knots
(``motion.knots``, interpolated in C), with the same torque statistics. The
library is compiled and cached as the closed loop's (``compiled.build_library``).

Each item of ``[hardware]`` (``config.HardwareSettings``) is off by default; the
driver's numbers for them are the blocks of :data:`SENSORS`:

- Sampling: the controller runs at ``sample_rate`` (a whole number of steps; 0:
  every step) with zero-order hold; with ``computation_delay`` the torque computed
  at sample k is applied from sample k + 1 (the time the processor takes), else at once.
- Encoders: ``encoder_counts`` per turn, rounding to the nearest count
  (q_m = d round(q / d), d = 2 pi / counts), zero offset, one per joint.
- Joint rates: the true ones (``joint_rate = "ideal"``, a speed observer's), or
  the encoder angles' difference over T_s (``"encoder"``; 0 at the first sample).
- Rate gyro on the base, in B: w_m = w + bias + b + n, with ``gyro_bias`` constant,
  b a first-order Gauss-Markov process of standard deviation
  ``gyro_bias_instability`` and correlation time ``gyro_bias_time``
  (b_(k+1) = phi b_k + sqrt(1 - phi^2) sigma_b xi, phi = exp(-T_s / tau), started
  from its stationary distribution), and n white, of standard deviation
  N / sqrt(T_s) per sample for a noise density N [rad/s/sqrt(Hz)], which makes the
  integrated angle's random walk N sqrt(t). The normal draws come from NumPy's
  generator seeded with ``seed``: a run reproduces bit for bit.
- Motor: the torque follows the command through a first-order lag of bandwidth
  ``motor_bandwidth`` [Hz], integrated exactly over each step (the command is
  constant within a step): tau(t0 + s) = u + (tau(t0) - u) exp(-2 pi f s).
- Torque limit: [simulation]'s, applied inside the controller (its
  ``torque_limit`` field), as a board's firmware does.
- Sensor dynamics: ``gyro_bandwidth`` (the base gyro) and ``anti_alias_bandwidth``
  (before the sampler, on every gyro channel), second-order Butterworth stages on the
  true rate, exact over each plant step for the rate linear within it
  (:func:`filter_blocks`), started in steady state; the bias and the noise are added at
  the sample. ``joint_rate = "observer"``: a critically damped tracking observer of
  ``observer_bandwidth`` on the encoder angles (k1 = 2 w_o, k2 = w_o^2, forward Euler
  over T_s, started on the first angle at rest).
- Stabilization: ``"indirect"``, the above. ``"direct"``: a rate gyro on the payload
  reads g = (I + diag(s)) R^T w_cam + b_p + b(t) + n (w_cam the camera's inertial rate
  in its frame, through its bandwidth and the anti-alias filter; s the scale-factor
  errors; R = exp([theta]x) its misalignment; b_p, b(t), n as the base gyro's, from a
  stream of draws of their own, ``[seed, PAYLOAD_STREAM]``). The board maps it to the
  joints, de = (S J(q_m))^-1 S g at the encoder angles (:func:`payload_functions`),
  integrates it into the pointing error e (rectangle rule over T_s, 0 at the first
  sample) and hands the controller q = q_hold + e, dq = de on a base it reads as still
  (w = 0): its reference stays at q_hold, the first sample's angles, and its errors are
  e and de. The base gyro is not read; e is logged (``extras["e_board"]``).
- The controller's filters (``derivative_filter``, ``sliding_filter``) and its notch
  on the torque command (``controller_notch_frequency``, ``_width``, ``_depth``, per
  joint; ``filters``): its own, in its C (``derive/embedded.py``), filled into its
  parameter struct; the notch must lie below the Nyquist frequency of the sample rate.

Every run's metadata holds ``pointing_drift`` (:func:`pointing_drift`): how fast the
line of sight drifts, and what the gyro bias predicts; health reports a
"pointing_drift" problem for an indirect loop whose base gyro has a bias.

The tracking error and every metric are taken against the true line-of-sight
reference (integrated from the true base rates, as in ``simulate``), not against the
controller's own, so gyro noise and bias that walk the controller's reference away
count as pointing error; the controller's reference is logged beside it
(``states["q_ref_controller"]``).

The plant starts as ``simulate`` starts it (``[simulation] start``, through the same
``simulate.start_of_run``): at rest, or on the reference, its joint rates the gimbal's
generated line-of-sight rates at t = 0. Started on the reference, the controller's
first error is then the last bit of two computations of those rates (the C's and
CasADi's), as the simulated controller's is of its own two; a switching law (smc's
sign(s)) turns the sign of that bit into a kick of its switching gain, so smc's
runs from the reference agree with the simulated ones as closely as those bits do
(measured over 1 s of the boat: 1e-9 rad on pan-tilt, yaw-roll-pitch and the tests'
gimbal files, 2e-6 rad on the paper preset), and from rest to 1e-9 rad always.

The log holds the state before each step (no row for the state after the last one:
the controller would have to sample it).
"""
from __future__ import annotations

import ctypes
import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from .. import __version__
from ..config import Config, HardwareSettings, default_config
from ..controllers import BUILTIN_NAMES, controller_info, is_controller
from ..errors import SimulationDiverged, UserError
from ..files import json_safe
from ..gimbal.gimbal_file import AXES as AXIS_VECTORS
from ..gimbal.gimbal_model import GimbalModel, gimbal_model
from ..loop.closed_loop import MOTION_SIZE, Block, ClosedLoop, Layout
from ..loop.compiled import CompileError, build_library, compiler, stats_size
from ..loop.compiled import c_source as loop_source
from ..loop.run_spec import RunSpec, sample_steps
from ..loop.simulate import Result, RunLog, chunks, start_of_run
from ..motion.knots import describe_knots, motion_knots
from . import embedded

#: The driver (``c/hardware.c``): compiled after the closed loop's translation unit.
DRIVER_SOURCE = Path(__file__).resolve().parent / "c" / "hardware.c"
#: The rate gyro's axes: the base's p, q, r in B, whatever the gimbal's joints.
N_GYRO = 3
#: Per-sample normal draws: the gyro's white noise (3), then the bias walk's innovations (3).
N_DRAWS = 2 * N_GYRO
#: The payload gyro's normal draws come from NumPy's generator seeded [seed, this].
PAYLOAD_STREAM = 1
#: A gyro channel's filter (``filter_blocks``): up to two second-order stages, 4 states.
FILTER_STATES = 4
#: Its numbers: Phi (4 x 4, row-major), Gamma and Gamma_end (4 each: the weights of the
#: input at the step's start and end), C (4), the steady state per unit input.
FILTER_LAYOUT = Layout([Block("phi", FILTER_STATES * FILTER_STATES), Block("gamma", FILTER_STATES),
                        Block("gamma_end", FILTER_STATES), Block("c", FILTER_STATES),
                        Block("steady", FILTER_STATES)])
FILTER_SIZE = FILTER_LAYOUT.size
#: The damping of each second-order stage (Butterworth: -3 dB at its natural frequency).
FILTER_DAMPING = 1.0 / math.sqrt(2.0)
#: The sensor settings the driver reads (``driver_settings``), each [hardware] item's numbers.
SENSORS = Layout([
    Block("delay", 1),               # 1: one sample of computation delay, 0: none
    Block("encoder_counts", 1),      # counts per turn; 0: exact angles
    Block("encoder_rates", 1),       # 1: joint rates from the encoder difference; 0: true
    Block("gyro_bias", N_GYRO),      # constant bias [rad/s], in B
    Block("gyro_white_std", 1),      # white noise per sample [rad/s]: N / sqrt(T_s)
    Block("bias_phi", 1),            # Gauss-Markov exp(-T_s / tau)
    Block("bias_innovation_std", 1),  # Gauss-Markov sigma_b sqrt(1 - phi^2) [rad/s]
    Block("sample_time", 1),         # T_s [s]
    # Appended by the sensors' dynamics and the payload gyro (each off: 0).
    Block("observer", 1),            # 1: joint rates from the tracking observer
    Block("observer_k1", 1),         # its gains: 2 w_o [1/s] and w_o^2 [1/s^2]
    Block("observer_k2", 1),
    Block("base_filter_on", 1),      # 1: the base gyro's filter (filter_blocks) is on
    Block("base_filter", FILTER_SIZE),  # Phi, Gamma, C, steady state per unit input
    Block("payload_filter_on", 1),
    Block("payload_filter", FILTER_SIZE),
    Block("direct", 1),              # 1: direct stabilization on the payload gyro
    Block("payload_bias", N_GYRO),   # constant bias [rad/s], in the camera's frame
    Block("payload_white_std", 1),   # N / sqrt(T_s) [rad/s]
    Block("payload_bias_phi", 1),
    Block("payload_innovation_std", 1),
    Block("payload_matrix", N_GYRO * N_GYRO),  # (I + diag(scale)) R^T, row-major
])
#: Controller state fields not logged (bookkeeping of the reference's integration).
_UNLOGGED_STATE = ("q_ref_carry", "dq_ref", "ddq_ref", "started", "t", *embedded.NOTCH_STATES)


def controller_files(controller: str, model: GimbalModel) -> list[Path]:
    """The embedded controller's .h and .c: a built-in's generated files, or a law written
    in Python printed into the cache (``law_c``)."""
    if controller_info(controller).written:
        from .law_c import cached_sources

        return cached_sources(controller, model)
    return embedded.source_files(controller, model)


def controller_manifest(controller: str, model: GimbalModel) -> dict:
    """The fields of the embedded controller's structs (``embedded.manifest``'s shape)."""
    info = controller_info(controller)
    if info.written:
        from .law_c import manifest

        return manifest(info.user_law, model.n)
    return embedded.manifest(controller, model)


def controller_values(spec: RunSpec, sample_time: float, limit: np.ndarray,
                      model: GimbalModel, hw: HardwareSettings | None = None
                      ) -> dict[str, np.ndarray]:
    """The embedded controller's parameter struct for the run (``parameter_values``), its
    filter (PID's on de, the sliding laws' on s) and its notch on the torque command
    from ``hw`` (None: off)."""
    info = controller_info(spec.controller)
    notch = None if hw is None else embedded.notch_settings(hw, model.n, sample_time)
    if info.written:
        from .law_c import parameter_values

        return parameter_values(info.user_law, spec.law_params, model.n, sample_time, limit,
                                notch=notch)
    return embedded.parameter_values(
        spec.controller, spec.law_params, sample_time, limit, gimbal=model,
        filter_hz=0.0 if hw is None else embedded.filter_hz(spec.controller, hw),
        notch=notch)


def struct_dtype(fields: list[dict], precision: str) -> np.dtype:
    """The NumPy layout of a C struct of the manifest's ``fields``: C's alignment
    (``align=True``); ``isp_real`` is float64, or float32 in the float build."""
    real = np.float32 if precision == "float" else np.float64
    types = {"isp_real": real, "int": np.intc}
    return np.dtype([(f["name"], types[f["ctype"]], tuple(f["shape"])) for f in fields],
                    align=True)


def hardware_loop(controller: str, plant: str, gimbal: GimbalModel | None) -> ClosedLoop:
    """The closed loop in its hardware mode (once per process), on ``gimbal`` (None: the
    paper preset)."""
    gimbal = gimbal_model(gimbal)
    key = (controller_info(controller).identity, plant, gimbal.loop_key)
    if key not in _LOOPS:
        _LOOPS[key] = ClosedLoop(controller, plant, gimbal=gimbal, hardware=True)
    return _LOOPS[key]


def _defines(loop: ClosedLoop, controller_source: Path, controller: str) -> str:
    """What ``c/hardware.c`` needs #defined, beside the closed loop's own defines."""
    lines = [f"#define X_Q {loop.state.offsets['q'][0]}",
             f"#define X_DQ {loop.state.offsets['dq'][0]}",
             f"#define X_TAU_HELD {loop.state.offsets['tau_held'][0]}",
             f"#define N_HW {SENSORS.size}", f"#define N_DRAWS {N_DRAWS}",
             *(f"#define HW_{name.upper()} {offset}"
               for name, (offset, _) in SENSORS.offsets.items()),
             f"#define HW_FILTER_STATES {FILTER_STATES}",
             *(f"#define HW_FILTER_{name.upper()} {offset}"
               for name, (offset, _) in FILTER_LAYOUT.offsets.items()),
             f"#define CTRL_PREFIX isp_{controller}",
             f'#define CTRL_SOURCE "{controller_source.name}"']
    if loop.info.written:  # its step takes the base's dw and specific force beside w
        lines.append("#define CTRL_TAKES_BASE_MOTION 1")
    return "\n".join(lines) + "\n"


def c_source(controller: str, plant: str = "full", gimbal: GimbalModel | None = None) -> str:
    """The driver's translation unit: the closed loop's in its hardware mode (CasADi's
    step and output, the torque statistics, the motion's interpolation), then the
    embedded controller, included whole (the board's code, not a copy of it), and
    ``c/hardware.c``."""
    model = gimbal_model(gimbal)
    loop = hardware_loop(controller, plant, model)
    files = controller_files(controller, model)
    source = next(path for path in files if path.suffix == ".c")
    return (loop_source(loop, extra=payload_functions(model)) + _defines(loop, source, controller)
            + DRIVER_SOURCE.read_text())


def held_rows(model: GimbalModel) -> tuple[int, ...]:
    """The components of the camera's rate (in its frame) that the gimbal holds: all
    three for ``stabilize = "attitude"``, else the two across its line of sight (as the
    derivation's ``los`` holds them)."""
    if model.description.stabilize == "attitude":
        return (0, 1, 2)
    along = np.array(AXIS_VECTORS[model.description.los_axis], float)
    return tuple(k for k in range(3) if along[k] == 0)


def payload_functions(model: GimbalModel) -> tuple[ca.Function, ca.Function]:
    """The payload gyro's kinematics, from the gimbal's generated ``kinematics``:
    ``isp_hw_camera_rate(q, dq, w)``, the camera's (innermost body's) inertial rate
    [rad/s] in its own frame, w_cam = J(q) dq + b(q, w); and ``isp_hw_rate_error(q, g)``,
    the joint rates (S J)^-1 S g [rad/s] that turn the camera at g about its held axes
    (S: :func:`held_rows`), which for g = w_cam are dq minus the line-of-sight rates."""
    n = model.n
    q, dq, w, g = (ca.SX.sym(name, size) for name, size in
                   (("q", n), ("dq", n), ("w", 3), ("g", 3)))
    kinematics = model.function("kinematics")
    camera = kinematics(q=q, dq=dq, ddq=ca.SX.zeros(n), w=w, dw=ca.SX.zeros(3))
    w_cam = camera["w_" + model.joints[0]]
    rows = list(held_rows(model))
    jacobian = ca.jacobian(w_cam, dq)[rows, :]
    return (ca.Function("isp_hw_camera_rate", [q, dq, w], [w_cam], ["q", "dq", "w"], ["w_cam"]),
            ca.Function("isp_hw_rate_error", [q, g], [ca.solve(jacobian, g[rows])],
                        ["q", "g"], ["de"]))


def filter_blocks(bandwidths: tuple[float, ...], step: float) -> np.ndarray:
    """A gyro channel's filter over one plant step ``step`` [s] (:data:`FILTER_LAYOUT`):
    the stages of ``bandwidths`` [Hz] that are > 0 in cascade, each the second-order
    y'' = w_n^2 (u - y) - 2 zeta w_n y' (w_n = 2 pi f, zeta = :data:`FILTER_DAMPING`),
    states (y, y') per stage, exact over the step for its input linear between its
    values at the step's ends u0, u1 (first-order hold: expm of the augmented
    [[A, B, 0], [0, 0, 1/h], [0, 0, 0]] h = [[Phi, G1, G2], ...], and
    x1 = Phi x0 + (G1 - G2) u0 + G2 u1). All zeros when no stage is on."""
    from scipy.linalg import expm

    stages = [2 * math.pi * f for f in bandwidths if f > 0]
    if not stages:
        return np.zeros(FILTER_SIZE)
    a = np.zeros((FILTER_STATES + 2, FILTER_STATES + 2))   # then u, then its slope
    steady = np.zeros(FILTER_STATES)
    for k, wn in enumerate(stages):
        i, source = 2 * k, (FILTER_STATES if k == 0 else 2 * (k - 1))
        a[i, i + 1] = 1.0
        a[i + 1, i] = -wn * wn
        a[i + 1, i + 1] = -2.0 * FILTER_DAMPING * wn
        a[i + 1, source] += wn * wn
        steady[i] = 1.0
    a[FILTER_STATES, FILTER_STATES + 1] = 1.0 / step
    discrete = expm(a * step)
    g1, g2 = discrete[:FILTER_STATES, FILTER_STATES], discrete[:FILTER_STATES, FILTER_STATES + 1]
    c = np.zeros(FILTER_STATES)
    c[2 * (len(stages) - 1)] = 1.0
    return FILTER_LAYOUT.pack({"phi": discrete[:FILTER_STATES, :FILTER_STATES].ravel(),
                               "gamma": g1 - g2, "gamma_end": g2, "c": c, "steady": steady})


def rotation(vector) -> np.ndarray:
    """exp([v]x): the rotation by the rotation vector v [rad] (Rodrigues)."""
    v = np.asarray(vector, dtype=float)
    angle = float(np.linalg.norm(v))
    if angle == 0.0:
        return np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / angle
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


@dataclass
class HardwareLibrary:
    path: Path
    handle: ctypes.CDLL
    controller: str
    plant: str
    precision: str
    loop: ClosedLoop
    params_dtype: np.dtype      # the controller's parameter struct
    state_dtype: np.dtype       # its state struct, as the driver logs it
    context_size: int           # [bytes] the driver's context
    compiled: bool = False      # False when it came from the compile cache


_LOOPS: dict[tuple, ClosedLoop] = {}
_LIBRARIES: dict[tuple, HardwareLibrary] = {}
_DOUBLE_P = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")


def build(controller: str, plant: str = "full", precision: str = "double",
          notify: Callable[[str], None] | None = None,
          gimbal: GimbalModel | None = None) -> HardwareLibrary:
    """Compile the driver with the embedded controller (or take it from the cache), load it.

    Once per process for each (controller, plant, precision, gimbal). The compile and
    its cache are the closed loop's (``compiled.build_library``): the key covers the
    embedded controller's files and the precision, a damaged cached library is
    rebuilt, an unusable cache folder falls back to a temporary one. The NumPy layouts
    of the controller's structs are checked against the compiler's sizes.
    """
    model = gimbal_model(gimbal)
    loop = hardware_loop(controller, plant, model)
    key = (controller_info(controller).identity, plant, precision, model.loop_key)
    if key in _LIBRARIES:
        return _LIBRARIES[key]
    cc = compiler()
    if cc is None:
        raise CompileError("the hardware-in-the-loop run needs a C compiler (set CC or install gcc)")
    on = f" on the gimbal {model.name}"
    built = build_library(
        c_source(controller, plant, model), f"isp_hw_{controller}_{plant}_{precision}_{loop.key}",
        includes=controller_files(controller, model),
        flags=["-DISP_REAL_FLOAT"] if precision == "float" else [], cc=cc, notify=notify,
        message=f"compiling the embedded {controller} controller in the loop ({precision}{on})")
    handle = built.handle
    handle.isp_hw_sizes.restype = None
    handle.isp_hw_sizes.argtypes = [np.ctypeslib.ndpointer(dtype=np.int64, flags="C_CONTIGUOUS")]
    handle.isp_hw_init.restype = None
    handle.isp_hw_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p, _DOUBLE_P]
    handle.isp_hw_run.restype = ctypes.c_longlong
    handle.isp_hw_run.argtypes = [
        ctypes.c_void_p, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, ctypes.c_longlong, ctypes.c_double,
        _DOUBLE_P, _DOUBLE_P, ctypes.c_longlong, ctypes.c_longlong, ctypes.c_longlong,
        ctypes.c_longlong, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P,
        ctypes.c_void_p, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, ctypes.POINTER(ctypes.c_longlong)]
    sizes = np.zeros(3, dtype=np.int64)
    handle.isp_hw_sizes(sizes)
    info = controller_manifest(controller, model)
    params_dtype = struct_dtype(info["params"], precision)
    state_dtype = struct_dtype(info["state"], precision)
    if (params_dtype.itemsize, state_dtype.itemsize) != (int(sizes[1]), int(sizes[2])):
        raise CompileError(f"the {controller} controller's structs are {sizes[1]} and {sizes[2]} "
                           f"bytes in C but {params_dtype.itemsize} and {state_dtype.itemsize} "
                           f"from its manifest: run `make derive`")
    library = HardwareLibrary(built.path, handle, controller, plant, precision, loop,
                              params_dtype, state_dtype, int(sizes[0]), built.compiled)
    _LIBRARIES[key] = library
    return library


def driver_settings(hw: HardwareSettings, sample_time: float,
                    step: float | None = None) -> np.ndarray:
    """The driver's sensor settings (the blocks of :data:`SENSORS`) from [hardware];
    ``step`` [s]: the plant's, over which the gyros' filters advance (None: T_s)."""
    phi = math.exp(-sample_time / hw.gyro_bias_time)
    payload_phi = math.exp(-sample_time / hw.payload_gyro_bias_time)
    step = sample_time if step is None else step
    base_filter = filter_blocks((hw.gyro_bandwidth, hw.anti_alias_bandwidth), step)
    direct = hw.stabilization == "direct"
    payload_filter = filter_blocks((hw.payload_gyro_bandwidth, hw.anti_alias_bandwidth), step) \
        if direct else np.zeros(FILTER_SIZE)
    w_o = 2 * math.pi * hw.observer_bandwidth
    scale = np.diag(1.0 + np.asarray(hw.payload_gyro_scale_factor, dtype=float))
    return SENSORS.pack({
        "observer": [1.0 if hw.joint_rate == "observer" else 0.0],
        "observer_k1": [2.0 * w_o], "observer_k2": [w_o * w_o],
        "base_filter_on": [float(base_filter.any())], "base_filter": base_filter,
        "payload_filter_on": [float(payload_filter.any())], "payload_filter": payload_filter,
        "direct": [1.0 if direct else 0.0],
        "payload_bias": np.asarray(hw.payload_gyro_bias, dtype=float),
        "payload_white_std": [hw.payload_gyro_noise_density / math.sqrt(sample_time)],
        "payload_bias_phi": [payload_phi],
        "payload_innovation_std": [hw.payload_gyro_bias_instability
                                   * math.sqrt(1.0 - payload_phi * payload_phi)],
        "payload_matrix": (scale @ rotation(hw.payload_gyro_misalignment).T).ravel(),
        "delay": [1.0 if hw.computation_delay else 0.0],
        "encoder_counts": [float(hw.encoder_counts)],
        "encoder_rates": [1.0 if hw.joint_rate == "encoder" else 0.0],
        "gyro_bias": np.asarray(hw.gyro_bias, dtype=float),
        "gyro_white_std": [hw.gyro_noise_density / math.sqrt(sample_time)],
        "bias_phi": [phi],
        "bias_innovation_std": [hw.gyro_bias_instability * math.sqrt(1.0 - phi * phi)],
        "sample_time": [sample_time]})


def hardware_spec(controller: str, config: Config | None, duration: float, *,
                  step: float | None = None, log_every: int | None = None,
                  plant: str | None = None, hardware: HardwareSettings | None = None,
                  motion=None, gimbal: str | GimbalModel | None = None,
                  start: str | None = None) -> RunSpec:
    """The hardware run's specification: ``RunSpec.build``'s checks of the step, the
    duration, the log period, the plant, the joints and the motion, with the controller
    sampled at ``[hardware] sample_rate`` (``hardware.sample_rate`` names its errors; 0
    is a sample every step, and a period longer than the run is flown, its one sample
    at t = 0)."""
    if not is_controller(controller):
        raise UserError(f"unknown controller {controller!r}; choose from "
                        f"{', '.join(BUILTIN_NAMES)} or a law file PATH.py:FUNCTION")
    model = gimbal_model(gimbal)
    config = config if config is not None else default_config(model)
    hw = hardware if hardware is not None else config.hardware
    # [simulation] controller_rate is the simulated controller's: not this one's.
    spec = RunSpec.build(controller, config, duration=duration, step=step, log_every=log_every,
                         plant=plant, controller_rate=0.0, motion=motion, gimbal=model,
                         start=start)
    if controller_info(controller).written and (hw.derivative_filter or hw.sliding_filter):
        raise UserError(f"hardware.derivative_filter and hardware.sliding_filter are filters "
                        f"of the built-in controllers' C; the law {controller} has neither")
    if hw.stabilization == "direct" and controller_info(controller).written:
        raise UserError(f'hardware.stabilization = "direct" flies the built-in controllers '
                        f"(their law reads the pointing and rate errors alone); the law "
                        f"{controller} reads the joint angles themselves: fly it "
                        f'"indirect"')
    every = sample_steps("hardware.sample_rate", hw.sample_rate, spec.step, zero="every step")
    embedded.notch_settings(hw, model.n, every * spec.step)  # a notch it cannot sample: refused
    return dataclasses.replace(spec, controller_rate=1.0 / (every * spec.step), sample_every=every)


def simulate_hardware(controller: str, motion, duration: float, config: Config | None = None, *,
                      step: float | None = None, log_every: int | None = None,
                      plant: str | None = None, hardware: HardwareSettings | None = None,
                      progress: Callable[[float, float], None] | None = None,
                      q0=None, gimbal: str | GimbalModel | None = None,
                      start: str | None = None) -> Result:
    """Fly the embedded C ``controller`` through the [hardware] sensors and motor.

    Parameters
    ----------
    controller : "afsmc", "pid" or "smc"; its parameters come from ``config``.
    motion : as for ``simulate.simulate``: ``rates(t) -> (w, dw)`` in B [rad/s, rad/s^2]
        (and the specific force, for an imbalanced gimbal, as there).
    duration : simulated time [s].
    config : gimbal, controller, [simulation] (step, plant, torque limit, friction
        smoothing, start) and [hardware] settings, made for ``gimbal``'s joints; None:
        ``config.default_config(gimbal)`` (every [hardware] item off).
    step, log_every, plant : override the config's [simulation] values.
    hardware : override the config's [hardware] settings.
    progress : ``progress(simulated_s, total_s)`` after each chunk.
    q0 : initial angles [rad], one per joint; default as in ``simulate``: the camera on
        its target.
    gimbal : a preset's name, a gimbal file or a ``GimbalModel``; None: the paper's.
    start : "reference" or "rest" (see the module docstring); None: the config's
        ``[simulation] start``.

    Returns
    -------
    Result
        As ``simulate``'s, every per-joint array keyed by the gimbal's joints (state
        order), with e = q - q_ref against the true reference, ``tau`` the torque the
        motors apply, ``states`` the controller's logged state ("q_ref_controller"
        (n, J) [rad], and "sigma" (n, J), "f" (n, J, J), or "integral"), ``extras``
        "ddq_ref", "tau_command" (n, J) [N m] and the per-step torque statistics.

    Raises ``run_spec.SettingError`` (a ``UserError``) naming a setting that cannot be
    flown, ``SimulationDiverged`` when the state becomes non-finite.
    """
    model = gimbal_model(gimbal)
    config = config if config is not None else default_config(model)
    hw = hardware if hardware is not None else config.hardware
    spec = hardware_spec(controller, config, duration, step=step, log_every=log_every,
                         plant=plant, hardware=hw, motion=motion, gimbal=model, start=start)
    return fly_hardware(spec, hw, motion, progress=progress, q0=q0, gimbal=model)


def fly_hardware(spec: RunSpec, hw: HardwareSettings, motion, *,
                 progress: Callable[[float, float], None] | None = None, q0=None,
                 gimbal: GimbalModel | None = None) -> Result:
    """Fly a validated hardware run (``hardware_spec``), as ``simulate.fly`` flies: chunks
    of steps through the compiled driver, on the motion's knots, then the logged result.
    ``gimbal``: the embedded controller's gimbal (None: the spec's)."""
    model = gimbal if gimbal is not None else spec.gimbal_model
    library = build(spec.controller, spec.plant, hw.precision, getattr(progress, "note", None),
                    model)
    loop = library.loop
    sample_time = spec.sample_time
    p = loop.parameter_vector(spec.bodies, None, spec.options,
                              motor_rate=2 * math.pi * hw.motor_bandwidth)
    limit = np.asarray(spec.options.torque_limit, dtype=float)
    values = controller_values(spec, sample_time, limit, model, hw)
    params = np.zeros(1, dtype=library.params_dtype)
    for name, value in values.items():
        params[name] = value
    sensors = driver_settings(hw, sample_time, spec.step)
    rng = np.random.default_rng(hw.seed)
    bias_walk0 = hw.gyro_bias_instability * rng.standard_normal(N_GYRO)
    # The payload gyro's draws: a stream of their own, so the base gyro's stay as they were.
    direct = hw.stabilization == "direct"
    payload_rng = np.random.default_rng([hw.seed, PAYLOAD_STREAM]) if direct else None
    payload_walk0 = (hw.payload_gyro_bias_instability * payload_rng.standard_normal(N_GYRO)
                     if direct else np.zeros(N_GYRO))
    bias_walk0 = np.ascontiguousarray(np.concatenate([bias_walk0, payload_walk0]))
    context = ctypes.create_string_buffer(library.context_size)
    library.handle.isp_hw_init(context, params.ctypes.data, bias_walk0)

    # The plant starts as `simulate` starts it (module docstring); the motor at rest.
    motion, gravity, q0, x = start_of_run(loop, motion, spec.start, q0)
    log = RunLog(spec, loop)
    states = np.empty(log.states.shape[0], dtype=library.state_dtype)
    board = np.empty((log.states.shape[0], loop.n))
    tau_prev = np.full(loop.n, np.nan)
    for done, n in chunks(spec):
        knots = motion_knots(motion, done, n, spec.step, gravity)
        first = -(-done // spec.sample_every)        # first sample index at or after done
        last = -(-(done + n) // spec.sample_every)    # first sample index at or after done + n
        shape = (max(last - first, 1), N_DRAWS)
        draws = np.ascontiguousarray(rng.standard_normal(shape))
        payload_draws = np.ascontiguousarray(payload_rng.standard_normal(shape)) if direct \
            else np.zeros(shape)
        chunk = _run_chunk(library, context, x, knots, spec, p, sensors, done, n, draws,
                           payload_draws, tau_prev)
        x_log, y_log, m_log, state_log, board_log, stats, bad = chunk
        states[log.n:log.n + len(x_log)] = state_log
        board[log.n:log.n + len(x_log)] = board_log
        log.add(x_log, y_log, stats, m_log)
        if bad is not None:
            raise _diverged(spec, loop, x, done + bad)
        if progress is not None:
            progress((done + n) * spec.step, spec.n_steps * spec.step)
    metadata = _metadata(spec, hw, loop, model, motion, q0, limit)
    result = _result(loop, log, states[:log.n], spec, metadata)
    if direct:  # the board's pointing error: the integral of the payload gyro's rate error
        result.extras["e_board"] = board[:log.n]
    metadata["pointing_drift"] = pointing_drift(result, hw, loop, model)
    return result


def pointing_drift(result: Result, hw: HardwareSettings, loop: ClosedLoop,
                   model: GimbalModel) -> dict:
    """How fast the line of sight drifts from its true reference in the run, and what the
    gyro bias predicts for it.

    ``measured_rad_s``: the camera's rate of drift [rad/s], |S J(q) de/dt| with de/dt
    each joint's least-squares slope of e = q - q_ref over the run and S J the camera's
    held rates per joint rate (:func:`payload_functions`) at the run's mean reference.
    ``predicted_rad_s``: indirect, |S R b|, the base gyro's constant bias b seen in the
    camera's frame (the reference integrates w + b, so the camera turns at -S R b);
    direct, |S b_p|, the payload gyro's (the loop nulls the reading, so the camera turns
    at -b_p, to first order in its scale factor and misalignment). ``bias_rad_s``: |b|
    (indirect) or |b_p| (direct)."""
    camera_rate, _ = payload_functions(model)
    t = np.asarray(result.t, dtype=float)
    e = np.asarray(result.q, dtype=float) - np.asarray(result.q_ref, dtype=float)
    q_mean = np.asarray(result.q_ref, dtype=float).mean(axis=0)
    rows = list(held_rows(model))
    if t.size >= 2 and t[-1] > t[0]:
        centred = t - t.mean()
        slope = centred @ (e - e.mean(axis=0)) / float(centred @ centred)
    else:
        slope = np.zeros(loop.n)
    measured = np.asarray(camera_rate(q_mean, slope, np.zeros(3))).ravel()[rows]
    direct = hw.stabilization == "direct"
    if direct:
        bias = np.asarray(hw.payload_gyro_bias, dtype=float)
        predicted = bias[rows]
    else:
        bias = np.asarray(hw.gyro_bias, dtype=float)
        predicted = np.asarray(camera_rate(q_mean, np.zeros(loop.n), bias)).ravel()[rows]
    return {"stabilization": hw.stabilization,
            "measured_rad_s": float(np.linalg.norm(measured)),
            "predicted_rad_s": float(np.linalg.norm(predicted)),
            "bias_rad_s": float(np.linalg.norm(bias)),
            "source": "payload gyro" if direct else "base gyro"}


def _run_chunk(library: HardwareLibrary, context, x: np.ndarray, knots, spec: RunSpec,
               p: np.ndarray, sensors: np.ndarray, done: int, n: int, draws: np.ndarray,
               payload_draws: np.ndarray, tau_prev: np.ndarray):
    """One call of the driver: n steps from global step ``done``, x updated in place.
    (x, y, motion, controller state, board's pointing error and statistics logs, index
    of a diverged step)."""
    loop = library.loop
    n_log_max = n // spec.log_every + 2
    x_log = np.empty((n_log_max, loop.state.size))
    y_log = np.empty((n_log_max, loop.outputs.size))
    m_log = np.empty((n_log_max, MOTION_SIZE))
    state_log = np.empty(n_log_max, dtype=library.state_dtype)
    board_log = np.empty((n_log_max, loop.n))
    stats = np.empty((n_log_max, stats_size(loop.n)))
    n_logged = ctypes.c_longlong(0)
    bad = library.handle.isp_hw_run(
        context, x, np.ascontiguousarray(knots.t, dtype=np.float64),
        np.ascontiguousarray(knots.values, dtype=np.float64), len(knots.t), spec.step, p,
        sensors, n, spec.log_every, done, spec.sample_every, draws, payload_draws, x_log,
        y_log, m_log, state_log.ctypes.data, board_log, stats, tau_prev, ctypes.byref(n_logged))
    count = n_logged.value
    return (x_log[:count], y_log[:count], m_log[:count], state_log[:count], board_log[:count],
            stats[:count], None if bad < 0 else int(bad))


def _diverged(spec: RunSpec, loop: ClosedLoop, x_bad: np.ndarray, step_index: int):
    bad = []
    for name, value in loop.state.split(np.asarray(x_bad)).items():
        bad += [f"{name}[{loop.joints[k]}]" if value.size == loop.n else f"{name}[{k}]"
                for k in np.flatnonzero(~np.isfinite(value))]
    t = (step_index + 1) * spec.step
    return SimulationDiverged(
        f"the embedded {spec.controller} controller in the loop diverged at t = {t:.6g} s "
        f"(sampled at {1.0 / spec.sample_time:g} Hz): for this loop's fast poles the sample "
        f"rate is too slow, or the delay, the motor lag or the sensor noise too much "
        f"(`isp sample-rate` finds the slowest rate that holds)",
        t=t, step=step_index + 1, states=tuple(bad), controller=spec.controller)


def _metadata(spec: RunSpec, hw: HardwareSettings, loop: ClosedLoop, model: GimbalModel,
              motion, q0: np.ndarray, limit: np.ndarray) -> dict:
    describe = getattr(motion, "describe", None)
    gravity = model.gravity if loop.uses_specific_force else None
    return {"controller": spec.controller, "embedded": True, "plant": spec.plant,
            "backend": f"embedded C ({hw.precision})", "step_s": spec.step,
            "log_every": spec.log_every, "duration_s": spec.duration,
            "sample_rate_hz": 1.0 / spec.sample_time, "q0": q0.tolist(), "start": spec.start,
            "motion": describe() if callable(describe) else {"name": getattr(motion, "name", "?")},
            "motion_in_the_loop": describe_knots(motion, spec.step, gravity),
            "gimbal": model.describe(), "joints": list(loop.joints),
            "hardware": {k: json_safe(v) for k, v in vars(hw).items()},
            "controller_params": {k: json_safe(v) for k, v in vars(spec.law_params).items()},
            "torque_limit": json_safe(limit),
            "versions": {"isp_codegen": __version__, "casadi": ca.__version__,
                         "numpy": np.__version__}}


def _result(loop: ClosedLoop, log: RunLog, states: np.ndarray, spec: RunSpec,
            metadata: dict) -> Result:
    xs, ys = log.unpacked(loop)
    logged = {}
    for name in (f for f in states.dtype.names if f not in _UNLOGGED_STATE):
        key = "q_ref_controller" if name == "q_ref" else name
        logged[key] = np.asarray(states[name], dtype=float).reshape(log.n, *states.dtype[name].shape)
    plant = {name: ys[name] for name in loop.elements.output_names()}  # the joints' plant
    return log.result(loop, spec, metadata, xs, ys, logged,
                      {"ddq_ref": ys["ddq_ref"], "tau_command": xs["tau_held"], **plant})
