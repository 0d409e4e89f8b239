"""The embedded controllers at run time: their files, their structs, and a Python twin.

Every gimbal has its own standalone C99 of each controller (``isp_<ctrl>.h``,
``isp_<ctrl>.c``; see ``derive/embedded.py`` for the discrete rules) and a
manifest of every struct field, ``embedded.json``: its n joints (every per-joint
field has n entries, in state order; the header names them,
``ISP_<CTRL>_JOINT_<NAME>``), its own line-of-sight rates and its default gains
(``GimbalModel.law_defaults()``). Where they are:

- a preset (``isp gimbals``, the paper's too): ``generated/gimbals/<preset>/embedded/``,
  written by ``make derive`` and checked for freshness with the rest;
- a gimbal file: the cache, beside its derived functions
  (``<cache>/gimbals/<key>/embedded-<defaults>/``), derived with SymPy the first
  time it is asked for (as ``model.load(NAME, gimbal=PATH)`` derives the functions);
- ``generated/embedded/``: the paper's files from the paper's own derivation,
  kept as they always were; the tests hold the ``paper`` preset's files to them.

The API (``gimbal``: a GimbalModel, a preset's name or a gimbal file; None: the
``paper`` preset; ``controller``: "afsmc", "pid" or "smc")

- :func:`source_files` ``(controller, gimbal=None) -> [.h, .c]``: the files to compile;
- :func:`manifest` ``(controller, gimbal=None) -> {"params": [...], "state": [...], ...}``:
  every field ``{"name", "shape", "ctype", "unit", "doc", ["default"]}`` in declaration
  order, shapes (n,), (n, n), (n, 7), (n, 5), (n, 3), (n, 2) or () for that gimbal;
- :func:`parameter_values` ``(controller, law_params, sample_time, torque_limit=None,
  q_ref0=None, hold_initial=True, gimbal=None, filter_hz=0, notch=None) -> {field:
  array}``: the parameter struct packed from the project's parameters (sized for the
  gimbal's joints); ``notch``: the controller's notch on its torque command
  (:func:`notch_settings` reads it from [hardware]; :mod:`.filters` its transfer function);
- :func:`copy_sources` ``(controller, out_dir, gimbal=None, config=None)``: what
  ``isp embed`` writes, the defaults of ``default_params`` the config's when given;
- :class:`DiscreteController` ``(controller, law_params, sample_time, ..., gimbal=None)``:
  ``isp_<ctrl>_step`` mirrored in Python with the closed loop's CasADi law and the
  gimbal's generated ``los_rates`` (the same reference rule and forward-Euler
  adaptation, in double). The tests compare the C's torques with it.
"""
from __future__ import annotations

import hashlib
import json
import os
import textwrap
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import model
from ..controllers import CONTROLLERS, controller_info
from ..errors import UserError
from ..files import ensure_folder, write_text_atomic
from ..gimbal.gimbal_file import c_comment_safe
from ..gimbal.gimbal_functions import derived_folder, tell
from ..gimbal.gimbal_model import GimbalModel, gimbal_model
from ..params import AfsmcParams, PidGains
from .filters import notch_coefficients, twin_step

if TYPE_CHECKING:
    from ..config import Config

EMBEDDED_DIR = "embedded"
MANIFEST = "embedded.json"
#: The law fields of each controller's parameter struct (the others: sample_time,
#: torque_limit, q_ref0, hold_initial).
LAW_FIELDS = {
    "afsmc": ("c", "a", "gamma", "eta", "leak", "breakpoints", "outputs", "f0", "sigma0",
              "f_leak", "e_mod", "f_bound", "sigma_max"),
    "smc": ("c", "a", "gamma", "eta", "leak", "outputs", "f0", "sigma0",
            "f_leak", "e_mod", "f_bound", "sigma_max"),
    "pid": ("kp", "ki", "kd"),
}
#: The controller's own filter (first-order, backward Euler over T_s; 0: off) and its
#: state: PID's on de, the sliding laws' on s = de + c e.
FILTER_FIELDS = {"afsmc": "s_filter", "smc": "s_filter", "pid": "derivative_filter"}
FILTER_STATES = {"s_filter": "s_filtered", "derivative_filter": "de_filtered"}
#: C field -> attribute of the project's parameter dataclass, where the names differ.
_PARAM_SOURCES = {"leak": "sigma_leak"}
#: The controller's notch on its torque command (``filters``): its fields in the C's
#: parameter struct, each per joint, and the [hardware] keys they are filled from.
NOTCH_FIELDS = ("notch_frequency", "notch_width", "notch_depth")
NOTCH_KEYS = ("controller_notch_frequency", "controller_notch_width", "controller_notch_depth")
#: Its state in the C's state struct: the coefficients init() computes and the memory.
NOTCH_STATES = ("notch_b", "notch_a", "notch_z")
#: Off: no notch (the width and the depth are then not read).
NOTCH_OFF = (0.0, 0.5, 0.1)


def embedded_dir() -> Path:
    """``generated/embedded/``: the paper's files from the paper's own derivation."""
    return model.generated_dir() / EMBEDDED_DIR


def embedded_folder(gimbal: GimbalModel | str | os.PathLike[str] | None = None) -> Path:
    """The folder of a gimbal's embedded files (a gimbal file's: derived on first use)."""
    m = gimbal_model(gimbal)
    if m.is_preset:
        from ..gimbal.gimbal_functions import preset_folder
        return preset_folder(str(m.spec)) / EMBEDDED_DIR
    return _derived_into_cache(m)


def source_files(controller: str,
                 gimbal: GimbalModel | str | os.PathLike[str] | None = None) -> list[Path]:
    """``isp_<ctrl>.h`` and ``isp_<ctrl>.c`` of one controller for ``gimbal`` (None: paper)."""
    _check_controller(controller)
    folder = embedded_folder(gimbal)
    files = [folder / f"isp_{controller}.h", folder / f"isp_{controller}.c"]
    for path in files:
        if not path.exists():
            raise UserError(f"{path} is missing: run `make derive` to generate it")
    return files


@lru_cache(maxsize=16)
def _manifest(folder: Path) -> dict:
    path = folder / MANIFEST
    if not path.exists():
        raise UserError(f"{path} is missing: run `make derive` to generate it")
    return json.loads(path.read_text())


def manifest(controller: str, gimbal: GimbalModel | str | os.PathLike[str] | None = None) -> dict:
    """The manifest entry of one controller for ``gimbal`` (None: the paper preset):
    ``params`` and ``state``, lists of fields ``{"name", "shape", "ctype", "unit", "doc",
    ["default"]}`` in declaration order, per-joint shapes for the gimbal's n joints."""
    _check_controller(controller)
    return _manifest(embedded_folder(gimbal))["controllers"][controller]


def _check_controller(controller: str) -> None:
    if controller not in CONTROLLERS:
        raise UserError(f"unknown controller {controller!r}; choose from {', '.join(CONTROLLERS)}")


# --- A gimbal file's files, derived on first use ----------------------------------------

def law_values(controller: str, law_params) -> dict[str, np.ndarray]:
    """The law fields of ``isp_<ctrl>_params`` (:data:`LAW_FIELDS`) from the project's
    parameters (AfsmcParams, SmcParams or PidGains), as float arrays."""
    expected = AfsmcParams if controller_info(controller).sliding else PidGains
    if not isinstance(law_params, expected):
        raise TypeError(f"{controller} needs {expected.__name__}")
    return {name: np.asarray(getattr(law_params, _PARAM_SOURCES.get(name, name)), dtype=float)
            for name in LAW_FIELDS[controller]}


def law_defaults_fields(gimbal: GimbalModel) -> dict[str, dict[str, Any]]:
    """The gimbal's default law fields of each controller, as nested lists (what the
    derivation of its embedded files takes: ``GimbalModel.law_defaults()``)."""
    defaults = gimbal.law_defaults()
    return {c: {name: value.tolist() for name, value in law_values(c, defaults[c]).items()}
            for c in CONTROLLERS}


def _cache_folder(gimbal: GimbalModel) -> Path:
    from ..gimbal.gimbal_functions import cache_folder

    defaults = json.dumps(law_defaults_fields(gimbal), sort_keys=True).encode()
    # The defaults follow the run time's gain rule, which the functions' key does not
    # cover: a new rule writes a new folder.
    return cache_folder(gimbal.description) / f"{EMBEDDED_DIR}-{hashlib.sha256(defaults).hexdigest()[:12]}"


def _derived_into_cache(gimbal: GimbalModel) -> Path:
    """The cached folder of a gimbal file's embedded files, derived now if it is not there.

    As ``gimbal_functions.derive_into_cache``: told once on stderr, written into a
    temporary folder renamed into place (a concurrent first use keeps whichever
    copy is renamed first).
    """
    desc = gimbal.description
    if len({name.upper() for name in gimbal.joints}) != gimbal.n:
        raise UserError(f"{desc.source}: the joints {', '.join(gimbal.joints)} differ only in "
                        f"case, and the C's macros ISP_<CTRL>_JOINT_<NAME> are upper case: "
                        f"rename one")
    gimbal.function("los_rates")  # its functions first: the default gains need them
    folder = _cache_folder(gimbal)

    def write(staging: Path) -> None:
        try:
            from ..derive.embedded import write_gimbal_embedded_files
        except ImportError as exc:  # pragma: no cover - SymPy is a dependency
            raise UserError(f"deriving a gimbal file's embedded controllers needs SymPy "
                            f"({exc}): pip install sympy==1.14.0") from None
        write_gimbal_embedded_files(
            desc.for_c(), law_defaults_fields(gimbal), staging,
            source=c_comment_safe(f"{Path(desc.source).name} (sha256 {desc.content_hash[:16]})"),
            regenerate=c_comment_safe(f"isp embed --gimbal {desc.source}"))

    return derived_folder(folder, MANIFEST, write, tell,
                          f"deriving the embedded controllers of the gimbal {desc.name!r} of "
                          f"{desc.source} (first use, a few seconds); cached in {folder}")


# --- Parameters -------------------------------------------------------------------------

def config_sample_time(config: Config) -> tuple[float, str]:
    """The sample period a config gives the board [s], and the key it comes from.

    ``[hardware] sample_rate`` when set, else ``[simulation] controller_rate`` when
    set, else ``[simulation] step`` (every step: 1e-4 s by default).
    """
    if config.hardware.sample_rate > 0:
        return 1.0 / config.hardware.sample_rate, "1 / [hardware] sample_rate"
    if config.simulation.controller_rate > 0:
        return 1.0 / config.simulation.controller_rate, "1 / [simulation] controller_rate"
    return float(config.simulation.step), "[simulation] step"


def filter_hz(controller: str, hw) -> float:
    """The embedded controller's filter corner [Hz] of ``[hardware]`` (``HardwareSettings``):
    ``derivative_filter`` for pid, ``sliding_filter`` for the sliding laws."""
    return hw.derivative_filter if controller == "pid" else hw.sliding_filter


def notch_settings(hw, n: int, sample_time: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The controller's notch of ``[hardware]`` (``HardwareSettings``) for n joints: its
    (frequency [Hz], width, depth), each shape (n,) (a number holds for every joint),
    checked against the sample period ``sample_time`` [s]: a notch at or above the
    Nyquist frequency 1 / (2 T_s) is a ``UserError`` naming the key."""
    values = []
    for key in NOTCH_KEYS:
        raw = np.asarray(getattr(hw, key), dtype=float)
        if raw.ndim == 0:
            raw = np.full(n, float(raw))
        if raw.shape != (n,):
            raise UserError(f"hardware.{key} must be a number or a list of {n} (one per joint), "
                            f"got {raw.size} values")
        values.append(raw)
    frequency, width, depth = values
    on = frequency > 0
    nyquist = 0.5 / sample_time
    if np.any(frequency[on] >= nyquist):
        raise UserError(f"hardware.controller_notch_frequency ({np.max(frequency):g} Hz) must be "
                        f"below the Nyquist frequency of the controller's {1 / sample_time:g} Hz "
                        f"sample rate ({nyquist:g} Hz)")
    return frequency, width, depth


def parameter_values(controller: str, law_params, sample_time: float,
                     torque_limit=None, q_ref0=None, hold_initial: bool = True,
                     gimbal: GimbalModel | str | os.PathLike[str] | None = None,
                     filter_hz: float = 0.0, notch=None) -> dict[str, np.ndarray]:
    """Every field of ``isp_<ctrl>_params`` for ``gimbal`` from the project's parameters.

    Parameters
    ----------
    controller : "afsmc", "pid" or "smc".
    law_params : AfsmcParams (afsmc, smc) or PidGains (pid), sized for the gimbal's
        n joints (``load_config(path, gimbal=model)`` gives them).
    sample_time : T_s [s].
    torque_limit : per joint [N m], shape (n,); inf (or 0, the board convention): none;
        None: no limit.
    q_ref0 : reference at the first call when ``hold_initial`` is False [rad], shape (n,);
        None: zeros.
    hold_initial : take the first measured angles as the reference.
    gimbal : GimbalModel, a preset's name or a gimbal file; None: the paper preset.
    filter_hz : the controller's filter on every joint [Hz] (:data:`FILTER_FIELDS`: PID's
        on de, the sliding laws' on s); 0: none.
    notch : the controller's notch on its torque command, (frequency [Hz], width,
        depth), each a number for every joint or shape (n,) (:mod:`.filters`; frequency
        0: none on that joint); None: none.

    Returns
    -------
    dict
        Field name -> float array of the field's shape, in the manifest's order.

    Raises
    ------
    TypeError
        Parameters of the wrong controller.
    ValueError
        A value whose size is not the field's (parameters of another gimbal).
    """
    law = law_values(controller, law_params)
    fields = manifest(controller, gimbal)["params"]
    n = next(f["shape"][0] for f in fields if f["name"] == "torque_limit")
    extra = {"sample_time": sample_time,
             "torque_limit": np.zeros(n) if torque_limit is None else torque_limit,
             "q_ref0": np.zeros(n) if q_ref0 is None else q_ref0,
             "hold_initial": 1.0 if hold_initial else 0.0,
             FILTER_FIELDS[controller]: np.full(n, float(filter_hz))}
    for name, value in zip(NOTCH_FIELDS, NOTCH_OFF if notch is None else notch):
        extra[name] = np.broadcast_to(np.asarray(value, dtype=float), (n,))
    values = {}
    for field in fields:
        name = field["name"]
        raw = np.asarray(extra[name] if name in extra else law[name], dtype=float)
        if raw.size != int(np.prod(field["shape"])):
            raise ValueError(f"{controller} parameter {name}: {raw.size} values for the "
                             f"{n} joints' shape {tuple(field['shape'])}")
        values[name] = raw.reshape(field["shape"])
    return values


def _default_lines(fields: list[dict], values: dict[str, np.ndarray], note: str) -> list[str]:
    """The body of ``isp_<ctrl>_default_params`` for these values, formatted as
    ``derive/embedded.default_lines`` formats it (a test holds the two to the byte)."""
    text = textwrap.wrap(f"Defaults: {c_comment_safe(note)}.", 88)
    lines = [f"  /* {text[0]}", *(f"   * {line}" for line in text[1:])]
    lines[-1] += " */"
    for field in fields:
        name, shape = field["name"], tuple(field["shape"])
        flat = np.asarray(values[name], dtype=float).ravel()
        if name == "torque_limit":  # the board's "no limit" is 0
            flat = np.where(np.isfinite(flat), flat, 0.0)
        if not shape:
            lines.append(f"  p->{name} = {int(flat[0])!r};" if field["ctype"] == "int"
                         else f"  p->{name} = ISP_R({float(flat[0])!r});")
            continue
        for k, value in enumerate(flat):
            index = f"[{k}]" if len(shape) == 1 else f"[{k // shape[1]}][{k % shape[1]}]"
            lines.append(f"  p->{name}{index} = ISP_R({float(value)!r});")
    return lines


def with_defaults(text: str, controller: str, fields: list[dict],
                  values: dict[str, np.ndarray], note: str) -> str:
    """``isp_<ctrl>.c``'s text with the body of ``default_params`` written for ``values``."""
    opening = f"void isp_{controller}_default_params(isp_{controller}_params *p) {{\n"
    start = text.index(opening) + len(opening)
    end = text.index("\n}\n", start)
    return text[:start] + "\n".join(_default_lines(fields, values, note)) + text[end:]


def copy_sources(controller: str, out_dir: Path,
                 gimbal: GimbalModel | str | os.PathLike[str] | None = None,
                 config: Config | None = None, config_source: str = "the config") -> list[Path]:
    """Write one controller's .h and .c for ``gimbal`` into ``out_dir`` (created if its
    parent exists).

    Without ``config`` the files are the gimbal's generated ones, byte for byte. With
    it, ``default_params`` fills the config's values instead (its ``[<controller>]``
    gains for the gimbal's joints, the sample period of :func:`config_sample_time`, its
    ``[simulation] torque_limit``); ``config_source`` names it in the file's comment.

    Each file is written under a temporary name and moved into place, so a failure
    never leaves a half-written file.
    """
    check_out_dir(out_dir)
    m = gimbal_model(gimbal)
    sources = source_files(controller, m)
    texts = {path.name: path.read_text() for path in sources}
    if config is not None:
        sample_time, origin = config_sample_time(config)
        fields = manifest(controller, m)["params"]
        notch = notch_settings(config.hardware, m.n, sample_time)
        values = parameter_values(controller, getattr(config, controller), sample_time,
                                  config.simulation.torque_limit, gimbal=m,
                                  filter_hz=filter_hz(controller, config.hardware), notch=notch)
        c_name = f"isp_{controller}.c"
        texts[c_name] = with_defaults(
            texts[c_name], controller, fields, values,
            f"{config_source}: [{controller}] for the gimbal {m.name!r}, T_s = {sample_time:g} s "
            f"({origin}), [simulation] torque_limit (0: none), [hardware]'s filters and "
            f"controller notch, hold_initial = 1")
    return write_sources(texts, out_dir)


def check_out_dir(out_dir: Path) -> None:
    """``isp embed --out``: a folder, or one to create in an existing folder."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"{out_dir}: --out must be a folder, and this is a file")
    if not out_dir.parent.exists():
        raise UserError(f"{out_dir}: folder {out_dir.parent} does not exist")


def write_sources(texts: dict[str, str], out_dir: Path) -> list[Path]:
    """Write each file name -> text into ``out_dir`` (created), each through the one
    atomic writer (:func:`files.atomic_write`): whole or not at all, the umask's mode."""
    out_dir = Path(out_dir)
    ensure_folder(out_dir)
    return [write_text_atomic(out_dir / name, text) for name, text in texts.items()]


# --- The Python twin ---------------------------------------------------------------------

def wrap_angle(x: np.ndarray) -> np.ndarray:
    """Into [-pi, pi] as the C's ``wrap``: an angle already there is unchanged, bit for bit."""
    x = np.array(x, dtype=float)
    out = x - 2 * np.pi * np.floor(x / (2 * np.pi) + 0.5)
    return np.where((x > np.pi) | (x < -np.pi), out, x)


class DiscreteController:
    """``isp_<ctrl>_step`` in Python: the closed loop's CasADi law and the C's discrete rules.

    The reference and the adaptive states are advanced in NumPy in the C's order
    of operations (CasADi would simplify the compensated sum away); the law (the
    generated three-axis law, a two-joint gimbal's on its first rows, the last idle,
    as the closed loop flies it) and the line-of-sight rates (the gimbal's generated
    ``los_rates``) are CasADi functions, each called with one packed vector per
    sample (the parameters folded in as constants), which is what keeps a Python
    loop over samples affordable.

    Parameters
    ----------
    controller : "afsmc", "pid" or "smc".
    law_params : AfsmcParams or PidGains, sized for the gimbal's joints.
    sample_time : T_s [s].
    torque_limit, q_ref0, hold_initial, gimbal : as in :func:`parameter_values`.
    """

    def __init__(self, controller: str, law_params, sample_time: float,
                 torque_limit=None, q_ref0=None, hold_initial: bool = True,
                 gimbal: GimbalModel | str | os.PathLike[str] | None = None,
                 filter_hz: float = 0.0, notch=None):
        _check_controller(controller)
        self.gimbal = gimbal_model(gimbal)
        self.n = n = self.gimbal.n
        self.controller = controller
        self.values = parameter_values(controller, law_params, sample_time, torque_limit,
                                       q_ref0, hold_initial, self.gimbal, filter_hz, notch)
        self.filter_hz = self.values[FILTER_FIELDS[controller]]
        # The notch's biquad per joint (None: off there), as init() computes it.
        self.notch = [None if f <= 0 else notch_coefficients(f, z, d, 1.0 / sample_time)
                      for f, z, d in zip(*(self.values[name] for name in NOTCH_FIELDS))]
        self.c = np.asarray(getattr(law_params, "c", np.zeros(n)), dtype=float)
        self.sample_time = float(sample_time)
        # The law's inputs have the C's field names; sigma0 only starts its state (f0
        # starts f and is where f leaks to).
        constants = {k: v for k, v in law_values(controller, law_params).items()
                     if k != "sigma0"}
        info = controller_info(controller)
        if info.sliding:
            constants.setdefault("breakpoints", np.asarray(law_params.breakpoints, float))
        self.rates = {f"d{name}": name for name, _ in info.states}
        sizes = {name: n if shape == "n" else n * n for name, shape in info.states}
        self._state_sizes = sizes
        self._ref, self._law = _twin_functions(controller, constants, sizes, self.gimbal)
        self.reset()

    def reset(self) -> None:
        """``isp_<ctrl>_init``."""
        v = self.values
        self.q_ref = v["q_ref0"].copy()
        self.q_ref_carry = np.zeros(self.n)
        self.dq_ref = np.zeros(self.n)
        self.started = False
        self.s = np.full(self.n, np.nan)  # the sliding variable at the last sample (sliding laws)
        self.filtered = np.zeros(self.n)  # the controller's filter's state (de or s)
        self.notch_z = np.zeros((self.n, 2))  # the notch's memory (transposed direct form II)
        if controller_info(self.controller).sliding:
            self.states = {"sigma": v["sigma0"].copy(), "f": v["f0"].ravel().copy()}
        else:
            self.states = {"integral": np.zeros(self.n)}

    def reference_rate(self, q_ref: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The gimbal's los_rates dq [rad/s] at q_ref (n,) [rad], base rates w in B [rad/s]."""
        return np.array(self._ref(np.concatenate([q_ref, w]))).ravel()

    def step(self, q, dq, w) -> np.ndarray:
        """One sample: joint angles q [rad], joint rates dq [rad/s], each shape (n,) in state
        order, base rates w [p, q, r] in B [rad/s], shape (3,); returns tau [N m], shape (n,)."""
        q, dq, w = (np.asarray(v, dtype=float) for v in (q, dq, w))
        T = self.sample_time
        first = not self.started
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
        on = self.filter_hz > 0
        if on.any():  # the C's filter (derive/embedded._filter_lines), joint by joint
            sliding = controller_info(self.controller).sliding
            x = de + self.c * e if sliding else de
            wt = 2 * np.pi * self.filter_hz * T
            updated = x if first else self.filtered + wt / (1 + wt) * (x - self.filtered)
            self.filtered = np.where(on, updated, self.filtered)
            de = np.where(on, self.filtered - self.c * e if sliding else self.filtered, de)
        packed = np.concatenate([e, de, *(self.states[k] for k in self._state_sizes)])
        out = np.array(self._law(packed)).ravel()
        n = self.n
        tau = out[:n]
        offset = n
        for state in self.rates.values():
            size = self._state_sizes[state]
            self.states[state] = self.states[state] + T * out[offset:offset + size]
            offset += size
        if controller_info(self.controller).sliding:
            self.s = out[offset:offset + n]
        tau = twin_step(tau, self.notch_z, self.notch, first)  # the C's notch
        limit = self.values["torque_limit"]
        return np.where(limit > 0, np.clip(tau, -limit, limit), tau)


def _twin_functions(controller: str, constants: dict, sizes: dict, gimbal: GimbalModel):
    """(reference rate of [q_ref, w], law of [e, de, states] -> [tau, rates, s]) in CasADi."""
    import casadi as ca

    from ..loop.closed_loop import law_on_joints

    n = gimbal.n
    v = ca.SX.sym("q_ref_w", n + 3)
    los = gimbal.function("los_rates")
    ref = ca.Function("reference_rate", [v], [los(q=v[:n], w=v[n:], dw=ca.DM.zeros(3))["dq"]])
    law = model.load(controller_info(controller).law)
    x = ca.SX.sym("e_de_states", 2 * n + sum(sizes.values()))
    inputs = {"e": x[:n], "de": x[n:2 * n]}
    offset = 2 * n
    for name, size in sizes.items():
        inputs[name] = x[offset:offset + size]
        offset += size
    inputs.update({k: ca.DM(np.asarray(val, dtype=float).ravel()) for k, val in constants.items()})
    out = law_on_joints(law, inputs, n)
    rates = ["dsigma", "df", "s"] if controller_info(controller).sliding else ["dintegral"]
    return ref, ca.Function("law", [x], [ca.vertcat(out["tau"], *(out[r] for r in rates))])
