"""Hardware in the loop: the embedded C controller flown against the full plant through
modelled sensors and motors.

``simulate_hardware(controller, motion, duration, config)`` compiles, in one
translation unit, the controller's generated C (``generated/embedded/isp_<ctrl>.c``,
in double or in float), CasADi's C of one RK4 step of the plant with a held torque
command, and a driver loop with the sensor and motor models below (its torque
statistics are the closed loop's, ``c/interval_stats.c``); it compiles and caches
the library as the closed loop's (``compiled.build_library``), loads it with ctypes
and runs it in chunks, as ``simulate`` does. The plant,
friction and torque limit are the simulator's; what is new is what lies between
the plant and the controller, each item of ``[hardware]`` (``config.HardwareSettings``)
off by default:

- Sampling: the controller runs at ``sample_rate`` (a whole number of steps; 0:
  every step) with zero-order hold; with ``computation_delay`` the torque computed
  at sample k is applied from sample k + 1 (the time the processor takes), else at once.
- Encoders: ``encoder_counts`` per turn, rounding to the nearest count
  (q_m = d round(q / d), d = 2 pi / counts), zero offset.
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

The tracking error and every metric are taken against the true line-of-sight
reference (integrated from the true base rates, as in ``simulate``), not against the
controller's own, so gyro noise and bias that walk the controller's reference away
count as pointing error; the controller's reference is logged beside it
(``states["q_ref_controller"]``).
"""
from __future__ import annotations

import ctypes
import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from . import __version__, embedded, model
from .compiled import N_STATS, STATS_SOURCE, CompileError, build_library, compiler
from .config import Config, HardwareSettings
from .errors import SimulationDiverged, UserError
from .files import json_safe
from .params import CONTROLLERS, PLANTS
from .reference import initial_reference
from .run_spec import sample_steps
from .simulate import CHUNK_STEPS, TORQUE_STAT_NAMES, Result, initial_rates

#: Base motion at one instant: [w, dw] (the paper's balanced gimbal feels no specific force).
MOTION_SIZE = 6
#: Plant state: q, dq and the true line-of-sight reference q_ref [rad, rad/s, rad].
NX = 9
#: Plant parameters: inertia (9), viscous (3), coulomb (3), friction smoothing (1) [rad/s],
#: motor lag rate 2 pi f (1) [rad/s]; 0: no lag.
NP = 17
#: Outputs logged: the true reference's rate dq_ref (3) and acceleration ddq_ref (3).
NY = 6
#: Per-sample normal draws: gyro white noise (3) and bias-instability innovations (3).
N_DRAWS = 6
#: Driver settings: [delay, encoder counts, encoder rates, gyro bias (3), white-noise
#: std per sample, Gauss-Markov phi, Gauss-Markov innovation std, sample time].
N_HW = 10
#: Controller state fields not logged (bookkeeping of the reference's integration).
_UNLOGGED_STATE = ("q_ref_carry", "dq_ref", "started")


def _motor_torque(tau0, command, rate, offset):
    """The lagged motor torque at ``offset`` [s] into a step that starts at tau0."""
    lagged = command + (tau0 - command) * ca.exp(-rate * offset)
    return ca.if_else(rate > 0, lagged, command)


def plant_functions(plant: str) -> tuple[ca.Function, ca.Function]:
    """(RK4 step with a held command and a lagged motor, logged outputs), in CasADi.

    step(x, motion0, motion_half, motion1, h, tau_command, tau_motor, p) ->
    (x_next, tau_step: the RK4-weighted torque of the step, tau_motor_next).
    """
    if plant not in PLANTS:
        raise UserError(f"unknown plant {plant!r}; choose from {', '.join(PLANTS)}")
    dynamics, los = model.load(f"dynamics_{plant}"), model.load("los_rates")
    x = ca.SX.sym("x", NX)
    p = ca.SX.sym("p", NP)
    inertia, viscous, coulomb = p[:9], p[9:12], p[12:15]
    smooth, rate = p[15], p[16]

    def rhs(xs, motion, tau):
        q, dq, q_ref = xs[:3], xs[3:6], xs[6:9]
        w, dw = motion[:3], motion[3:]
        # Smooth Coulomb friction as closed_loop adds it: a torque -F tanh(dq / eps)
        # with the plant's own Coulomb term off.
        smoothing_on = smooth > 0
        smooth_friction = -coulomb * ca.tanh(dq / ca.fmax(smooth, 1e-300))
        plant_tau = tau + ca.if_else(smoothing_on, smooth_friction, ca.DM.zeros(3))
        plant_coulomb = ca.if_else(smoothing_on, ca.DM.zeros(3), coulomb)
        ddq = dynamics(q=q, dq=dq, w=w, dw=dw, tau=plant_tau, inertia=inertia, viscous=viscous,
                       coulomb=plant_coulomb)["ddq"]
        return ca.vertcat(dq, ddq, los(q=q_ref, w=w, dw=dw)["dq"])

    m0, m_half, m1 = (ca.SX.sym(n, MOTION_SIZE) for n in ("motion0", "motion_half", "motion1"))
    h, command, tau0 = ca.SX.sym("h"), ca.SX.sym("tau_command", 3), ca.SX.sym("tau_motor", 3)
    taus = [_motor_torque(tau0, command, rate, c * h) for c in (0.0, 0.5, 0.5, 1.0)]
    k1 = rhs(x, m0, taus[0])
    k2 = rhs(x + h / 2 * k1, m_half, taus[1])
    k3 = rhs(x + h / 2 * k2, m_half, taus[2])
    k4 = rhs(x + h * k3, m1, taus[3])
    x_next = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    tau_step = (taus[0] + 2 * taus[1] + 2 * taus[2] + taus[3]) / 6
    step = ca.Function("isp_hw_plant_step", [x, m0, m_half, m1, h, command, tau0, p],
                       [x_next, tau_step, taus[3]],
                       ["x", "motion0", "motion_half", "motion1", "h", "tau_command",
                        "tau_motor", "p"], ["x_next", "tau_step", "tau_motor_next"])
    reference = los(q=x[6:9], w=m0[:3], dw=m0[3:])
    output = ca.Function("isp_hw_output", [x, m0], [ca.vertcat(reference["dq"], reference["ddq"])],
                         ["x", "motion"], ["y"])
    return step, output


def _c_element(prefix: str, field: dict, k: int) -> str:
    shape = field["shape"]
    if not shape:
        return f"{prefix}{field['name']}"
    if len(shape) == 1:
        return f"{prefix}{field['name']}[{k}]"
    return f"{prefix}{field['name']}[{k // shape[1]}][{k % shape[1]}]"


def _field_size(field: dict) -> int:
    return int(np.prod(field["shape"])) if field["shape"] else 1


def logged_state_fields(controller: str) -> list[dict]:
    """The controller state fields the driver logs: q_ref, then the adaptive states."""
    return [f for f in embedded.manifest(controller)["state"] if f["name"] not in _UNLOGGED_STATE]


def _struct_glue(controller: str) -> str:
    """C that fills the parameter struct from doubles and reads the logged state out."""
    info = embedded.manifest(controller)
    fill, k = [], 0
    for field in info["params"]:
        cast = "(int)" if field["ctype"] == "int" else "(isp_real)"
        for j in range(_field_size(field)):
            fill.append(f"  {_c_element('p->', field, j)} = {cast}v[{k}];")
            k += 1
    read, k = [], 0
    for field in logged_state_fields(controller):
        for j in range(_field_size(field)):
            read.append(f"  out[{k}] = (double){_c_element('s->', field, j)};")
            k += 1
    c = controller
    return "\n".join([
        f"#define N_CTRL_PARAMS {sum(_field_size(f) for f in info['params'])}",
        f"#define N_CTRL_LOG {k}",
        f"typedef isp_{c}_params ctrl_params;", f"typedef isp_{c}_state ctrl_state;",
        f"#define ctrl_init isp_{c}_init", f"#define ctrl_step isp_{c}_step",
        "static void ctrl_fill(ctrl_params* p, const double* v) {", *fill, "}",
        "static void ctrl_read(const ctrl_state* s, double* out) {", *read, "}", ""])


_DRIVER = r"""
/* Hardware-in-the-loop driver: the embedded controller, sampled, through the sensor and
 * motor models of isp_codegen/hardware.py, against n_steps RK4 steps of the plant.
 * motion: (2 n_steps + 1) rows of MOTION_SIZE, the base motion at t0 + j h/2.
 * draws: N_DRAWS normals for each sample this call takes, in order. The torque
 * statistics (interval_stats, N_STATS) are the closed loop's: isp_codegen/c/interval_stats.c.
 * Before global step k: a sample when k % sample_every == 0, then the log when
 * k % log_every == 0. Returns -1, or the index of the step whose state went non-finite. */
#include <math.h>
#include <stdlib.h>

typedef struct {
  ctrl_params cp;
  ctrl_state cs;
  double tau_command[3];   /* the command the motor is following [N m] */
  double tau_pending[3];   /* computed at the last sample, applied at the next (delay) */
  double tau_motor[3];     /* the motor's torque at the start of the step (lag) */
  double q_encoder_prev[3];
  double bias_walk[3];     /* the Gauss-Markov part of the gyro bias [rad/s] */
  long long samples;       /* samples taken so far */
} hw_context;

CASADI_SYMBOL_EXPORT long long isp_hw_context_size(void) { return (long long)sizeof(hw_context); }

CASADI_SYMBOL_EXPORT void isp_hw_init(hw_context* c, const double* ctrl_values,
                                      const double* bias_walk0) {
  int i;
  ctrl_fill(&c->cp, ctrl_values);
  ctrl_init(&c->cs, &c->cp);
  for (i = 0; i < 3; ++i) {
    c->tau_command[i] = c->tau_pending[i] = c->tau_motor[i] = c->q_encoder_prev[i] = 0.0;
    c->bias_walk[i] = bias_walk0[i];
  }
  c->samples = 0;
}

/* hw: see N_HW in hardware.py. */
static void hw_sample(hw_context* c, const double* x, const double* m0, const double* hw,
                      const double* xi) {
  isp_real q[3], dq[3], w[3], tau[3];
  const double counts = hw[1], sample_time = hw[9];
  int i;
  for (i = 0; i < 3; ++i) {
    double angle = x[i], rate = x[3 + i];
    if (counts > 0) {
      const double d = 6.283185307179586 / counts;
      angle = d * floor(x[i] / d + 0.5);
    }
    if (hw[2] != 0) {
      rate = c->samples > 0 ? (angle - c->q_encoder_prev[i]) / sample_time : 0.0;
      c->q_encoder_prev[i] = angle;
    }
    q[i] = (isp_real)angle;
    dq[i] = (isp_real)rate;
    w[i] = (isp_real)(m0[i] + hw[3 + i] + c->bias_walk[i] + hw[6] * xi[i]);
    c->bias_walk[i] = hw[7] * c->bias_walk[i] + hw[8] * xi[3 + i];
  }
  ctrl_step(&c->cs, &c->cp, q, dq, w, tau);
  for (i = 0; i < 3; ++i) {
    if (hw[0] != 0) {
      c->tau_command[i] = c->tau_pending[i];
      c->tau_pending[i] = (double)tau[i];
    } else {
      c->tau_command[i] = (double)tau[i];
    }
  }
  c->samples += 1;
}

#define NXL (NX + 6 + N_CTRL_LOG)

CASADI_SYMBOL_EXPORT long long isp_hw_run(hw_context* c, double* x, const double* motion,
    double h, const double* p, const double* hw, long long n_steps, long long log_every,
    long long step_offset, long long sample_every, const double* draws, double* x_log,
    double* y_log, double* stats_log, double* tau_prev, long long* n_logged) {
  casadi_int sz_arg = 0, sz_res = 0, sz_iw = 0, sz_w = 0;
  const casadi_real** arg;
  casadi_real** res;
  casadi_int* iw;
  casadi_real* w;
  double x_next[NX], tau_step[3], tau_motor_next[3];
  interval_stats stats;
  long long bad = -1, logged = 0, taken = 0, k;
  int i;
  isp_hw_plant_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  {
    casadi_int a2, r2, i2, w2;
    isp_hw_output_work(&a2, &r2, &i2, &w2);
    if (a2 > sz_arg) sz_arg = a2;
    if (r2 > sz_res) sz_res = r2;
    if (i2 > sz_iw) sz_iw = i2;
    if (w2 > sz_w) sz_w = w2;
  }
  arg = malloc(sizeof(casadi_real*) * (size_t)(sz_arg + 1));
  res = malloc(sizeof(casadi_real*) * (size_t)(sz_res + 1));
  iw = malloc(sizeof(casadi_int) * (size_t)(sz_iw + 1));
  w = malloc(sizeof(casadi_real) * (size_t)(sz_w + 1));
  stats_reset(&stats);
  for (k = 0; k < n_steps; ++k) {
    const double* m0 = motion + (2 * k) * MOTION_SIZE;
    const int lag = p[16] > 0;
    if ((k + step_offset) % sample_every == 0) {
      hw_sample(c, x, m0, hw, draws + taken * N_DRAWS);
      ++taken;
    }
    if ((k + step_offset) % log_every == 0) {
      double* row = x_log + logged * NXL;
      stats_open_row(&stats, stats_log, logged);
      for (i = 0; i < NX; ++i) row[i] = x[i];
      for (i = 0; i < 3; ++i) row[NX + i] = lag ? c->tau_motor[i] : c->tau_command[i];
      ctrl_read(&c->cs, row + NX + 3);
      for (i = 0; i < 3; ++i) row[NX + 3 + N_CTRL_LOG + i] = c->tau_command[i];
      arg[0] = x; arg[1] = m0;
      res[0] = y_log + logged * NY;
      isp_hw_output(arg, res, iw, w, 0);
      ++logged;
    }
    arg[0] = x; arg[1] = m0; arg[2] = m0 + MOTION_SIZE; arg[3] = m0 + 2 * MOTION_SIZE;
    arg[4] = &h; arg[5] = c->tau_command; arg[6] = c->tau_motor; arg[7] = p;
    res[0] = x_next; res[1] = tau_step; res[2] = tau_motor_next;
    isp_hw_plant_step(arg, res, iw, w, 0);
    for (i = 0; i < NX; ++i) x[i] = x_next[i];
    for (i = 0; i < 3; ++i) c->tau_motor[i] = lag ? tau_motor_next[i] : c->tau_command[i];
    stats_add(&stats, tau_step, tau_prev);
    for (i = 0; i < NX; ++i) {
      if (!isfinite(x[i])) { bad = k; break; }
    }
    if (bad >= 0) break;
  }
  stats_close_row(&stats, stats_log, logged);
  free((void*)arg); free(res); free(iw); free(w);
  *n_logged = logged;
  return bad;
}
"""


def c_source(controller: str, plant: str) -> str:
    """The driver's translation unit: CasADi's plant, the embedded controller, the torque
    statistics of the closed loop's driver, the loop."""
    step, output = plant_functions(plant)
    gen = ca.CodeGenerator("isp_hw.c", {"with_header": False, "verbose": False})
    gen.add(step)
    gen.add(output)
    with tempfile.TemporaryDirectory() as tmp:
        gen.generate(tmp + "/")
        source = (Path(tmp) / "isp_hw.c").read_text()
    # NQ: the joints of the torque statistics (N_STATS = 4 NQ, as compiled.N_STATS).
    defines = (f"#define NX {NX}\n#define NY {NY}\n#define MOTION_SIZE {MOTION_SIZE}\n"
               f"#define NQ 3\n#define N_DRAWS {N_DRAWS}\n")
    # The controller as generated, included whole: the board's code, not a copy of it.
    return (source + defines + f'#include "isp_{controller}.c"\n' + _struct_glue(controller)
            + STATS_SOURCE.read_text() + _DRIVER)


@dataclass
class HardwareLibrary:
    path: Path
    handle: ctypes.CDLL
    controller: str
    plant: str
    precision: str
    compiled: bool = False   # False when it came from the compile cache


_LIBRARIES: dict[tuple[str, str, str], HardwareLibrary] = {}
_DOUBLE_P = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")


def build(controller: str, plant: str = "full", precision: str = "double",
          notify: Callable[[str], None] | None = None) -> HardwareLibrary:
    """Compile the driver with the embedded controller (or take it from the cache), load it.

    Once per process for each (controller, plant, precision). The compile and its cache
    are the closed loop's (``compiled.build_library``): the key covers the embedded
    controller's files and the precision, a damaged cached library is rebuilt, an
    unusable cache folder falls back to a temporary one.
    """
    key = (controller, plant, precision)
    if key in _LIBRARIES:
        return _LIBRARIES[key]
    cc = compiler()
    if cc is None:
        raise CompileError("the hardware-in-the-loop run needs a C compiler (set CC or install gcc)")
    built = build_library(
        c_source(controller, plant), f"isp_hw_{controller}_{plant}_{precision}",
        includes=embedded.source_files(controller),
        flags=["-DISP_REAL_FLOAT"] if precision == "float" else [], cc=cc, notify=notify,
        message=f"compiling the embedded {controller} controller in the loop ({precision})")
    handle = built.handle
    handle.isp_hw_context_size.restype = ctypes.c_longlong
    handle.isp_hw_context_size.argtypes = []
    handle.isp_hw_init.restype = None
    handle.isp_hw_init.argtypes = [ctypes.c_void_p, _DOUBLE_P, _DOUBLE_P]
    handle.isp_hw_run.restype = ctypes.c_longlong
    handle.isp_hw_run.argtypes = [
        ctypes.c_void_p, _DOUBLE_P, _DOUBLE_P, ctypes.c_double, _DOUBLE_P, _DOUBLE_P,
        ctypes.c_longlong, ctypes.c_longlong, ctypes.c_longlong, ctypes.c_longlong, _DOUBLE_P,
        _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, ctypes.POINTER(ctypes.c_longlong)]
    library = HardwareLibrary(built.path, handle, controller, plant, precision, built.compiled)
    _LIBRARIES[key] = library
    return library


def driver_settings(hw: HardwareSettings, sample_time: float) -> np.ndarray:
    """The driver's ``hw`` vector (see N_HW) from the [hardware] settings."""
    phi = math.exp(-sample_time / hw.gyro_bias_time)
    return np.array([
        1.0 if hw.computation_delay else 0.0, float(hw.encoder_counts),
        1.0 if hw.joint_rate == "encoder" else 0.0, *np.asarray(hw.gyro_bias, dtype=float),
        hw.gyro_noise_density / math.sqrt(sample_time), phi,
        hw.gyro_bias_instability * math.sqrt(1.0 - phi * phi), sample_time])


def simulate_hardware(controller: str, motion, duration: float, config: Config | None = None, *,
                      step: float | None = None, log_every: int | None = None,
                      plant: str | None = None, hardware: HardwareSettings | None = None,
                      progress: Callable[[float, float], None] | None = None,
                      q0=None) -> Result:
    """Fly the embedded C ``controller`` through the [hardware] sensors and motor.

    Parameters
    ----------
    controller : "afsmc", "pid" or "smc"; its parameters come from ``config``.
    motion : as for ``simulate.simulate``: ``rates(t) -> (w, dw)`` in B [rad/s, rad/s^2].
    duration : simulated time [s].
    config : gimbal, controller, [simulation] (step, plant, torque limit, friction
        smoothing) and [hardware] settings; None: the defaults (every item off).
    step, log_every, plant : override the config's [simulation] values.
    hardware : override the config's [hardware] settings.
    progress : ``progress(simulated_s, total_s)`` after each chunk.
    q0 : initial angles [rad]; default as in ``simulate``: the camera on its target.

    Returns
    -------
    Result
        As ``simulate``'s, with e = q - q_ref against the true reference, ``tau`` the
        torque the motors apply, ``states`` the controller's logged state
        ("q_ref_controller" (n, 3) [rad], and "sigma", "f" (n, 3, 3) or "integral"),
        ``extras`` "ddq_ref", "tau_command" (n, 3) [N m] and the per-step torque statistics.
    """
    if controller not in CONTROLLERS:
        raise UserError(f"unknown controller {controller!r}; choose from {', '.join(CONTROLLERS)}")
    config = config if config is not None else Config()
    hw = hardware if hardware is not None else config.hardware
    sim = config.simulation
    step = step if step is not None else sim.step
    log_every = int(log_every if log_every is not None else sim.log_every)
    plant = plant or sim.plant
    if not (np.isfinite(step) and step > 0):
        raise UserError(f"step must be a positive number of seconds, got {step}")
    if not (np.isfinite(duration) and duration > 0):
        raise UserError(f"duration must be a positive number of seconds, got {duration}")
    if log_every < 1:
        raise UserError(f"log_every must be a positive integer, got {log_every}")
    end_time = getattr(motion, "end_time", None)
    if end_time is not None and duration > end_time + 1e-9:
        raise UserError(f"duration {duration} s is longer than the motion ({end_time:g} s)")
    n_steps = int(round(duration / step))
    if n_steps < 1:
        raise UserError(f"duration {duration} s is shorter than one step ({step} s)")
    # The closed loop's arithmetic, but 0 is a sample every step (the embedded laws are
    # sampled), and a period longer than the run is flown (its one sample at t = 0).
    sample_every = sample_steps("hardware.sample_rate", hw.sample_rate, step, zero="every step")
    sample_time = sample_every * step

    library = build(controller, plant, hw.precision, getattr(progress, "note", None))
    gimbal = config.gimbal
    limit = np.asarray(sim.torque_limit, dtype=float)
    p = np.concatenate([gimbal.inertia, gimbal.viscous, gimbal.coulomb,
                        [float(sim.friction_smoothing), 2 * math.pi * hw.motor_bandwidth]])
    law_params = getattr(config, controller)
    values = embedded.parameter_values(controller, law_params, sample_time, limit)
    ctrl_values = np.concatenate([np.ravel(v) for v in values.values()])
    hw_vector = driver_settings(hw, sample_time)
    rng = np.random.default_rng(hw.seed)
    bias_walk0 = hw.gyro_bias_instability * rng.standard_normal(3)
    context = ctypes.create_string_buffer(int(library.handle.isp_hw_context_size()))
    library.handle.isp_hw_init(context, np.ascontiguousarray(ctrl_values), bias_walk0)

    q0 = initial_reference(motion) if q0 is None else np.asarray(q0, dtype=float)
    # The plant starts as `simulate` starts it ([simulation] start): on the reference,
    # its rates too, or at rest.
    x = np.concatenate([q0, initial_rates(motion, q0, sim.start), q0])
    n_logged_state = sum(_field_size(f) for f in logged_state_fields(controller))
    width = NX + 6 + n_logged_state
    chunk = max(log_every, CHUNK_STEPS // log_every * log_every)
    x_logs, y_logs, m_logs, stat_logs = [], [], [], []
    tau_prev = np.full(3, np.nan)
    done = 0
    while done < n_steps:
        n = min(chunk, n_steps - done)
        times = (done + 0.5 * np.arange(2 * n + 1)) * step
        w, dw = motion.rates(times)
        grid = np.ascontiguousarray(np.hstack([w, dw]), dtype=np.float64)
        if not np.all(np.isfinite(grid)):
            raise UserError("the base motion has non-finite rates")
        first = -(-done // sample_every)              # first sample index at or after done
        last = -(-(done + n) // sample_every)          # first sample index at or after done + n
        draws = np.ascontiguousarray(rng.standard_normal((max(last - first, 1), N_DRAWS)))
        n_log_max = n // log_every + 2
        x_log = np.empty((n_log_max, width))
        y_log = np.empty((n_log_max, NY))
        stats = np.empty((n_log_max, N_STATS))
        n_logged = ctypes.c_longlong(0)
        bad = library.handle.isp_hw_run(
            context, x, grid, step, p, hw_vector, n, log_every, done, sample_every, draws,
            x_log, y_log, stats, tau_prev, ctypes.byref(n_logged))
        count = n_logged.value
        x_logs.append(x_log[:count])
        y_logs.append(y_log[:count])
        stat_logs.append(stats[:count])
        m_logs.append(grid[0:2 * n:2][(np.arange(n) + done) % log_every == 0])
        if bad >= 0:
            t_bad = (done + bad + 1) * step
            raise SimulationDiverged(
                f"the embedded {controller} controller in the loop diverged at t = {t_bad:.6g} s "
                f"(sampled at {1.0 / sample_time:g} Hz): for this loop's fast poles the sample "
                f"rate is too slow, or the delay, the motor lag or the sensor noise too much "
                f"(`isp sample-rate` finds the slowest rate that holds)")
        done += n
        if progress is not None:
            progress(done * step, n_steps * step)
    return _result(controller, np.vstack(x_logs), np.vstack(y_logs), np.vstack(m_logs),
                   np.vstack(stat_logs), step, log_every, n_logged_state, {
                       "controller": controller, "embedded": True, "plant": plant,
                       "backend": f"embedded C ({hw.precision})", "step_s": step,
                       "log_every": log_every, "duration_s": duration,
                       "sample_rate_hz": 1.0 / sample_time, "q0": q0.tolist(),
                       "motion": motion.describe() if callable(getattr(motion, "describe", None))
                       else {"name": getattr(motion, "name", "?")},
                       "hardware": {k: json_safe(v) for k, v in vars(hw).items()},
                       "controller_params": {k: json_safe(v) for k, v in vars(law_params).items()},
                       "torque_limit": json_safe(limit),
                       "versions": {"isp_codegen": __version__, "casadi": ca.__version__,
                                    "numpy": np.__version__}})


def _result(controller, x_log, y_log, m_log, stat_log, step, log_every, n_state,
            metadata) -> Result:
    q, dq, q_ref = x_log[:, :3], x_log[:, 3:6], x_log[:, 6:9]
    tau = x_log[:, NX:NX + 3]
    logged = x_log[:, NX + 3:NX + 3 + n_state]
    states, offset = {}, 0
    for field in logged_state_fields(controller):
        size = _field_size(field)
        name = "q_ref_controller" if field["name"] == "q_ref" else field["name"]
        states[name] = logged[:, offset:offset + size].reshape(len(x_log), *field["shape"])
        offset += size
    extras = {"ddq_ref": y_log[:, 3:6],
              "tau_command": x_log[:, NX + 3 + n_state:NX + 6 + n_state]}
    for k, name in enumerate(TORQUE_STAT_NAMES):
        extras[name] = stat_log[:, 3 * k:3 * k + 3]
    t = np.arange(len(x_log)) * step * log_every
    dq_ref = y_log[:, :3]
    return Result(t=t, q=q, dq=dq, q_ref=q_ref, dq_ref=dq_ref, e=q - q_ref, de=dq - dq_ref,
                  tau=tau, w=m_log[:, :3], dw=m_log[:, 3:], states=states, extras=extras,
                  metadata=metadata)

