"""The TOML configuration file: gimbal, controllers, simulation, base motions, metrics.

Every key is optional; what is left out takes the paper's value (Tables 2 and 3,
see :mod:`isp_codegen.params`) or the documented default of the section.
``isp config`` prints the whole file with every default, to start from.

Sections: [gimbal] (the paper preset's bodies, ``params.Gimbal``), [simulation],
[pid], [afsmc], [smc] (``params``), [motion.sine], [motion.boat], [metrics],
[hardware], [health]. Each field is declared with ``settings.setting``: its unit,
description and limit beside it, from which the checks below, the notes of ``isp
config`` and the reference (``isp config --reference``, docs/configuration.md) are
made. Vectors are per axis [roll, pitch, yaw] on the paper's gimbal; on another, per
joint in its state order, from the camera inward.

A gimbal other than the paper's (``load_config(path, gimbal=...)``) sizes the
per-joint vectors and matrices of [pid], [afsmc], [smc] and
``simulation.torque_limit`` by its joints and takes their defaults from
:meth:`isp_codegen.gimbal.gimbal_model.GimbalModel.law_defaults`; its bodies are in its
file, so [gimbal] (the paper's Table 2) is then refused.

Unknown sections or keys, values of the wrong shape or type, non-finite values
and values that make no physical sense (a non-positive inertia or step, negative
friction, ...) raise :class:`~isp_codegen.errors.UserError` naming the file, the
key (``gimbal.inertia``) and the problem.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .controllers import controller_info
from .errors import UserError
from .laws import LawParams, per_joint_values
from .params import PLANTS, AfsmcParams, Gimbal, PidGains, SmcParams
from .reading import read_toml, tomllib  # noqa: F401 - callers take tomllib from here
from .settings import NON_NEGATIVE, POSITIVE, SHARE, Limit, limit_problem, setting, vector

if TYPE_CHECKING:
    from .gimbal.gimbal_model import GimbalModel


#: How the plant starts (see SimulationSettings.start).
STARTS = ("reference", "rest")
SPECTRA = ("jonswap", "pierson-moskowitz")
#: Most wave components of the boat motion: a few hundred already resolve the
#: spectrum, and each costs memory and time at every evaluated instant.
MAX_HARMONICS = 10000
#: Largest significant wave height [m] and peak period [s] accepted: beyond the
#: highest seas measured (Hs about 20 m, Tp about 25 s), where the linear wave
#: model stops meaning anything.
MAX_HS = 30.0
MAX_TP = 40.0
#: Largest lever arm of O from the boat's centre of motion on any axis [m]: beyond
#: the masts of any boat a gimbal is mounted on.
MAX_LEVER_ARM = 100.0


@dataclass(frozen=True)
class SimulationSettings:
    """Integration settings of the closed loop."""

    NOTE: ClassVar[str] = "Closed-loop integration."

    step: float = setting(1e-4, unit="s", doc="fixed integration step", limit=POSITIVE)
    duration: float = setting(60.0, unit="s", doc="simulated time", limit=POSITIVE)
    log_every: int = setting(10, doc="keep every k-th step in the results", limit=Limit(low=1))
    plant: str = setting("full", doc='"full" (derived model) or "simplified" (paper Eq. 12)',
                         limit=Limit(choices=PLANTS))
    controller_rate: float = setting(
        0.0, unit="Hz", doc="zero-order-hold sampling of the controller; 0: continuous "
                            "(smc: sampled at 1/step)", limit=Limit(low=0.0, note="0: continuous"))
    #: |tau_i| <= limit_i, per joint; TOML's ``inf``: no limit
    torque_limit: np.ndarray = setting(
        default_factory=lambda: np.full(3, np.inf), unit="N m", doc="per-axis |tau| limit; "
        "inf: none", limit=Limit(low=0.0, low_open=True, note="on every axis; inf: no limit"))
    friction_smoothing: float = setting(
        0.0, unit="rad/s", doc="> 0: Coulomb friction F tanh(dq/eps); 0: F sign(dq)",
        limit=NON_NEGATIVE)
    #: "reference": no start-up kick enters the metrics; "rest": the paper's zero
    #: initial conditions
    start: str = setting("reference", doc='"reference": on the reference, rates too (dq = '
                         'dq_ref); "rest": dq = 0 (the paper\'s zero initial conditions)',
                         limit=Limit(choices=STARTS))


#: Rates of the joints the embedded controller is fed: "ideal" the true ones,
#: "encoder" the difference of the encoder angles over the sample period, "observer" a
#: tracking observer on the encoder angles (``observer_bandwidth``).
JOINT_RATE_SOURCES = ("ideal", "encoder", "observer")
#: What the hardware loop's controller closes on: "indirect" the base gyro and the
#: encoders (the reference integrated from the base rates), "direct" a rate gyro on the
#: payload (the rate error its reading, the pointing error its integral).
STABILIZATIONS = ("indirect", "direct")
PRECISIONS = ("double", "float")
HARDWARE_PRESETS = ("small-gimbal",)


@dataclass(frozen=True)
class HardwareSettings:
    """Sensors, sample rate and motors of the hardware-in-the-loop run, each off by default.

    ``isp compare --hardware`` flies the embedded C controller (generated/embedded)
    sampled with zero-order hold against the full plant through these; the torque
    limit is [simulation]'s. ``preset = "small-gimbal"`` starts from the values of
    :data:`SMALL_GIMBAL` (documented there); the keys given beside it override them.
    With every item off the run is the embedded controller at 1/step on exact
    measurements.
    """

    NOTE: ClassVar[str] = (
        "`isp compare --hardware`: the embedded C controller, sampled, through these\n"
        "sensors and motor; each item off by default. preset = \"small-gimbal\" starts\n"
        "from typical values (the guide's \"On your board\"); keys beside it override them.")

    preset: str = setting("", doc='"" or "small-gimbal"',
                          limit=Limit(choices=("",) + HARDWARE_PRESETS))
    #: its period must be a whole number of steps
    sample_rate: float = setting(0.0, unit="Hz", doc="controller sample rate, whole steps; "
                                 "0: every step", limit=Limit(low=0.0, note="0: every step"))
    computation_delay: bool = setting(False, doc="apply each torque one sample after it is "
                                      "computed")
    encoder_counts: int = setting(0, unit="counts/turn", doc="encoder resolution; 0: exact "
                                  "angles", limit=Limit(low=0.0, note="0: exact"))
    joint_rate: str = setting("ideal", doc='"ideal", "encoder" (encoder difference over the '
                              'sample) or "observer" (a tracking observer on the encoder)',
                              limit=Limit(choices=JOINT_RATE_SOURCES))
    #: the integrated angle's random walk is N sqrt(t) [rad/sqrt(s)]
    gyro_noise_density: float = setting(0.0, unit="rad/s/sqrt(Hz)", doc="white noise (angle "
                                        "random walk)", limit=Limit(low=0.0, note="0: off"))
    gyro_bias: np.ndarray = vector(0.0, 0.0, 0.0, unit="rad/s",
                                   doc="constant bias of the base gyro, in B")
    gyro_bias_instability: float = setting(
        0.0, unit="rad/s", doc="std of a Gauss-Markov bias; 0: none",
        limit=Limit(low=0.0, note="0: off"))
    gyro_bias_time: float = setting(100.0, unit="s", doc="correlation time of that bias",
                                    limit=POSITIVE)
    motor_bandwidth: float = setting(0.0, unit="Hz", doc="current loop as a first-order lag; "
                                     "0: none", limit=Limit(low=0.0, note="0: off"))
    #: -3 dB corner of a Butterworth pair (damping 1/sqrt(2)) on the gyro's true rate
    gyro_bandwidth: float = setting(0.0, unit="Hz", doc="base gyro's bandwidth (second order); "
                                    "0: ideal", limit=Limit(low=0.0, note="0: off"))
    #: -3 dB corner of a Butterworth pair before the sampler, on every gyro channel
    anti_alias_bandwidth: float = setting(0.0, unit="Hz", doc="anti-alias filter before "
                                          "sampling (second order); 0: none",
                                          limit=Limit(low=0.0, note="0: off"))
    observer_bandwidth: float = setting(100.0, unit="Hz", doc='joint_rate = "observer": the '
                                        "tracking observer's bandwidth (critically damped)",
                                        limit=POSITIVE)
    stabilization: str = setting("indirect", doc='"indirect" (base gyro and encoders) or '
                                 '"direct" (a payload rate gyro)',
                                 limit=Limit(choices=STABILIZATIONS))
    payload_gyro_bandwidth: float = setting(0.0, unit="Hz", doc="payload gyro's bandwidth "
                                            "(second order); 0: ideal",
                                            limit=Limit(low=0.0, note="0: off"))
    payload_gyro_noise_density: float = setting(0.0, unit="rad/s/sqrt(Hz)", doc="payload "
                                                "gyro's white noise (angle random walk)",
                                                limit=Limit(low=0.0, note="0: off"))
    payload_gyro_bias: np.ndarray = vector(0.0, 0.0, 0.0, unit="rad/s",
                                           doc="constant bias of the payload gyro, in the "
                                           "camera's frame")
    payload_gyro_bias_instability: float = setting(
        0.0, unit="rad/s", doc="std of the payload gyro's Gauss-Markov bias; 0: none",
        limit=Limit(low=0.0, note="0: off"))
    payload_gyro_bias_time: float = setting(100.0, unit="s", doc="correlation time of that "
                                            "bias", limit=POSITIVE)
    payload_gyro_scale_factor: np.ndarray = vector(0.0, 0.0, 0.0, unit="1",
                                                   doc="scale-factor error per axis (0.01: "
                                                   "reads 1 % high)")
    #: the gyro's axes are the camera's turned by exp([theta]x)
    payload_gyro_misalignment: np.ndarray = vector(0.0, 0.0, 0.0, unit="rad",
                                                   doc="rotation vector from the camera's "
                                                   "axes to the gyro's")
    #: the embedded controller's own filters (in its C: `isp embed` writes them too)
    derivative_filter: float = setting(0.0, unit="Hz", doc="pid: first-order low-pass on de "
                                       "before kd; 0: none", limit=Limit(low=0.0, note="0: off"))
    sliding_filter: float = setting(0.0, unit="Hz", doc="afsmc, smc: first-order low-pass on "
                                    "the sliding variable s; 0: none",
                                    limit=Limit(low=0.0, note="0: off"))
    #: the embedded controller's notch on its torque command: discrete, in its C (a
    #: biquad, bilinear and prewarped at the sample rate), not the gimbal file's drive
    #: notch (``notch_frequency`` of a joint, continuous, in the plant); a number for
    #: every joint or a list of one per joint
    controller_notch_frequency: float | np.ndarray = setting(
        0.0, unit="Hz", doc="the embedded controller's notch on its torque command (discrete, in "
        "its C; not the gimbal file's drive notch), per joint (a number: every joint); below "
        "half the sample rate; 0: none",
        limit=Limit(low=0.0, note="0: off"))
    controller_notch_width: float | np.ndarray = setting(
        0.5, unit="-", doc="its damping z, per joint (-3 dB at about f (1 +- z))", limit=POSITIVE)
    controller_notch_depth: float | np.ndarray = setting(
        0.1, unit="-", doc="its gain at its frequency, per joint (0: a full notch)",
        limit=Limit(low=0.0, high=1.0, high_open=True))
    precision: str = setting("double", doc='"double" or "float": the build of the C that flies',
                             limit=Limit(choices=PRECISIONS))
    seed: int = setting(0, doc="seed of the gyro noise and bias instability", limit=NON_NEGATIVE)


#: ``[hardware] preset = "small-gimbal"``: a camera gimbal of a few hundred grams on a
#: small boat, with typical parts (datasheet values; the guide's "On your board" says more):
#:
#: - sample rate 10 kHz with one sample of computation delay: a loop run in the
#:   interrupt of a 10 kHz motor PWM, as FOC drivers of gimbal motors do, its torque
#:   written out at the next interrupt;
#: - 14-bit magnetic absolute encoders (16384 counts per turn, as the AS5048A/AS5047P
#:   common on gimbal motors); joint rates from the true rates (a motor speed
#:   observer; set joint_rate = "encoder" for the raw encoder difference);
#: - a MEMS gyro of the ICM-42688-P class: noise density 2.8 mdps/sqrt(Hz)
#:   = 4.9e-5 rad/s/sqrt(Hz); bias calibrated out at start-up, leaving the bias
#:   instability, 5 deg/h = 2.4e-5 rad/s with a 100 s correlation time;
#: - a current loop of 1 kHz bandwidth (the L/R and current-loop corners of small
#:   gimbal motors and their drivers are 0.5-2 kHz).
SMALL_GIMBAL = HardwareSettings(
    preset="small-gimbal", sample_rate=10000.0, computation_delay=True, encoder_counts=16384,
    joint_rate="ideal", gyro_noise_density=4.9e-5, gyro_bias_instability=2.4e-5,
    gyro_bias_time=100.0, motor_bandwidth=1000.0)

#: The ``[hardware]`` settings that are the embedded controller's own (its filters, its
#: notch, its build), not the board's sensors and motor: a set of sensors that stands in
#: for the config's (``isp sample-rate``'s ideal and small-gimbal) keeps them.
CONTROLLER_HARDWARE_KEYS = ("derivative_filter", "sliding_filter", "controller_notch_frequency",
                            "controller_notch_width", "controller_notch_depth", "precision")


def with_controller_of(sensors: HardwareSettings, own: HardwareSettings) -> HardwareSettings:
    """``sensors`` with ``own``'s controller settings (:data:`CONTROLLER_HARDWARE_KEYS`):
    the same firmware on another board."""
    return replace(sensors, **{key: getattr(own, key) for key in CONTROLLER_HARDWARE_KEYS})


@dataclass(frozen=True)
class SineSettings:
    """Sinusoidal base attitude: angle_i(t) = amplitude_i sin(2 pi f_i t + phase_i).

    The angles are the base's ZYX Euler angles [roll, pitch, yaw]; the body rates
    follow from them through the kinematic relation (see :mod:`isp_codegen.motion`).
    """

    NOTE: ClassVar[str] = ("`--motion sine`: angle_i = amplitude_i sin(2 pi frequency_i t + "
                           "phase_i),\nbase ZYX Euler angles [roll, pitch, yaw].")

    amplitude_deg: np.ndarray = vector(5.0, 3.0, 2.0, unit="deg")
    frequency: np.ndarray = vector(0.2, 0.15, 0.1, unit="Hz", limit=NON_NEGATIVE)
    phase_deg: np.ndarray = vector(0.0, 0.0, 0.0, unit="deg")


@dataclass(frozen=True)
class BoatSettings:
    """Synthetic sea and small-hull response (see :class:`isp_codegen.motion.BoatMotion`).

    Defaults are typical of a small craft (6-12 m) in a moderate sea (sea state 3-4),
    not measurements of any particular boat:

    - ``hs`` 1 m and ``tp`` 5 s: a moderate, fetch-limited sea; JONSWAP with the
      standard peak enhancement 3.3.
    - ``natural_period`` [roll, pitch, yaw] = [3, 2.5, 8] s: roll from the
      rule of thumb T = 0.8 B / sqrt(GM) with beam B ~ 3 m and GM ~ 0.6-0.8 m;
      pitch periods of small hulls are 2-3 s; yaw has no hydrostatic restoring
      moment, its "period" stands for the helmsman's or autopilot's
      course-keeping loop (our assumption).
    - ``damping`` [roll, pitch, yaw] = [0.15, 0.4, 0.7]: lightly damped roll
      (0.05-0.2 is the usual range for small hulls), heavily damped pitch, a
      well-damped course-keeping loop.
    - ``effective_slope`` 0.7: the hull feels a fraction of the surface wave
      slope (the effective wave slope coefficient r of the IMO weather
      criterion, about 0.7 for small craft).
    - ``heading_deg`` 45: waves from 45 deg off the bow (bow quartering seas),
      which excite all three axes; directions spread as cos^2 (ITTC).
    - ``yaw_gain`` 2.0: yaw moment per unit wave slope relative to roll and
      pitch (it scales sin(2 beta)); a free parameter, chosen so that yaw is
      under a degree rms.

    With these, roll is about 4 deg rms, pitch about 2.5 deg and yaw about
    0.8 deg (seeds 1 and 2, 20 min records).

    Heave, sway and surge of the hull's centre of motion (they reach an
    imbalanced gimbal through the specific force at O):

    - ``heave_period`` 2.5 s, ``heave_damping`` 0.3: small craft heave at 2-3 s,
      well damped; ``heave_gain`` 1: in long waves the hull rides the surface.
    - ``surge_sway_gain`` 1: the hull drifts with the surface's orbital motion
      (no horizontal restoring force); 0 with ``heave_gain`` 0 keeps the centre
      of motion still.
    - ``lever_arm`` [1, 0, -2] m: O from the centre of motion, in B (x forward,
      y starboard, z down): a gimbal on a small cabin roof, 1 m forward of and
      2 m above the centre of motion (our assumption; the roll and pitch about
      that centre swing O around it).
    """

    NOTE: ClassVar[str] = ("`--motion boat`: synthetic sea (wave spectrum, seeded random "
                           "phases)\nthrough second-order roll, pitch and yaw responses of a "
                           "small hull.\nDefaults are typical small-craft values, not "
                           "measurements.")

    hs: float = setting(1.0, unit="m", doc="significant wave height", limit=Limit(0.0, MAX_HS))
    tp: float = setting(5.0, unit="s", doc="peak period", limit=Limit(0.0, MAX_TP, low_open=True))
    spectrum: str = setting("jonswap", doc='"jonswap" or "pierson-moskowitz"',
                            limit=Limit(choices=SPECTRA))
    peak_enhancement: float = setting(3.3, unit="-", doc="JONSWAP gamma (3.3 standard)",
                                      limit=Limit(low=1.0))
    heading_deg: float = setting(45.0, unit="deg", doc="mean wave direction off the bow (0 head "
                                 "seas, 90 beam)")
    spreading: bool = setting(True, doc="cos^2 directional spreading (short-crested sea)")
    natural_period: np.ndarray = vector(3.0, 2.5, 8.0, unit="s", doc="hull natural periods "
                                        "[roll, pitch, yaw]", limit=POSITIVE)
    damping: np.ndarray = vector(0.15, 0.4, 0.7, unit="-", doc="damping ratios [roll, pitch, "
                                 "yaw]", limit=POSITIVE)
    effective_slope: float = setting(0.7, unit="-", doc="fraction of the wave slope the hull "
                                     "feels", limit=Limit(0.0, 1.0, low_open=True))
    yaw_gain: float = setting(2.0, unit="-", doc="yaw excitation per wave slope, relative to "
                              "roll and pitch", limit=NON_NEGATIVE)
    trim_deg: np.ndarray = vector(0.0, 0.0, 0.0, unit="deg", doc="mean attitude [roll, pitch, "
                                  "yaw]")
    harmonics: int = setting(100, doc="number of wave components",
                             limit=Limit(1.0, float(MAX_HARMONICS)))
    seed: int = setting(1, doc="seed of the random phases, frequencies and directions",
                        limit=NON_NEGATIVE)
    heave_period: float = setting(2.5, unit="s", doc="natural heave period",
                                  limit=Limit(0.0, MAX_TP, low_open=True))
    heave_damping: float = setting(0.3, unit="-", doc="heave damping ratio", limit=POSITIVE)
    heave_gain: float = setting(1.0, unit="-", doc="static heave per unit wave elevation",
                                limit=NON_NEGATIVE)
    surge_sway_gain: float = setting(1.0, unit="-", doc="share of the surface's orbital motion "
                                     "the hull follows", limit=NON_NEGATIVE)
    lever_arm: np.ndarray = vector(1.0, 0.0, -2.0, unit="m", doc="O from the centre of motion, "
                                   "in B (x fwd, y stbd, z down)",
                                   limit=Limit(-MAX_LEVER_ARM, MAX_LEVER_ARM))


@dataclass(frozen=True)
class MotionSettings:
    """Parameters of the base motions that have any (``csv:PATH`` has none)."""

    sine: SineSettings = field(default_factory=SineSettings)
    boat: BoatSettings = field(default_factory=BoatSettings)


@dataclass(frozen=True)
class MetricsSettings:
    """What the metrics leave out and where "high frequency" starts."""

    NOTE: ClassVar[str] = "What `isp compare` measures."

    skip: float = setting(0.0, unit="s", doc="initial transient left out of the metrics "
                          "(paper: none)", limit=NON_NEGATIVE)
    hf_cutoff: float = setting(20.0, unit="Hz", doc="torque power above this counts as "
                               "chattering", limit=POSITIVE)


#: The assumed range of a joint [deg] by the axis letter it turns about (the paper's
#: roll x, pitch y, yaw z): roll +-45 deg, pitch from 90 deg down (-90) to 45 deg up,
#: yaw (pan) a full turn. A joint about a negative axis turns the other way: its range
#: is the mirror image.
ASSUMED_RANGE_BY_AXIS_DEG = {"x": (-45.0, 45.0), "y": (-90.0, 45.0), "z": (-180.0, 180.0)}
#: The paper preset's joints and their assumed ranges [deg] (state order).
PAPER_JOINT_RANGE_DEG = {"roll": (-45.0, 45.0), "pitch": (-90.0, 45.0), "yaw": (-180.0, 180.0)}


def assumed_joint_ranges(gimbal: GimbalModel | None = None) -> dict[str, tuple[float, float]]:
    """The default ``health.joint_range_deg`` of ``gimbal`` (None: the paper's), by joint
    name in state order [deg]: each joint's :data:`ASSUMED_RANGE_BY_AXIS_DEG` entry,
    mirrored for a negative axis (an assumption, not a property of the gimbal)."""
    if gimbal is None:
        return dict(PAPER_JOINT_RANGE_DEG)
    ranges = {}
    for joint in gimbal.description.state_joints:
        low, high = ASSUMED_RANGE_BY_AXIS_DEG[joint.axis.lstrip("-")]
        ranges[joint.name] = (-high, -low) if joint.axis.startswith("-") else (low, high)
    return ranges


@dataclass(frozen=True)
class HealthSettings:
    """Thresholds of the run health check (:mod:`isp_codegen.results.health`).

    ``joint_range_deg`` maps each joint's name to its [min, max] [deg]. In the file it is
    a table keyed by joint name, ``[health.joint_range_deg]`` with ``tilt = [-90.0, 30.0]``
    (or ``joint_range_deg = {tilt = [-90.0, 30.0]}``); a joint left out keeps its
    assumed range, a name that is not one of the gimbal's joints is refused. A list of
    [min, max] rows, one per joint in state order, is read too. ``joint_range_set`` names
    the joints the file set (``isp verify`` takes those, and only those, as the ranges of
    its gimbal checks).

    The paper gives no range; the default (:func:`assumed_joint_ranges`) is an assumption
    typical of small camera gimbals: a joint about x (roll) +-45 deg, about y (pitch,
    tilt) from 90 deg down (-90) to 45 deg up, about z (yaw, pan) +-180 deg. Set your
    gimbal's.
    """

    NOTE: ClassVar[str] = (
        "What the run health check of `isp simulate` and `isp compare` calls a problem:\n"
        "each one is a warning line and an entry in the JSON (the guide's \"Run health\").")

    joint_range_deg: dict[str, tuple[float, float]] = setting(
        default_factory=lambda: dict(PAPER_JOINT_RANGE_DEG), unit="deg",
        doc="[min, max] by joint name; assumed, set your gimbal's")
    #: the joints whose range the configuration file sets (in state order)
    joint_range_set: tuple[str, ...] = ()
    #: a start-up transient is not a limit cycle; a run shorter than twice this is
    #: checked from metrics.skip on
    startup: float = setting(0.5, unit="s", doc="start-up left out of the torque checks",
                             limit=NON_NEGATIVE)
    at_limit_share: float = setting(0.01, unit="-", doc="torque at its limit longer than this "
                                    "share of the run", limit=SHARE)
    hf_share: float = setting(0.5, unit="-", doc="torque power above metrics.hf_cutoff beyond "
                              "this share ...", limit=SHARE)
    switching_rate: float = setting(100.0, unit="1/s", doc="... with more swings a second than "
                                    "this: chattering", limit=POSITIVE)
    growth_window: float = setting(0.25, unit="-", doc="last part of the run an adaptive gain's "
                                   "trend is taken over", limit=SHARE)
    growth_share: float = setting(0.05, unit="-", doc="a gain growing more than this share over "
                                  "it is still growing", limit=SHARE)
    #: an effective gain drifting out of the loop's stable region sooner than this at its
    #: present rate is a problem ("gain_drift")
    drift_horizon: float = setting(3600.0, unit="s", doc="an effective gain that would leave "
                                   "the stable region sooner than this", limit=NON_NEGATIVE)
    #: the half-step rerun of isp simulate, compare and isolation (studies.convergence)
    step_convergence: bool = setting(True, doc="rerun each run at half the step and report "
                                     "how much each figure moves (false: off, half the cost)")
    convergence_window: float = setting(10.0, unit="s", doc="the half-step rerun covers the "
                                        "first this many seconds of a longer run (0: all of it)",
                                        limit=NON_NEGATIVE)
    convergence_rtol: float = setting(0.05, unit="-", doc="a figure that moves more than this "
                                      "share when the step halves is not converged",
                                      limit=POSITIVE)


@dataclass(frozen=True)
class Config:
    """Everything a run needs besides the controller name and the motion spec."""

    gimbal: Gimbal = field(default_factory=Gimbal)
    pid: PidGains = field(default_factory=PidGains)
    afsmc: AfsmcParams = field(default_factory=AfsmcParams)
    smc: SmcParams = field(default_factory=SmcParams)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    motion: MotionSettings = field(default_factory=MotionSettings)
    metrics: MetricsSettings = field(default_factory=MetricsSettings)
    hardware: HardwareSettings = field(default_factory=HardwareSettings)
    #: The gimbal (``GimbalModel.key``) whose joints size and default the per-joint
    #: settings: the paper's unless made by ``default_config`` / ``load_config`` for one.
    defaults_for: str = "paper"
    health: HealthSettings = field(default_factory=HealthSettings)
    #: The parameters of laws written in Python that the file sets (``[<law>]``), by the
    #: law's name; a law left out flies its declared defaults (:meth:`params_of`).
    laws: dict[str, LawParams] = field(default_factory=dict)

    @property
    def n_joints(self) -> int:
        """The joints the per-joint settings are sized for."""
        return len(self.simulation.torque_limit)

    def params_of(self, controller: str):
        """The parameters ``controller`` flies with: a built-in's section ([pid], [afsmc],
        [smc]) or a written law's (``[<law>]``, else the defaults it declares, sized for
        :attr:`n_joints`). ValueError for a controller that is not known."""
        if controller in BUILTIN_SECTIONS:
            return getattr(self, controller)
        info = controller_info(controller)
        if controller in self.laws:
            return self.laws[controller]
        return LawParams(**info.user_law.per_joint("params", self.n_joints))

    def with_params(self, controller: str, params) -> Config:
        """This config with ``controller``'s parameters replaced."""
        if controller in BUILTIN_SECTIONS:
            return replace(self, **{controller: params})
        return replace(self, laws={**self.laws, controller: params})

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (lists, floats, str): JSON- and TOML-able (the sections only;
        a written law's parameters under its name, as its ``[<law>]`` section)."""
        plain = _to_plain(self)
        plain.pop("defaults_for")
        plain["health"].pop("joint_range_set")   # the file's own choice, not a setting
        plain.pop("laws")
        plain.update({name: {k: v.tolist() for k, v in vars(params).items()}
                      for name, params in self.laws.items()})
        return plain


def default_config(gimbal: GimbalModel | None = None) -> Config:
    """Every default, the per-joint ones for ``gimbal``'s joints (None: the paper's)."""
    return config_from_dict({}, source="<defaults>", gimbal=gimbal)


# --- Loading ---------------------------------------------------------------------------

#: The built-in controllers' sections (a written law's is its name: ``Config.laws``).
BUILTIN_SECTIONS = ("pid", "afsmc", "smc")
#: Top-level sections and the dataclass each is read into; "motion" nests.
_SECTIONS: dict[str, type] = {
    "gimbal": Gimbal, "pid": PidGains, "afsmc": AfsmcParams, "smc": SmcParams,
    "simulation": SimulationSettings, "metrics": MetricsSettings, "hardware": HardwareSettings,
    "health": HealthSettings,
}
_MOTION_SECTIONS: dict[str, type] = {"sine": SineSettings, "boat": BoatSettings}
#: Sections whose vectors are per joint (in [simulation], torque_limit).
_PER_JOINT_SECTIONS = ("pid", "afsmc", "smc", "simulation")


def load_config(path: Path | None, gimbal: GimbalModel | None = None) -> Config:
    """Read a TOML configuration file; ``None`` gives the defaults.

    Parameters
    ----------
    path : Path or None
        The TOML file. Every key is optional.
    gimbal : GimbalModel, optional
        The gimbal the runs fly: its joints size the per-joint settings and give
        their defaults (see the module docstring). None: the paper's.

    Returns
    -------
    Config
        Frozen; arrays are float numpy arrays of the documented shapes.

    Raises
    ------
    UserError
        Missing or unreadable file, TOML syntax error, unknown section or key,
        wrong shape or type, non-finite value, or a value without physical sense;
        the message names the file and the key.
    """
    if path is None:
        return default_config(gimbal)
    path = Path(path)
    data, _ = read_toml(path, "configuration file")
    return config_from_dict(data, source=str(path), gimbal=gimbal)


def _joint_defaults(gimbal: GimbalModel | None) -> dict[str, Any]:
    """The defaults of the per-joint sections for ``gimbal`` (None: the paper's)."""
    if gimbal is None or gimbal.is_paper:
        return {}
    out = dict(gimbal.law_defaults())
    out["simulation"] = SimulationSettings(torque_limit=np.full(gimbal.n, np.inf))
    return out


def config_from_dict(data: dict[str, Any], source: str = "<config>",
                     gimbal: GimbalModel | None = None) -> Config:
    """Build a :class:`Config` from the parsed TOML tables (see :func:`load_config`)."""
    known = sorted([*_SECTIONS, "motion"])
    laws = {}
    for name in data:
        if name not in _SECTIONS and name != "motion":
            law = _written_law(name)
            if law is None:
                raise UserError(f"{source}: unknown section [{name}] (known: {', '.join(known)}; "
                                f"a law file's [<law>] is read with its --controller)")
            laws[name] = _law_section(law, data[name], source,
                                      gimbal.n if gimbal is not None else 3)
    defaults = _joint_defaults(gimbal)
    if defaults and "gimbal" in data:
        raise UserError(f"{source}: [gimbal] holds the paper's inertias and friction (Table 2); "
                        f"the gimbal {gimbal.name} takes its bodies from its file "
                        f"({gimbal.spec}): change them there")
    joints = f" (one row per joint of the gimbal {gimbal.name}: {', '.join(gimbal.joints)})" \
        if defaults else (" (one row per joint of the paper's gimbal: roll, pitch, yaw; a file "
                          "for another gimbal is read with its --gimbal)")
    parts: dict[str, Any] = dict(defaults)
    parts["health"] = _health_section(data.get("health"), gimbal, source)
    for name, cls in _SECTIONS.items():
        if name in data and name != "health":
            parts[name] = _section(cls, data[name], name, source, defaults.get(name),
                                   joints if name in _PER_JOINT_SECTIONS else "")
    if "hardware" in parts:
        parts["hardware"] = _with_preset(parts["hardware"], data["hardware"], source)
    if "motion" in data:
        table = data["motion"]
        if not isinstance(table, dict):
            raise UserError(f"{source}: motion must be a table ([motion.sine], [motion.boat])")
        motion_parts = {}
        for name, value in table.items():
            if name not in _MOTION_SECTIONS:
                raise UserError(f"{source}: unknown section [motion.{name}] "
                                f"(known: {', '.join(_MOTION_SECTIONS)})")
            motion_parts[name] = _section(_MOTION_SECTIONS[name], value, f"motion.{name}", source)
        parts["motion"] = MotionSettings(**motion_parts)
    config = Config(**parts, defaults_for="paper" if not defaults else gimbal.key, laws=laws)
    _check_physics(config, source)
    return config


def _written_law(name: str):
    """The law written in Python named ``name`` and loaded in this process, or None."""
    if name in BUILTIN_SECTIONS:
        return None
    try:
        info = controller_info(name)
    except ValueError:
        return None
    return info.user_law


def _law_section(law, table: Any, source: str, n: int) -> LawParams:
    """``[<law>]``: the law's declared parameters, each a number for every joint or a list
    of one per joint; those left out keep the law's defaults."""
    if not isinstance(table, dict):
        raise UserError(f"{source}: {law.name} must be a table [{law.name}], got a {_kind(table)}")
    values = law.per_joint("params", n)
    for key, raw in table.items():
        where = f"{law.name}.{key}"
        if key not in values:
            raise UserError(f"{source}: unknown key {where} (the law's parameters: "
                            f"{', '.join(values) or 'none'})")
        leaves = raw if isinstance(raw, list) else [raw]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in leaves):
            raise UserError(f"{source}: {where} must be a number or a list of {n} numbers "
                            f"(one per joint)")
        try:
            values[key] = per_joint_values(raw, n, where)
        except OverflowError:
            raise UserError(f"{source}: {where} holds a number too large for a double") from None
        except UserError as exc:
            raise UserError(f"{source}: {exc}") from None
    return LawParams(**values)


def _health_section(table: Any, gimbal: GimbalModel | None, source: str) -> HealthSettings:
    """[health], its ``joint_range_deg`` by the joint names of ``gimbal`` (None: the paper's),
    the assumed range for each joint the file leaves out (see :class:`HealthSettings`)."""
    assumed = assumed_joint_ranges(gimbal)
    settings = HealthSettings(joint_range_deg=assumed)
    if table is None:
        return settings
    if not isinstance(table, dict):
        raise UserError(f"{source}: health must be a table [health], got a {_kind(table)}")
    known = [f.name for f in fields(HealthSettings) if f.name != "joint_range_set"]
    for key in table:
        if key not in known:
            raise UserError(f"{source}: unknown key health.{key} (known: {', '.join(known)})")
    rest = {key: value for key, value in table.items() if key != "joint_range_deg"}
    settings = _section(HealthSettings, rest, "health", source, settings)
    if "joint_range_deg" not in table:
        return settings
    given = _joint_ranges(table["joint_range_deg"], tuple(assumed),
                          "paper" if gimbal is None else gimbal.name, source)
    return replace(settings, joint_range_deg={**assumed, **given},
                   joint_range_set=tuple(j for j in assumed if j in given))


def _joint_ranges(raw: Any, joints: tuple[str, ...], gimbal_name: str,
                  source: str) -> dict[str, tuple[float, float]]:
    """``health.joint_range_deg`` as given: a table {joint: [min, max]} [deg] naming only
    ``joints``, or a list of [min, max] rows, one per joint in state order."""
    key = "health.joint_range_deg"
    names = ", ".join(joints)
    if isinstance(raw, list):
        rows = _coerce(raw, np.zeros((len(joints), 2)), key, source,
                       f" (one [min, max] row per joint of the gimbal {gimbal_name}: {names})")
        return {joint: (float(lo), float(hi)) for joint, (lo, hi) in zip(joints, rows)}
    if not isinstance(raw, dict):
        raise UserError(f"{source}: {key} must be a table of [min, max] [deg] by joint name "
                        f"(the gimbal {gimbal_name}'s joints: {names}), got a {_kind(raw)}")
    ranges = {}
    for joint, value in raw.items():
        if joint not in joints:
            raise UserError(f"{source}: {key}.{joint}: no joint {joint!r} on the gimbal "
                            f"{gimbal_name} (its joints: {names})")
        low, high = _coerce(value, np.zeros(2), f"{key}.{joint}", source)
        ranges[joint] = (float(low), float(high))
    return ranges


def _section(cls: type, table: Any, prefix: str, source: str, defaults: Any = None,
             joints: str = ""):
    """One dataclass from one TOML table, each value shaped and typed like its default
    (``defaults``, else the class's); ``joints`` is added to a wrong shape's message."""
    if not isinstance(table, dict):
        raise UserError(f"{source}: {prefix} must be a table [{prefix}], got a {_kind(table)}")
    defaults = defaults if defaults is not None else cls()
    names = [f.name for f in fields(cls)]
    values = {}
    for key, raw in table.items():
        where = f"{prefix}.{key}"
        if key not in names:
            raise UserError(f"{source}: unknown key {where} (known: {', '.join(names)})")
        values[key] = _coerce(raw, getattr(defaults, key), where, source, joints)
    try:
        return replace(defaults, **values)
    except ValueError as exc:
        # Gimbal validates itself; its messages already name the key.
        raise UserError(f"{source}: {exc}") from None


def _with_preset(settings: HardwareSettings, table: dict, source: str) -> HardwareSettings:
    """The named preset's values, overridden by the keys the table gives."""
    if settings.preset == "":
        return settings
    if settings.preset not in HARDWARE_PRESETS:
        raise UserError(f"{source}: hardware.preset must be one of {', '.join(HARDWARE_PRESETS)} "
                        f"or \"\", got {settings.preset!r}")
    given = {key: getattr(settings, key) for key in table if key != "preset"}
    return replace(SMALL_GIMBAL, **given)


def _kind(value: Any) -> str:
    return {dict: "table", list: "list", str: "string", bool: "boolean"}.get(
        type(value), type(value).__name__)


#: A value below the smallest normal double: no setting's, and one that underflows to 0
#: in the first product (a rate of 1e-320 Hz times a step).
_SUBNORMAL = (f"a number below the smallest normal double ({sys.float_info.min:.3g}): "
              f"write 0 or a value in range")
#: Keys whose values may be +inf (TOML's `inf`), meaning "none".
_INFINITY_ALLOWED = frozenset({"simulation.torque_limit"})
#: Keys that take a number for every joint or a list of one per joint (its length is
#: checked against the joints in ``_check_physics``).
_NUMBER_OR_PER_JOINT = frozenset({"hardware.controller_notch_frequency",
                                  "hardware.controller_notch_width",
                                  "hardware.controller_notch_depth"})


def _coerce(raw: Any, default: Any, where: str, source: str, joints: str = "") -> Any:
    """``raw`` converted to the type and shape of ``default``."""
    if where in _NUMBER_OR_PER_JOINT:
        if not isinstance(raw, list):
            return _scalar(raw, 0.0, where, source)
        if not raw or any(isinstance(v, list) for v in raw):
            raise UserError(f"{source}: {where} must be a number or a list of numbers "
                            f"(one per joint)")
        # One per joint: a flat list (its length checked against the joints later).
        return _array(raw, np.zeros(len(raw)), where, source, joints)
    if isinstance(default, np.ndarray):
        return _array(raw, default, where, source, joints)
    return _scalar(raw, default, where, source)


def _array(raw: Any, default: np.ndarray, where: str, source: str, joints: str = "") -> np.ndarray:
    """``raw`` converted to a float array of the shape of ``default``."""
    try:
        is_number = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)
        if not isinstance(raw, list) or not _all_leaves(raw, is_number):
            raise TypeError
        value = np.array(raw, dtype=float)
    except OverflowError:
        raise UserError(f"{source}: {where} holds a number too large for a double") from None
    except (TypeError, ValueError):
        raise UserError(f"{source}: {where} must be {_shape_words(default.shape)} of numbers") \
            from None
    if value.shape != default.shape:
        raise UserError(f"{source}: {where} must be {_shape_words(default.shape)}, "
                        f"got shape {value.shape}{joints}")
    finite = np.isfinite(value) | ((value == np.inf) & (where in _INFINITY_ALLOWED))
    if not np.all(finite):
        raise UserError(f"{source}: {where} has a non-finite value")
    if np.any((value != 0) & (np.abs(value) < sys.float_info.min)):
        raise UserError(f"{source}: {where} has {_SUBNORMAL}")
    return value


def _scalar(raw: Any, default: Any, where: str, source: str) -> Any:
    """``raw`` converted to the type of the scalar ``default``."""
    if isinstance(default, bool):
        if not isinstance(raw, bool):
            raise UserError(f"{source}: {where} must be true or false, got {raw!r}")
        return raw
    if isinstance(default, int):
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise UserError(f"{source}: {where} must be an integer, got {raw!r}")
        if not -2 ** 63 <= raw < 2 ** 63:  # seeds and counts are 64-bit integers
            raise UserError(f"{source}: {where} is too large, got an integer of "
                            f"{len(str(abs(raw)))} digits")
        return raw
    if isinstance(default, float):
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise UserError(f"{source}: {where} must be a number, got {raw!r}")
        try:
            value = float(raw)
        except OverflowError:  # an integer beyond any double
            raise UserError(f"{source}: {where} is too large, got an integer of "
                            f"{len(str(raw))} digits") from None
        if not math.isfinite(value):
            raise UserError(f"{source}: {where} must be finite, got {raw!r}")
        if value != 0 and abs(value) < sys.float_info.min:
            raise UserError(f"{source}: {where} is {_SUBNORMAL}, got {raw!r}")
        return value
    if isinstance(default, str):
        if not isinstance(raw, str):
            raise UserError(f"{source}: {where} must be a string, got {raw!r}")
        return raw
    raise TypeError(f"no TOML conversion for {where}")  # a programming error, not bad input


def _all_leaves(value: Any, test) -> bool:
    if isinstance(value, list):
        return all(_all_leaves(v, test) for v in value)
    return test(value)


def _shape_words(shape: tuple[int, ...]) -> str:
    if len(shape) == 1:
        return f"a list of {shape[0]}"
    return f"a {' x '.join(map(str, shape))} nested list"


def sections(config: Config) -> dict[str, Any]:
    """Every section of ``config`` by its TOML key, each a dataclass whose fields carry
    their unit, description and limit (``settings.setting``)."""
    return {"gimbal": config.gimbal, "simulation": config.simulation, "pid": config.pid,
            "afsmc": config.afsmc, "smc": config.smc, "motion.sine": config.motion.sine,
            "motion.boat": config.motion.boat, "hardware": config.hardware,
            "metrics": config.metrics, "health": config.health}


def _check_physics(config: Config, source: str) -> None:
    """Values of the right shape that still make no physical sense: each field against
    the limit declared beside it, then what ties fields together."""
    def fail(key: str, problem: str):
        raise UserError(f"{source}: {key} {problem}")

    for prefix, section in sections(config).items():
        for f in fields(section):
            problem = limit_problem(section, f.name)
            if problem is not None:
                fail(f"{prefix}.{f.name}", problem)

    for key in _NUMBER_OR_PER_JOINT:
        section, name = key.split(".")
        value = getattr(getattr(config, section), name)
        if np.ndim(value) and np.shape(value) != (config.n_joints,):
            fail(key, f"must be a number or a list of {config.n_joints} (one per joint), got "
                 f"{np.size(value)} values")
    sim = config.simulation
    if sim.step > sim.duration:
        fail("simulation.step", f"({sim.step} s) is longer than simulation.duration")
    for name in ("afsmc", "smc"):
        smc = getattr(config, name)
        if np.any(np.diff(smc.breakpoints, axis=1) <= 0):
            row = int(np.flatnonzero(np.any(np.diff(smc.breakpoints, axis=1) <= 0, axis=1))[0])
            fail(f"{name}.breakpoints", f"row {row + 1} must be strictly increasing")
    for joint, (low, high) in config.health.joint_range_deg.items():
        if not low < high:
            fail(f"health.joint_range_deg.{joint}", f"must be [min, max] with min < max, "
                 f"got [{low:g}, {high:g}]")


def _to_plain(value: Any) -> Any:
    if hasattr(value, "__dataclass_fields__"):
        return {f.name: _to_plain(getattr(value, f.name)) for f in fields(value)}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {key: _to_plain(item) for key, item in value.items()}
    if isinstance(value, tuple):
        return [_to_plain(item) for item in value]
    return value
