"""The comparison of the paper's Table 1 as a library: every controller on the same base motion.

``compare(motion, duration, gimbal=..., ...)`` flies each controller (and, when asked,
each controller's embedded C through the hardware loop, tuned rows, and the same
controllers on a second gimbal beside the first) and returns a :class:`Comparison`:
``to_json()`` is the contract's object, ``to_table()`` the text ``isp compare``
prints. ``isp compare`` parses its flags, calls :meth:`ComparisonPlan.build` (every
run specified and checked before the first flies), builds the record, calls
:meth:`ComparisonPlan.fly`, and writes and prints what that returns.

Every controller that can complete does: one that diverges gets a row that says
when and how, and the status is 1. So is it when a requirement is not met (0:
every controller ran and every requirement holds). Each run's health
(:mod:`isp_codegen.results.health`) and the base motion's statistics are in the object.

Any gimbal (default the paper's): every per-joint figure is keyed by its joints'
names; the paper's Table 1 is set beside ours for the paper's chain (yaw -> pitch ->
roll) only. A gimbal ``beside`` flies the same controllers, with the same
parameters, on a second gimbal of the same joints: the object's ``beside`` holds its
figures, with the torque the specific force on each gimbal's off-centre masses asks
of each joint along the run (``GimbalModel.load_torque``), and the difference of
every figure, the second gimbal's minus the main one's, absolute and in percent of
the main one's (:func:`beside_difference`).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Config, default_config, load_config
from ..controllers import BUILTIN_NAMES, controller_info, is_controller
from ..errors import SimulationDiverged, UserError
from ..gimbal.gimbal_model import GimbalModel, gimbal_model
from ..loop.run_spec import RunSpec, SettingError
from ..paper_values import REDUCTION_PERCENT_EXPERIMENT, REDUCTION_PERCENT_SIMULATION, TABLE1_MAE, paper_row
from ..params import AXES, CONTROLLERS
from ..results.tables import grid


@dataclass
class ComparisonPlan:
    """Every run of one comparison, specified and checked, not yet flown.

    Built by :meth:`build`; :meth:`fly` flies it. Times in seconds.
    """

    motion_spec: str                         # "sine", "boat" or "csv:PATH", as given
    motion: Any                              # the motion object (``motion.Motion``)
    config: Config
    gimbal: GimbalModel
    beside: GimbalModel | None
    controllers: tuple[str, ...]
    #: (row name, controller, config) of each simulated row (tuned rows included)
    runs: list[tuple[str, str, Config]]
    #: every row of the tables, in order (``C@hardware`` rows last)
    rows: tuple[str, ...]
    requirements: list
    specs: dict[str, RunSpec]
    hardware_specs: dict[str, RunSpec]
    beside_specs: dict[str, RunSpec]
    skip: float                              # [s] left out of the metrics

    @property
    def first(self) -> RunSpec:
        return self.specs[self.controllers[0]]

    @property
    def duration(self) -> float:
        return self.first.duration

    @property
    def hardware(self) -> bool:
        return bool(self.hardware_specs)

    @classmethod
    def build(cls, motion, duration: float | None = None, *,
              gimbal: str | Path | GimbalModel | None = None, config: Config | None = None,
              controllers: str | list[str] | tuple[str, ...] | None = None,
              step: float | None = None, skip: float | None = None,
              log_rate: float | None = None, require: list[str] | None = None,
              hardware: bool = False, beside: str | Path | GimbalModel | None = None,
              tuned: Path | None = None) -> ComparisonPlan:
        """Specify and check every run (nothing flies yet).

        Parameters
        ----------
        motion : "sine", "boat", "csv:PATH", or a motion object.
        duration, step : [s]; None: the config's.
        gimbal : a preset's name, a gimbal file or a ``GimbalModel``; None: the paper's.
        config : made for ``gimbal`` (``load_config(path, gimbal=...)``); None: its defaults.
        controllers : names (or "a,b"), flown in the order of every table; None: all.
        skip : [s] left out of the metrics; None: the config's ``metrics.skip``.
        log_rate : [Hz] rows logged a second; None: every ``log_every``-th step.
        require : upper bounds "NAME=VALUE" (``requirements``), checked after the runs.
        hardware : also fly each controller's embedded C through ``[hardware]``.
        beside : a second gimbal of the same joints, flown with the same controllers.
        tuned : a folder of ``tuned_pid.toml`` and ``tuned_afsmc.toml``: rows tuned_*.

        Raises
        ------
        UserError
            A setting, a motion, a requirement or a gimbal that cannot be flown.
        """
        from ..motion import motion_from_spec
        from ..results.requirements import parse_all

        model = gimbal_model(gimbal)
        config = config if config is not None else default_config(model)
        second = _beside_gimbal(beside, model)
        if isinstance(controllers, (list, tuple)):
            controllers = ",".join(controllers)
        chosen = parse_controllers(controllers)
        runs = [(name, name, config) for name in chosen]
        if tuned is not None:
            runs += tuned_runs(Path(tuned), config, model)
        rows = tuple(name for name, _, _ in runs) + tuple(f"{name}@hardware" for name in chosen
                                                          if hardware)
        requirements = parse_all(require, rows, model.joints)
        if isinstance(motion, str):
            motion_spec, motion_object = motion, motion_from_spec(motion, config)
        else:
            motion_spec, motion_object = getattr(motion, "name", "motion"), motion
        specs = {name: RunSpec.build(controller, run_config, duration=duration, step=step,
                                     motion=motion_object, log_rate=log_rate, gimbal=model)
                 for name, controller, run_config in runs}
        first = specs[chosen[0]]
        hardware_specs = _hardware_specs(chosen, config, specs, motion_object, model) \
            if hardware else {}
        if second is not None and first.plant != "full":
            raise UserError("--beside flies the full plant; the simplified one (the paper's "
                            "Eq. 12) has no second gimbal")
        beside_specs = {name: dataclasses.replace(specs[name], gimbal_model=second,
                                                  bodies=second.body_parameters(config.gimbal))
                        for name in chosen} if second is not None else {}
        skip = skip if skip is not None else config.metrics.skip
        if not 0 <= skip < first.duration:
            raise SettingError("metrics.skip", f"must be in [0, duration), got {skip:g}")
        return cls(motion_spec, motion_object, config, model, second, chosen, runs, rows,
                   requirements, specs, hardware_specs, beside_specs, float(skip))

    def fly(self, record: dict | None = None, progress=None) -> Comparison:
        """Fly every run, measure them, check the requirements.

        Parameters
        ----------
        record : the record of what asked for it (``record.build``), kept in the object.
        progress : ``progress(label)`` -> a callable ``(simulated_s, total_s)`` with a
            ``close()`` (``progress.Progress``), one per run; None: no progress.
        """
        from ..analysis.fuzzy_usage import fuzzy_usage
        from ..loop.simulate import fly
        from ..motion import RatesMemo
        from ..results.health import assess, problem_lines
        from ..results.metrics import compute_metrics
        from ..results.requirements import check
        from ..results.tables import base_motion
        from .convergence import check_rows, rerun_diverged

        config, gimbal, beside, skip = self.config, self.gimbal, self.beside, self.skip
        motion = RatesMemo(self.motion)  # the same grid for every controller: evaluate it once

        def flown(label: str, run):
            meter = progress(label) if progress is not None else None
            try:
                return run(meter)
            finally:
                if meter is not None:
                    meter.close()

        results, diverged = {}, {}
        for index, (name, _, _) in enumerate(self.runs, start=1):
            try:
                results[name] = flown(f"compare {name} ({index}/{len(self.runs)})",
                                      lambda meter, n=name: fly(self.specs[n], motion,
                                                                progress=meter))
            except SimulationDiverged as exc:
                diverged[name] = exc
        # The second gimbal flies the controllers that completed on the first.
        beside_results, beside_diverged = {}, {}
        on_beside = [name for name in self.beside_specs if name in results]
        for index, name in enumerate(on_beside, start=1):
            try:
                beside_results[name] = flown(
                    f"compare {name} on {beside.name} ({index}/{len(on_beside)})",
                    lambda meter, n=name: fly(self.beside_specs[n], motion, progress=meter))
            except SimulationDiverged as exc:
                beside_diverged[name] = exc
        specs = dict(self.specs)   # a row rerun at half the step takes that run's spec
        reruns = rerun_diverged(specs, motion, results, diverged) \
            if config.health.step_convergence else {}
        simulated = dict(results)
        if self.hardware:
            diverged.update(_hardware_rows(results, motion, config, self.hardware_specs,
                                           gimbal, progress))
        figures: dict[str, dict] = {}
        for name in self.rows:
            spec = self.specs[name.partition("@")[0]]
            if name in results:
                f = compute_metrics(results[name], skip=skip, hf_cutoff=config.metrics.hf_cutoff,
                                    gimbal=gimbal)
                f["health"] = assess(results[name], config.health, figures=f, skip=skip,
                                     hf_cutoff=config.metrics.hf_cutoff,
                                     torque_limit=spec.options.torque_limit,
                                     law_params=spec.law_params, name=name, gimbal=gimbal)
                figures[name] = {"status": "ok", **f}
            else:
                exc = diverged[name]
                figures[name] = {"status": "diverged", "diverged_at_s": exc.t,
                                 "message": str(exc), "non_finite": list(exc.states)}
        for name, verdict in reruns.items():
            figures[name]["divergence"] = verdict
        if config.health.step_convergence:
            check_rows(specs, motion, simulated, figures, config.health, skip=skip,
                       hf_cutoff=config.metrics.hf_cutoff, gimbal=gimbal)
        usages = {name: fuzzy_usage(results[name], self.specs[name].law_params)
                  for name, controller, _ in self.runs
                  if controller_info(controller).fuzzy and name in results}
        for name, usage in usages.items():
            figures[name]["fuzzy_usage"] = usage
        problems = problem_lines({n: f.get("health") for n, f in figures.items()})
        problems += [v["message"] for v in reruns.values()]
        problems += [f"{name} on {beside.name}: {exc}" for name, exc in beside_diverged.items()]
        checked = check(self.requirements, {n: (f if f["status"] == "ok" else None)
                                            for n, f in figures.items()},
                        {n: str(e) for n, e in diverged.items()})
        status = 1 if diverged or beside_diverged or any(not r["met"] for r in checked) else 0
        payload = comparison_payload(
            self.motion_spec, self.duration, figures, results, motion, config,
            settings=_settings(self.first, results),
            diverged={n: str(e) for n, e in diverged.items()},
            base=(base_motion(next(iter(results.values())), motion, config) if results else None),
            requirements=checked, problems=problems, record=record, status=status,
            gimbal=gimbal)
        if beside is not None:
            payload["beside"] = beside_payload(gimbal, beside, results, beside_results, skip,
                                               config, beside_diverged, figures=figures)
        if self.hardware:
            payload["hardware"] = config.to_dict()["hardware"]
        return Comparison(self, payload, results, beside_results, usages, problems, status)


@dataclass
class Comparison:
    """What a comparison flew and measured (``ComparisonPlan.fly``)."""

    plan: ComparisonPlan
    #: the contract's object (``isp compare --json``)
    payload: dict[str, Any]
    #: each row's logged run (``simulate.Result``), diverged rows left out
    results: dict[str, Any]
    beside_results: dict[str, Any] = field(default_factory=dict)
    #: afsmc rows: how the fuzzy sets were used (``analysis.fuzzy_usage``)
    usages: dict[str, Any] = field(default_factory=dict)
    #: one line per health problem or second-gimbal divergence
    problems: list[str] = field(default_factory=list)
    #: 0: every row ran and every requirement holds; 1 otherwise
    status: int = 0

    def to_json(self) -> dict[str, Any]:
        """The contract's object: ``{"motion", "duration_s", "controllers": {C: {...}}, ...}``."""
        return self.payload

    def to_table(self) -> str:
        """The text ``isp compare`` prints: the paper's Table 1 beside ours, and the rest."""
        return format_table(self.payload)


def compare(motion, duration: float | None = None, **settings) -> Comparison:
    """Every controller on ``motion`` for ``duration`` [s]: what `isp compare` flies.

    ``ComparisonPlan.build`` then ``fly``, as the command does: every run is specified
    and checked before the first one flies.

    Parameters
    ----------
    motion : str or motion object
        ``"sine"``, ``"boat"``, ``"csv:PATH"`` (an IMU log), or a motion object.
    duration : float or None
        Simulated time [s]; None: the config's (60 s by default).
    **settings
        The keywords of ``ComparisonPlan.build``: ``gimbal`` (a preset's name, a gimbal
        file or a ``GimbalModel``; None: the paper's), ``config``, ``controllers``,
        ``step`` [s], ``skip`` [s], ``log_rate`` [Hz], ``require`` (``"NAME=VALUE"``
        upper bounds), ``hardware``, ``beside``, ``tuned``; and ``record`` and
        ``progress``, which go to ``fly``.

    Returns
    -------
    Comparison
        ``to_json()`` is `isp compare --json`'s object (per controller ``mae``, ``rmse``,
        ... keyed by the joints' names, [rad] and [N m]); ``to_table()`` what it prints.

    Raises
    ------
    UserError
        A setting, a motion, a requirement or a gimbal that cannot be flown.
    """
    record, progress = settings.pop("record", None), settings.pop("progress", None)
    return ComparisonPlan.build(motion, duration, **settings).fly(record=record,
                                                                  progress=progress)


#: Table 1 prints its columns in this order; we keep it for the paper-shaped table.
PAPER_COLUMNS = ("yaw", "pitch", "roll")


#: Controllers `--tuned` adds, each flown with the gains of DIR/tuned_<controller>.toml.
TUNED = ("pid", "afsmc")


#: Stands for the row's joint in a METRICS_COLUMNS path.
_JOINT = object()


#: metrics.csv: (column, unit or "", what it is, the keys that lead to it in a
#: controller's figures, _JOINT standing for the row's joint).
METRICS_COLUMNS = (
    ("controller", "", "controller flown", None),
    ("joint", "", "joint, by the gimbal's names (roll, pitch, yaw on the paper's)", None),
    ("status", "", "ok, or diverged (the other columns then empty)", None),
    ("mae_rad", "rad", "mean absolute tracking error, Eq. (43)", ("mae", _JOINT)),
    ("rmse_rad", "rad", "root mean square tracking error", ("rmse", _JOINT)),
    ("max_abs_error_rad", "rad", "largest |tracking error|", ("max_abs", _JOINT)),
    ("torque_rms_Nm", "N m", "RMS of the torque over every step", ("torque_rms", _JOINT)),
    ("torque_peak_Nm", "N m", "largest |torque| over every step", ("torque_peak", _JOINT)),
    ("torque_tv_Nm_s", "N m/s", "total variation of the torque per second", ("chattering", _JOINT)),
    ("torque_hf_share", "-", "share of the torque's power above metrics.hf_cutoff",
     ("torque_hf_share", _JOINT)),
    ("at_limit_share", "-", "share of the time at the torque limit (empty: no limit)",
     ("health", "joints", _JOINT, "at_limit_share")),
    ("switching_rate_hz", "1/s", "torque swings per second (health)",
     ("health", "joints", _JOINT, "switching_rate_hz")),
    ("oscillation", "", "limit_cycle, chattering or empty (health)",
     ("health", "joints", _JOINT, "oscillation")),
    ("pointing_mean_rad", "rad", "mean line-of-sight pointing error (per controller)",
     ("pointing_error_mean",)),
    ("pointing_rms_rad", "rad", "root mean square line-of-sight pointing error (per controller)",
     ("pointing_error_rms",)),
    ("pointing_max_rad", "rad", "largest line-of-sight pointing error (per controller)",
     ("pointing_error_max",)),
    ("problems", "", "kinds of health problem on this joint, ';'-separated", None),
)


def parse_controllers(text: str | None) -> tuple[str, ...]:
    """--controllers a,b: known names (afsmc, pid, smc, none, a law loaded in this process)
    or law files PATH.py:FUNCTION (loaded now); the built-ins in the order of every table,
    then the others in the order given."""
    from ..laws import load_law, looks_like_law_file

    if text is None:
        return CONTROLLERS
    names = [n.strip() for n in text.split(",") if n.strip()]
    names = [load_law(n).name if looks_like_law_file(n) else n for n in names]
    unknown = [n for n in names if not is_controller(n)]
    if unknown or not names:
        raise UserError(f"--controllers {text!r}: use names among {', '.join(BUILTIN_NAMES)} "
                        f"or law files PATH.py:FUNCTION")
    return tuple(n for n in CONTROLLERS if n in names) + \
        tuple(dict.fromkeys(n for n in names if n not in CONTROLLERS))


def _hardware_specs(controllers, config: Config, specs: dict[str, RunSpec], motion,
                    gimbal) -> dict[str, RunSpec]:
    """Each controller's hardware run, checked (``hardware.hardware_spec``) before any
    run flies: the step and log period of its simulated row, [hardware]'s sample rate."""
    from ..board.hardware import hardware_spec

    return {name: hardware_spec(name, config, specs[name].duration, step=specs[name].step,
                                log_every=specs[name].log_every, plant=specs[name].plant,
                                motion=motion, gimbal=gimbal) for name in controllers}


def _hardware_rows(results: dict, motion, config: Config, specs: dict[str, RunSpec],
                   gimbal, progress=None) -> dict[str, SimulationDiverged]:
    """Add ``C@hardware`` to ``results`` for each controller: the embedded C of ``gimbal``
    through the [hardware] sensors and motor. A row that diverges is left out and
    returned, with why. ``progress``: as ``ComparisonPlan.fly``'s."""
    from ..board.hardware import fly_hardware

    diverged = {}
    for index, (name, spec) in enumerate(specs.items(), start=1):
        row = f"{name}@hardware"
        meter = progress(f"compare {row} ({index}/{len(specs)})") if progress else None
        try:
            results[row] = fly_hardware(spec, config.hardware, motion, progress=meter,
                                        gimbal=gimbal)
        except SimulationDiverged as exc:
            diverged[row] = exc
        finally:
            if meter is not None:
                meter.close()
    return diverged

def _beside_gimbal(spec: str | None, gimbal):
    """The ``--beside`` gimbal, checked: the same joints as ``gimbal``, so that the same
    controllers fly it."""
    if spec is None:
        return None
    from ..gimbal.gimbal_model import gimbal_model

    beside = gimbal_model(spec)
    if beside.joints != gimbal.joints:
        raise UserError(f"--beside {spec}: its joints ({', '.join(beside.joints)}) are not those "
                        f"of the gimbal {gimbal.name} ({', '.join(gimbal.joints)}); the same "
                        f"controllers fly both only on the same joints")
    if beside.key == gimbal.key:
        raise UserError(f"--beside {spec}: that is the gimbal --gimbal flies already")
    return beside


#: Per-joint figures whose beside-minus-main difference ``beside.difference`` holds.
DIFFERENCE_PER_JOINT = ("mae", "rmse", "max_abs", "torque_rms", "torque_peak", "chattering")
#: Per-controller figures whose difference it holds.
DIFFERENCE_SCALAR = ("pointing_error_mean", "pointing_error_rms", "pointing_error_max")


def difference(main: float | None, beside: float | None) -> dict[str, float | None]:
    """``{"absolute": beside - main, "percent": 100 (beside - main) / main}``, in the
    figure's unit and [%]; ``percent`` None when ``main`` is zero (a balanced gimbal's
    load), both None when either figure is missing."""
    if main is None or beside is None:
        return {"absolute": None, "percent": None}
    change = float(beside) - float(main)
    return {"absolute": change, "percent": 100.0 * change / main if main != 0 else None}


def beside_difference(main: dict[str, Any], beside: dict[str, Any],
                      load: dict[str, dict[str, float]] | None = None) -> dict[str, Any]:
    """One controller's figures on the second gimbal minus those on the main one.

    Parameters
    ----------
    main, beside : dict
        ``compute_metrics`` of the same controller on the main and on the second gimbal.
    load : dict, optional
        {"main": {joint: RMS}, "beside": {joint: RMS}} of the load torque [N m].

    Returns
    -------
    dict
        Each figure of :data:`DIFFERENCE_PER_JOINT` (and ``load_torque_rms`` with
        ``load``) as {joint: {"absolute", "percent"}}, each of
        :data:`DIFFERENCE_SCALAR` as {"absolute", "percent"} (see :func:`difference`).
    """
    out: dict[str, Any] = {figure: {j: difference(main[figure][j], beside[figure][j])
                                    for j in main[figure]}
                           for figure in DIFFERENCE_PER_JOINT}
    if load is not None:
        out["load_torque_rms"] = {j: difference(load["main"][j], load["beside"][j])
                                  for j in load["main"]}
    out.update({figure: difference(main[figure], beside[figure])
                for figure in DIFFERENCE_SCALAR})
    return out


def read_against(path: Path, joints: tuple[str, ...]) -> dict[str, Any]:
    """An earlier comparison's JSON (``compare.json``, ``isp compare --json``) to set this
    one against: its controllers' figures, checked to be of the same joints.

    Raises
    ------
    UserError
        A file that cannot be read, is not such a JSON, or is of other joints.
    """
    import json

    path = Path(path)
    try:
        other = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{path}: no such comparison (a compare.json)") from None
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise UserError(f"{path}: not a comparison's JSON: {exc}") from None
    if not isinstance(other, dict) or not isinstance(other.get("controllers"), dict):
        raise UserError(f"{path}: not a comparison's JSON (no controllers table)")
    theirs = tuple((other.get("gimbal") or {}).get("joints", AXES))
    if theirs != tuple(joints):
        raise UserError(f"{path}: its joints ({', '.join(map(str, theirs))}) are not this "
                        f"comparison's ({', '.join(joints)})")
    return other


def against_payload(payload: dict[str, Any], other: dict[str, Any], source: str) -> dict[str, Any]:
    """The ``against`` object: per controller flown in both and finished in both, each
    figure of this comparison minus the earlier one's (:func:`beside_difference`), and
    what the earlier one was (its command line, from its record)."""
    ours, theirs = payload["controllers"], other["controllers"]
    common = [name for name in ours if name in theirs
              and ours[name].get("status", "ok") == "ok"
              and isinstance(theirs[name], dict) and theirs[name].get("status", "ok") == "ok"]
    try:
        difference_of = {name: beside_difference(theirs[name], ours[name]) for name in common}
    except (KeyError, TypeError):
        raise UserError(f"{source}: its controllers' figures are not a comparison's "
                        f"(mae, rmse, ... per joint)") from None
    record = other.get("record") if isinstance(other.get("record"), dict) else {}
    return {"source": source, "command_line": record.get("command_line"),
            "controllers": {name: {figure: theirs[name][figure]
                                   for figure in (*DIFFERENCE_PER_JOINT, *DIFFERENCE_SCALAR)}
                            for name in common},
            "difference": difference_of,
            "difference_definition": "this comparison minus the earlier one, absolute (the "
                                     "figure's unit) and in percent of the earlier one's",
            "not_in_both": sorted(set(ours) ^ set(theirs))}


def beside_payload(gimbal, beside, results: dict, beside_results: dict, skip: float,
                   config: Config, diverged: dict | None = None,
                   figures: dict[str, dict] | None = None) -> dict[str, Any]:
    """The ``beside`` object: the second gimbal, its figures, per controller and joint
    the RMS of the load torque the specific force puts on each gimbal along its run, and
    ``difference``: per controller, each figure on the second gimbal minus the main
    one's (:func:`beside_difference`); ``diverged``: controller -> why, for those that
    diverged on the second gimbal; ``figures``: the main gimbal's ``compute_metrics``
    per controller (None: computed here from ``results``)."""
    from ..files import json_safe
    from ..results.metrics import compute_metrics

    def load_rms(model, result) -> dict[str, float]:
        load = model.load_torque(result.q, result.specific_force,
                                 model.body_parameters(config.gimbal))
        return {j: float(v) for j, v in zip(model.joints, np.sqrt(np.mean(load ** 2, axis=0)))}

    def metrics(model, result) -> dict[str, Any]:
        return compute_metrics(result, skip=skip, hf_cutoff=config.metrics.hf_cutoff,
                               gimbal=model)

    # The two gimbals may share a name (two files): the load's keys are then main/beside.
    names = (gimbal.name, beside.name) if gimbal.name != beside.name else ("main", "beside")
    load = {name: dict(zip(names, (load_rms(gimbal, results[name]),
                                   load_rms(beside, beside_results[name]))))
            for name in beside_results}
    theirs = {name: metrics(beside, result) for name, result in beside_results.items()}
    ours = {name: (figures[name] if figures is not None and name in figures
                   else metrics(gimbal, results[name])) for name in beside_results}
    return json_safe({
        "gimbal": beside.describe(),
        "controller_params": "the same as the main gimbal's (its defaults or the config's)",
        "controllers": theirs,
        "load_torque_rms": load,
        "difference": {name: beside_difference(
            ours[name], theirs[name],
            {"main": load[name][names[0]], "beside": load[name][names[1]]})
            for name in beside_results},
        "difference_definition": f"{beside.name} minus {gimbal.name}, absolute (the "
                                 f"figure's unit) and in percent of {gimbal.name}'s figure",
        "diverged": {name: str(exc) for name, exc in (diverged or {}).items()},
    })


def tuned_runs(folder: Path, config: Config, gimbal=None) -> list[tuple[str, str, Config]]:
    """(row name, controller, config) of each tuned row: the tuned file's gains, else ``config``
    (both for ``gimbal``'s joints, a ``GimbalModel``; None: the paper's)."""
    from dataclasses import replace

    runs = []
    for controller in TUNED:
        path = folder / f"tuned_{controller}.toml"
        if not path.is_file():
            raise UserError(f"{path}: no tuned gains; run `isp tune --controller {controller} "
                            f"--motion M --duration S --out {path}` first")
        tuned = getattr(load_config(path, gimbal=gimbal), controller)
        runs.append((f"tuned_{controller}", controller, replace(config, **{controller: tuned})))
    return runs


def _settings(spec: RunSpec, results: dict) -> dict[str, Any]:
    first = next(iter(results.values()), None)
    meta = first.metadata if first is not None else {}
    return {"step_s": spec.step, "log_every": spec.log_every, "plant": spec.plant,
            "backend": meta.get("backend"),
            "controller_rate_hz": spec.controller_rate if spec.sampled else "continuous"}


def motion_name(spec: str) -> str:
    """The paper's name for a motion: sine, boat, or csv for a log."""
    return spec if spec in ("sine", "boat") else "csv"


def comparison_payload(motion_spec: str, duration: float, figures: dict[str, dict],
                       results: dict, motion, config: Config, *,
                       settings: dict[str, Any] | None = None,
                       diverged: dict[str, str] | None = None, base: dict | None = None,
                       requirements: list | None = None, problems: list | None = None,
                       record: dict | None = None, status: int = 0,
                       gimbal=None) -> dict[str, Any]:
    """The contract's object, with the paper's values (on the paper's chain), the settings,
    the health, the base motion's statistics, the requirements and the record beside it;
    ``gimbal`` (a ``GimbalModel``, None: the paper's) is described."""
    from ..files import json_safe
    from ..results.metrics import reduction_percent

    payload: dict[str, Any] = {
        "motion": motion_spec,
        "duration_s": float(duration),
        "controllers": figures,
    }
    if gimbal is not None:
        payload["gimbal"] = gimbal.describe()
    ok = {n: f for n, f in figures.items() if f.get("status", "ok") == "ok"}
    if "afsmc" in ok and "pid" in ok:
        payload["reduction_percent_afsmc_vs_pid"] = reduction_percent(
            ok["pid"]["mae"], ok["afsmc"]["mae"])
    if "tuned_afsmc" in ok and "tuned_pid" in ok:
        payload["reduction_percent_tuned_afsmc_vs_tuned_pid"] = reduction_percent(
            ok["tuned_pid"]["mae"], ok["tuned_afsmc"]["mae"])
    if gimbal is None or gimbal.paper_chain:
        payload["paper"] = {
            "table1_mae": {row: dict(values) for row, values in TABLE1_MAE.items()},
            "reduction_percent_simulation": dict(REDUCTION_PERCENT_SIMULATION),
            "reduction_percent_experiment": dict(REDUCTION_PERCENT_EXPERIMENT),
        }
    if settings is None:
        first = next(iter(results.values()))
        settings = {key: first.metadata.get(key) for key in ("step_s", "log_every", "plant",
                                                              "backend")}
    payload["settings"] = {**settings, "motion": motion.describe()}
    payload["exit_status"] = status
    payload["diverged"] = diverged or {}
    payload["requirements"] = requirements or []
    payload["problems"] = problems or []
    payload["base_motion"] = base
    if record is not None:
        payload["record"] = record
    return json_safe(payload)


def _e(value: float | None) -> str:
    return "-" if value is None else f"{value:.2e}"


def format_table(payload: dict[str, Any]) -> str:
    """The paper's Table 1 (columns Yaw, Pitch, Roll) with our rows beside its rows (on the
    paper's chain; on any other gimbal our rows alone, a column per joint in state order),
    then the per-joint figures, the diverged runs, the requirements, the health and the
    motion."""
    from ..results.requirements import summary_lines
    from ..results.tables import base_motion_lines, health_lines

    every = payload["controllers"]
    figures = {n: f for n, f in every.items() if f.get("status", "ok") == "ok"}
    motion = payload["motion"]
    short = motion_name(motion)
    paper = "paper" in payload
    joints = tuple(payload.get("gimbal", {}).get("joints", AXES))
    columns = PAPER_COLUMNS if paper else joints
    head = ["Algorithm", *(c.capitalize() + " [rad]" for c in columns)]
    rows: list[list[str]] = []
    for name, f in every.items():
        base, _, variant = name.partition("@")
        label = base.upper() + (f"@{variant}" if variant else "") + f" (ours, {short})"
        if name in figures:
            rows.append([label, *(_e(f["mae"][c]) for c in columns)])
        else:
            when = "" if f["diverged_at_s"] is None else f" at t = {f['diverged_at_s']:.4g} s"
            rows.append([label, f"diverged{when}", *([""] * (len(columns) - 1))])
        row = paper_row(name, short) if paper else None
        if row is not None:
            rows.append([f"  paper: {row}", *(_e(TABLE1_MAE[row][c]) for c in PAPER_COLUMNS)])
    gimbal = payload.get("gimbal")
    on = f", gimbal {gimbal['name']} ({gimbal['chain']})" if gimbal else ""
    shape = " (shaped as the paper's Table 1)" if paper else ""
    lines = [f"Mean absolute error, Eq. (43): {motion}, {payload['duration_s']:g} s{on}{shape}",
             *grid(head, rows), ""]

    if "reduction_percent_afsmc_vs_pid" in payload and paper:
        ours = payload["reduction_percent_afsmc_vs_pid"]
        head = ["Error reduction, AFSMC vs PID", *(c.capitalize() + " [%]" for c in PAPER_COLUMNS)]
        rows = [[f"ours ({short})", *("-" if ours[c] is None else f"{ours[c]:.0f}"
                                            for c in PAPER_COLUMNS)],
                *([[f"ours, both tuned ({short})",
                    *("-" if tuned[c] is None else f"{tuned[c]:.0f}" for c in PAPER_COLUMNS)]]
                  if (tuned := payload.get("reduction_percent_tuned_afsmc_vs_tuned_pid"))
                  else []),
                ["paper, simulation (boat)", *(f"{REDUCTION_PERCENT_SIMULATION[c]:.0f}"
                                        for c in PAPER_COLUMNS)],
                ["paper, experiments (boat)", *(f"{REDUCTION_PERCENT_EXPERIMENT[c]:.0f}"
                                         for c in PAPER_COLUMNS)]]
        lines += [*grid(head, rows), ""]

    if figures:
        head = [f"Ours, per joint [{', '.join(joints)}]", "RMSE [rad]", "max |e| [rad]",
                "torque RMS [N m]", "peak [N m]", "TV [N m/s]"]
        rows = []
        for name, f in figures.items():
            for axis in joints:
                rows.append([f"{name} {axis}", _e(f["rmse"][axis]),
                             _e(f["max_abs"][axis]), _e(f["torque_rms"][axis]),
                             _e(f["torque_peak"][axis]), _e(f["chattering"][axis])])
        lines += [*grid(head, rows), ""]
        initials = "/".join(j[0] for j in joints) if len({j[0] for j in joints}) == len(joints) \
            else "/".join(joints)
        head = ["Ours", *(f"pointing {label} [rad]" for _, label in POINTING),
                f"torque power > {next(iter(figures.values()))['hf_cutoff_hz']:g} Hz [%] "
                f"({initials})"]
        rows = []
        for name, f in figures.items():
            share = "/".join("-" if f["torque_hf_share"][a] is None
                             else f"{100 * f['torque_hf_share'][a]:.2g}" for a in joints)
            rows.append([name, *(_e(f[key]) for key, _ in POINTING), share])
        lines += [*grid(head, rows), ""]
        for name, f in figures.items():
            if "fuzzy_usage" in f:
                from ..analysis.fuzzy_usage import format_usage
                lines += [*format_usage(name, f["fuzzy_usage"]), ""]
    from .convergence import convergence_lines
    lines += convergence_lines(every)
    if "beside" in payload:
        lines += _beside_table(payload, joints)
    if "against" in payload:
        lines += _against_table(payload, joints)
    for name, why in payload.get("diverged", {}).items():
        lines.append(f"{name}: diverged: {why}")
    if payload.get("diverged"):
        lines.append("")
    if "hardware" in payload:
        lines.append("C@hardware: the embedded C controller, sampled, through the [hardware] sensors "
                     "and motor; errors against the true line of sight.")
    if payload.get("requirements"):
        lines += ["Requirements:", *(f"  {line}" for line in summary_lines(payload["requirements"])),
                  ""]
    health = {n: f.get("health") for n, f in figures.items() if f.get("health")}
    if health:
        lines += [*health_lines(health), ""]
    if payload.get("base_motion"):
        lines += [*base_motion_lines(payload["base_motion"]), ""]
    lines += [*legend_lines(payload), ""]
    if paper:
        lines.append("Paper values: Table 1 and Section 4 of the paper, whose simulation is driven "
                     "by a measured boat motion that is not published; ours are synthetic or your "
                     "log.")
    record = payload.get("record")
    if record is not None:
        lines.append(f"Produced by {record['tool']['name']} {record['tool']['version']} (generated "
                     f"code {record['generated']['stamp']}): {record['command_line']}; the whole "
                     f"record is in the JSON (`isp compare --from-record compare.json` reruns it).")
    return "\n".join(lines) + "\n"


def _signed(value: float | None, percent: bool = False) -> str:
    if value is None:
        return "-"
    return f"{value:+.3g}" if percent else f"{value:+.2e}"


def _load_keys(payload: dict[str, Any]) -> tuple[str, str]:
    """The keys of ``beside.load_torque_rms[C]``: the gimbals' names, or main/beside when
    both gimbals bear one name."""
    main, beside = payload["gimbal"]["name"], payload["beside"]["gimbal"]["name"]
    return (main, beside) if main != beside else ("main", "beside")


def _gimbal_labels(payload: dict[str, Any]) -> tuple[str, str]:
    """The two gimbals' names in the text, told apart when they are one name."""
    main, beside = payload["gimbal"]["name"], payload["beside"]["gimbal"]["name"]
    return (main, beside) if main != beside else (f"{main} (main)", f"{beside} (beside)")


def _difference_grids(title: str, labels: tuple[str, str], pairs: dict[str, tuple[dict, dict]],
                      differences: dict[str, dict], joints: tuple[str, ...],
                      load: tuple[list[str], Any] | None = None) -> list[str]:
    """MAE and torque RMS per controller and joint, then the pointing figures per
    controller, of two sets of figures side by side with their difference (second
    minus first) absolute and in percent of the first; ``pairs``: controller ->
    (first, second) figures; ``load``: (its head cells, (controller, joint) -> cells)
    added to the torque table."""
    first, second = labels
    lines: list[str] = []
    for figure, label, unit in (("mae", "MAE", "rad"), ("torque_rms", "torque RMS", "N m")):
        head = [title, f"{label} {first} [{unit}]", f"{label} {second} [{unit}]",
                f"diff [{unit}]", "diff [%]"]
        extra = load is not None and figure == "torque_rms"
        if extra:
            head += load[0]
        rows = []
        for name, (a, b) in pairs.items():
            change = differences[name][figure]
            for j in joints:
                row = [f"{name} {j}", _e(a[figure][j]), _e(b[figure][j]),
                       _signed(change[j]["absolute"]), _signed(change[j]["percent"], True)]
                rows.append(row + (load[1](name, j) if extra else []))
        lines += [*grid(head, rows), ""]
    head = [title, f"pointing {first} [rad]", f"pointing {second} [rad]", "diff [rad]",
            "diff [%]"]
    rows = []
    for name, (a, b) in pairs.items():
        for figure, label in POINTING:
            change = differences[name][figure]
            rows.append([f"{name} {label}", _e(a[figure]), _e(b[figure]),
                         _signed(change["absolute"]), _signed(change["percent"], True)])
    return [*lines, *grid(head, rows)]


def _beside_table(payload: dict[str, Any], joints: tuple[str, ...]) -> list[str]:
    """Both gimbals' MAE, torque RMS and pointing per controller (and joint), the second
    minus the main one, absolute and in percent of the main one's, and the load torque."""
    main, beside = _gimbal_labels(payload)
    main_key, beside_key = _load_keys(payload)
    loads = payload["beside"]["load_torque_rms"]
    pairs = {name: (payload["controllers"][name], theirs)
             for name, theirs in payload["beside"]["controllers"].items()}
    load = ([f"load RMS {main} [N m]", f"load RMS {beside} [N m]"],
            lambda name, j: [_e(loads[name][main_key][j]), _e(loads[name][beside_key][j])])
    return [*_difference_grids(f"{beside} beside {main}", (main, beside), pairs,
                               payload["beside"].get("difference", {}), joints, load),
            "Load: the joint torque that holds each gimbal against the specific force on its "
            "off-centre masses at the angles flown (gravity, the base's heave, sway and surge, "
            "the swing of O); the same controllers fly both gimbals.", ""]


def _against_table(payload: dict[str, Any], joints: tuple[str, ...]) -> list[str]:
    """This comparison's MAE, torque RMS and pointing beside an earlier one's, and the
    differences (this minus the earlier), absolute and in percent of the earlier one's."""
    against = payload["against"]
    pairs = {name: (earlier, payload["controllers"][name])
             for name, earlier in against["controllers"].items()}
    lines = _difference_grids(f"against {against['source']}", ("earlier", "now"), pairs,
                              against["difference"], joints)
    if against.get("command_line"):
        lines.append(f"Earlier: {against['command_line']}")
    if against["not_in_both"]:
        lines.append(f"In one of the two only: {', '.join(against['not_in_both'])}")
    return [*lines, ""]


#: The pointing figures of the tables: (key in a controller's figures, label).
POINTING = (("pointing_error_mean", "mean"), ("pointing_error_rms", "RMS"),
            ("pointing_error_max", "max"))


def legend_lines(payload: dict[str, Any]) -> list[str]:
    """What the tables' abbreviations and units mean, once, for the tables ``payload``
    prints (the definitions: :mod:`isp_codegen.results.metrics`, ``results.health``)."""
    every = payload["controllers"]
    figures = [f for f in every.values() if f.get("status", "ok") == "ok"]
    lines = ["Legend: e = q - q_ref, a joint's tracking error [rad]; tau, its torque [N m]; "
             "n logged samples over T seconds.",
             "  MAE, Eq. (43): mean absolute error, sum |e| / n (the paper's Eq. (43)) [rad]."]
    if "reduction_percent_afsmc_vs_pid" in payload and "paper" in payload:
        lines.append("  Error reduction: 100 (1 - MAE of AFSMC / MAE of PID) per joint [%].")
    if figures:
        cutoff = figures[0]["hf_cutoff_hz"]
        lines += [
            "  RMSE: sqrt(sum e^2 / n) [rad]; max |e|: the largest |e| [rad].",
            "  torque RMS: sqrt(mean tau^2); peak: max |tau|; both over every integration "
            "step [N m].",
            "  TV [N m/s]: the torque's total variation per second, sum |tau_(i+1) - tau_i| / T "
            "(a smooth torque of amplitude A at f Hz scores 4 A f; chattering adds to it).",
            f"  torque power > {cutoff:g} Hz: share of the torque's power above "
            f"metrics.hf_cutoff [%], per joint in the order given.",
            "  pointing: the angle between the camera's actual and desired lines of sight "
            "[rad] (roll about the line of sight does not move it): mean, RMS = sqrt(mean "
            "angle^2), max."]
    if any("fuzzy_usage" in f for f in figures):
        lines.append("  fuzzy sets NB, NM, ZO, PM, PB: negative big .. positive big, of the "
                     "sliding variable s [rad/s]; linear: near s = 0, where the law is a PD; "
                     "saturated: beyond the outer sets; sigma, f: the adaptive gains.")
    if "against" in payload:
        lines.append("  against: diff is this comparison's figure minus the earlier one's; "
                     "diff [%]: in percent of the earlier one's ('-' where that is zero).")
    if "beside" in payload:
        main, beside = _gimbal_labels(payload)
        lines.append(f"  diff: the figure on {beside} minus that on {main}; diff [%]: in "
                     f"percent of {main}'s ('-' where that is zero); load RMS: the RMS of the "
                     f"load torque [N m].")
    if any(f.get("health") for f in figures):
        lines += [
            "  Run health: at limit: share of the time the torque is at its limit [%] "
            "('-': no limit); power > cutoff: as torque power above.",
            "  swings [1/s]: full swings of the torque per second, TV / (2 std of tau); "
            "oscillation: chattering (swinging inside the limits) or limit_cycle (at them).",
            "  q_ref span: the reference's smallest..largest angle [deg]; range: the joint's "
            "stops, health.joint_range_deg [deg]."]
    if payload.get("base_motion"):
        lines.append("  Base motion: roll/p, pitch/q, yaw/r: the base's attitude angles and "
                     "body rates p, q, r about x, y, z of B; RMS about zero.")
    return lines


def metrics_rows(payload: dict[str, Any]) -> list[list[Any]]:
    """One row per controller and joint (see :data:`METRICS_COLUMNS`)."""
    rows = []
    joints = tuple(payload.get("gimbal", {}).get("joints", AXES))
    for name, f in payload["controllers"].items():
        for axis in joints:
            row: list[Any] = []
            for column, _, _, path in METRICS_COLUMNS:
                if column == "controller":
                    row.append(name)
                elif column == "joint":
                    row.append(axis)
                elif column == "status":
                    row.append(f.get("status", "ok"))
                elif column == "problems":
                    kinds = [p["kind"] for p in (f.get("health") or {}).get("problems", [])
                             if axis in p["where"]]
                    row.append(";".join(kinds))
                elif f.get("status", "ok") != "ok":
                    row.append("")
                else:
                    value: Any = f
                    for key in path:
                        value = value[axis if key is _JOINT else key]
                    row.append("" if value is None else value)
            rows.append(row)
    return rows
