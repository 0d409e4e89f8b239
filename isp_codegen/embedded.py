"""The embedded controllers at run time: their files, their structs, and a Python twin.

``isp derive`` writes standalone C99 for each controller into
``generated/embedded/`` (``isp_<ctrl>.h``, ``isp_<ctrl>.c``; see the module
documentation of ``derive/embedded.py`` for the discrete rules) and a manifest
of every struct field, ``embedded.json``. This module

- finds and copies those files (``isp embed``, ``make embedded``);
- packs the parameter struct from a project config (:func:`parameter_values`);
- and mirrors ``isp_<ctrl>_step`` in Python with the generated CasADi laws
  (:class:`DiscreteController`): the same law, the same reference rule, the same
  forward-Euler adaptation, evaluated in double. The tests compare the C's
  torques with it.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np

from . import model
from .errors import UserError
from .params import AfsmcParams, PidGains

CONTROLLERS = ("afsmc", "pid", "smc")
EMBEDDED_DIR = "embedded"
MANIFEST = "embedded.json"


def embedded_dir() -> Path:
    """The folder of the generated embedded C (inside the generated folder)."""
    return model.generated_dir() / EMBEDDED_DIR


def source_files(controller: str) -> list[Path]:
    """``isp_<ctrl>.h`` and ``isp_<ctrl>.c`` of one controller."""
    _check_controller(controller)
    folder = embedded_dir()
    files = [folder / f"isp_{controller}.h", folder / f"isp_{controller}.c"]
    for path in files:
        if not path.exists():
            raise UserError(f"{path} is missing: run `make derive` to generate it")
    return files


@lru_cache(maxsize=4)
def _manifest(folder: Path) -> dict:
    path = folder / MANIFEST
    if not path.exists():
        raise UserError(f"{path} is missing: run `make derive` to generate it")
    return json.loads(path.read_text())


def manifest(controller: str) -> dict:
    """The manifest entry of one controller: ``params`` and ``state``, lists of fields
    ``{"name", "shape", "ctype", "unit", "doc", ["default"]}`` in declaration order."""
    _check_controller(controller)
    return _manifest(embedded_dir())["controllers"][controller]


def copy_sources(controller: str, out_dir: Path) -> list[Path]:
    """Copy one controller's .h and .c into ``out_dir`` (created if its parent exists).

    Each file is written under a temporary name and moved into place, so a failure
    never leaves a half-written file.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"{out_dir}: --out must be a folder, and this is a file")
    if not out_dir.parent.exists():
        raise UserError(f"{out_dir}: folder {out_dir.parent} does not exist")
    sources = source_files(controller)
    out_dir.mkdir(exist_ok=True)
    written = []
    for source in sources:
        fd, tmp = tempfile.mkstemp(dir=out_dir, prefix=f".{source.name}.")
        os.close(fd)
        try:
            shutil.copyfile(source, tmp)
            os.replace(tmp, out_dir / source.name)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        written.append(out_dir / source.name)
    return written


def _check_controller(controller: str) -> None:
    if controller not in CONTROLLERS:
        raise UserError(f"unknown controller {controller!r}; choose from {', '.join(CONTROLLERS)}")


# --- Parameters -------------------------------------------------------------------------

#: C field -> attribute of the project's parameter dataclass, where the names differ.
_PARAM_SOURCES = {"leak": "sigma_leak"}


def parameter_values(controller: str, law_params, sample_time: float,
                     torque_limit=(0.0, 0.0, 0.0), q_ref0=(0.0, 0.0, 0.0),
                     hold_initial: bool = True) -> dict[str, np.ndarray]:
    """Every field of ``isp_<ctrl>_params`` from the project's parameters.

    Parameters
    ----------
    controller : "afsmc", "pid" or "smc".
    law_params : AfsmcParams (afsmc, smc) or PidGains (pid).
    sample_time : T_s [s].
    torque_limit : per axis [N m], shape (3,); inf (or 0, the board convention): none.
    q_ref0 : reference at the first call when ``hold_initial`` is False [rad], shape (3,).
    hold_initial : take the first measured angles as the reference.

    Returns
    -------
    dict
        Field name -> float array of the field's shape, in the manifest's order.
    """
    expected = PidGains if controller == "pid" else AfsmcParams
    if not isinstance(law_params, expected):
        raise TypeError(f"{controller} needs {expected.__name__}")
    extra = {"sample_time": sample_time, "torque_limit": torque_limit, "q_ref0": q_ref0,
             "hold_initial": 1.0 if hold_initial else 0.0}
    values = {}
    for field in manifest(controller)["params"]:
        name = field["name"]
        raw = extra[name] if name in extra else getattr(law_params, _PARAM_SOURCES.get(name, name))
        value = np.asarray(raw, dtype=float).reshape(field["shape"])
        values[name] = value
    return values


# --- The Python twin ---------------------------------------------------------------------

def wrap_angle(x: np.ndarray) -> np.ndarray:
    """Into [-pi, pi] as the C's ``wrap``: an angle already there is unchanged, bit for bit."""
    x = np.array(x, dtype=float)
    out = x - 2 * np.pi * np.floor(x / (2 * np.pi) + 0.5)
    return np.where((x > np.pi) | (x < -np.pi), out, x)


class DiscreteController:
    """``isp_<ctrl>_step`` in Python: the generated CasADi law and the C's discrete rules.

    The reference and the adaptive states are advanced in NumPy in the C's order
    of operations (CasADi would simplify the compensated sum away); the law and
    the line-of-sight rates are the generated CasADi functions, each called with
    one packed vector per sample (the parameters folded in as constants), which
    is what keeps a Python loop over samples affordable.

    Parameters
    ----------
    controller : "afsmc", "pid" or "smc".
    law_params : AfsmcParams or PidGains.
    sample_time : T_s [s].
    torque_limit, q_ref0, hold_initial : as in :func:`parameter_values`.
    """

    def __init__(self, controller: str, law_params, sample_time: float,
                 torque_limit=(0.0, 0.0, 0.0), q_ref0=(0.0, 0.0, 0.0), hold_initial: bool = True):
        _check_controller(controller)
        self.controller = controller
        self.values = parameter_values(controller, law_params, sample_time, torque_limit,
                                       q_ref0, hold_initial)
        self.sample_time = float(sample_time)
        if controller == "pid":
            constants = {k: getattr(law_params, k) for k in ("kp", "ki", "kd")}
            self.rates = {"dintegral": "integral"}
            sizes = {"integral": 3}
        else:
            constants = {"c": law_params.c, "a": law_params.a, "gamma": law_params.gamma.ravel(),
                         "eta": law_params.eta, "leak": law_params.sigma_leak,
                         "breakpoints": law_params.breakpoints.ravel(),
                         "outputs": law_params.outputs.ravel()}
            self.rates = {"dsigma": "sigma", "df": "f"}
            sizes = {"sigma": 3, "f": 9}
        self._state_sizes = sizes
        self._ref, self._law = _twin_functions(controller, constants, sizes)
        self.reset()

    def reset(self) -> None:
        """``isp_<ctrl>_init``."""
        v = self.values
        self.q_ref = v["q_ref0"].copy()
        self.q_ref_carry = np.zeros(3)
        self.dq_ref = np.zeros(3)
        self.started = False
        self.s = np.full(3, np.nan)  # the sliding variable at the last sample (sliding laws)
        if self.controller == "pid":
            self.states = {"integral": np.zeros(3)}
        else:
            self.states = {"sigma": v["sigma0"].copy(), "f": v["f0"].ravel().copy()}

    def reference_rate(self, q_ref: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The generated los_rates' dq [rad/s] at q_ref [rad], base rates w in B [rad/s]."""
        return np.array(self._ref(np.concatenate([q_ref, w]))).ravel()

    def step(self, q, dq, w) -> np.ndarray:
        """One sample: joint angles q [rad], joint rates dq [rad/s], base rates w [p, q, r]
        in B [rad/s], each shape (3,), [roll, pitch, yaw]; returns tau [N m], shape (3,)."""
        q, dq, w = (np.asarray(v, dtype=float) for v in (q, dq, w))
        T = self.sample_time
        if not self.started:
            if self.values["hold_initial"] != 0:
                self.q_ref = wrap_angle(q)
            self.started = True
        else:
            q_pred = self.q_ref + T * self.dq_ref
            dq_pred = self.reference_rate(q_pred, w)
            increment = 0.5 * T * (self.dq_ref + dq_pred)
            y = increment - self.q_ref_carry
            total = self.q_ref + y
            self.q_ref_carry = (total - self.q_ref) - y
            self.q_ref = wrap_angle(total)
        self.dq_ref = self.reference_rate(self.q_ref, w)
        e = wrap_angle(q - self.q_ref)
        de = dq - self.dq_ref
        packed = np.concatenate([e, de, *(self.states[k] for k in self._state_sizes)])
        out = np.array(self._law(packed)).ravel()
        tau = out[:3]
        offset = 3
        for state in self.rates.values():
            n = self._state_sizes[state]
            self.states[state] = self.states[state] + T * out[offset:offset + n]
            offset += n
        if self.controller != "pid":
            self.s = out[offset:offset + 3]
        limit = self.values["torque_limit"]
        return np.where(limit > 0, np.clip(tau, -limit, limit), tau)


def _twin_functions(controller: str, constants: dict, sizes: dict):
    """(reference rate of [q_ref, w], law of [e, de, states] -> [tau, rates, s]) in CasADi."""
    import casadi as ca

    v = ca.SX.sym("q_ref_w", 6)
    los = model.load("los_rates")
    ref = ca.Function("reference_rate", [v], [los(q=v[:3], w=v[3:], dw=ca.DM.zeros(3))["dq"]])
    law = model.load("pid_law" if controller == "pid" else f"{controller}_law")
    n_states = sum(sizes.values())
    x = ca.SX.sym("e_de_states", 6 + n_states)
    inputs = {"e": x[:3], "de": x[3:6]}
    offset = 6
    for name, n in sizes.items():
        inputs[name] = x[offset:offset + n]
        offset += n
    inputs.update({k: ca.DM(np.asarray(val, dtype=float)) for k, val in constants.items()})
    out = law(**inputs)
    rates = [out["dintegral"]] if controller == "pid" else [out["dsigma"], out["df"], out["s"]]
    return ref, ca.Function("law", [x], [ca.vertcat(out["tau"], *rates)])
