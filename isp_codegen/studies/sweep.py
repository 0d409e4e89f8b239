"""Many closed-loop runs, Monte Carlo and grids over any config key, on Dask (`isp sweep`).

The sweep file (TOML)::

    [sweep]
    controllers = ["afsmc", "pid"]   # any of afsmc, pid, smc
    motion = "boat"                  # sine, boat or csv:PATH (relative to this file)
    duration = 10.0                  # [s] of each run
    runs = 100                       # Monte Carlo draws, per controller and grid point
    seed = 1                         # draw d uses numpy's default_rng([seed, d])
    config = "base.toml"             # optional: the config the runs start from
                                     # (relative to this file; default: the paper's)
    skip = 0.0                       # optional: [s] left out of the metrics
                                     # (default: the config's [metrics] skip)
    gimbal = "pan-tilt"              # optional: a preset or a gimbal file (relative to
                                     # this file) that every run flies; default: the
                                     # paper's functions

    [sweep.vary]                     # config key = a distribution, drawn per run
    "gimbal.inertia" = { scale_uniform = 0.2 }      # each body's moments x (1 + U(-0.2, 0.2))
    "gimbal.coulomb" = { uniform = [0.005, 0.02] }  # each component U(0.005, 0.02)
    "motion.boat.seed" = { integers = [0, 1000] }   # an integer in [0, 1000], both ends
    "afsmc.c.2" = { normal = [30.0, 2.0] }          # one component: mean, standard deviation

    [sweep.grid]                     # config key = the values of a full-factorial grid
    "afsmc.a" = [[0.5, 0.5, 0.5], [1.0, 1.0, 1.0]]

A key is varied once: a grid key and a drawn key may not overlap (``afsmc.c`` and
``afsmc.c.2`` set the same value).

With ``gimbal``, the runs fly that gimbal with its default gains unless the
config sets them, and keys ``joint.<joint>.<field>[.i]`` vary its bodies
(``joint.tilt.mass``, ``joint.tilt.com.0``, ``joint.pan.inertia.2``; see
:mod:`isp_codegen.studies.sweep_bodies`, which also says why a drawn body needs no new
compile). The ``gimbal.*`` keys are the paper's bodies: the paper's functions' and
the ``paper`` preset's.

Keys are the configuration file's keys (``isp config`` prints them all), a
vector or matrix key optionally followed by the index of one component
(``afsmc.c.2``, ``afsmc.gamma.0.1``). Distributions: ``uniform = [lo, hi]``,
``normal = [mean, std]``, ``log_uniform = [lo, hi]`` (lo > 0), ``integers =
[lo, hi]`` (inclusive), ``choice = [v, ...]``, and relative to the starting
config's value x, ``relative_uniform = r`` (x (1 + U(-r, r))) and
``relative_normal = r`` (x (1 + N(0, r))). On a vector key each component is
drawn on its own. The whole-body distributions ``scale_uniform = r`` (0 <= r < 1)
and ``scale_normal = r`` draw one factor 1 + U(-r, r) (1 + N(0, r), kept above
zero) per body and scale all its components by it (:func:`scale_groups`: the
paper's ``gimbal.inertia`` holds three bodies, ``joint.<joint>.inertia`` one),
so a drawn body keeps the triangle inequality and a positive definite tensor:
the way to say "inertia +-20 %". ``relative_uniform`` on an inertia scales each
moment on its own, and on bodies near a flat plate (the paper's yaw body is
within 6 % of one) breaks the triangle inequality in a large share of the
draws, each an ``invalid`` row. A grid's values are whole values of the key.

A worker flies a sweep's runs of one controller in batches of ``loop.batch.LANES``
(:func:`fly_tasks`): runs that share a step and a loop's structure step together
across SIMD lanes, each with its own bodies, gains and sea, and their rows agree with
the runs flown alone to ``loop.batch.BATCH_RTOL`` (``run_sweep(lanes=1)`` flies each
alone; ``loop.batch`` says why and how far they differ).

Runs are numbered grid point by grid point, draw by draw, controller by
controller: run = (g * runs + d) * len(controllers) + c. Draw d is the same for
every controller and grid point (common random numbers), so controllers are
compared on the same gimbals and seas.

Output folder: ``runs.csv`` (one row per run, written as each run arrives; at the
end rewritten in run order), ``runs.parquet`` (the same table, where pyarrow is
installed), ``summary.json`` (each metric's distribution per controller, and
per grid point, and under ``sensitivity`` each metric's varied parameters ranked by
Spearman's rank correlation: :mod:`isp_codegen.studies.sweep_sensitivity`),
``mae_distributions.png``, ``pointing.png`` (the pointing error's mean and maximum
per controller), ``sensitivity.png`` (a tornado of rho per metric, when the sweep
varies something), ``timing.json`` (wall time, runs per
second, the cost of a run inside its worker and Dask's overhead per run) and
``sweep.json`` (the sweep as read, which ``--resume`` checks). An interrupted
sweep keeps the rows that finished; ``--resume`` runs only the others and ends
with the same table as an uninterrupted sweep.

Columns of runs.csv: ``run``, ``controller``, ``grid_point``, ``draw``, every
varied key's components (``gimbal.inertia.0`` ...), then, for each joint of the
flown gimbal (``roll``, ``pitch``, ``yaw`` on the paper's), ``mae_<joint>``,
``rmse_<joint>``, ``max_abs_<joint>``, ``torque_rms_<joint>``,
``pointing_mean``, ``pointing_rms``, ``pointing_max``, and ``status`` ("ok", "diverged" or
"invalid": a draw the configuration or the gimbal file's checks refuse, such as
a negative inertia) with ``message``. The figure has one panel per joint.
:func:`run_config` gives the config that reproduces a row with ``isp simulate``
(``isp sweep FILE --config-of RUN`` prints it and the command), and
:func:`run_gimbal_toml` the gimbal file of its drawn bodies (``--gimbal-of RUN``).
"""
from __future__ import annotations

import csv
import io
import itertools
import json
import math
import os
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Config, config_from_dict, default_config, load_config
from ..errors import SimulationDiverged, UserError
from ..files import atomic_write, ensure_folder, json_safe, write_text_atomic
from ..params import AXES, CONTROLLERS
from ..reading import read_toml
from . import sweep_bodies as bodies
from . import sweep_sensitivity as sensitivity

DISTRIBUTIONS = ("uniform", "normal", "log_uniform", "integers", "choice", "relative_uniform",
                 "relative_normal", "scale_uniform", "scale_normal")
#: The whole-body distributions: one factor per body (see :func:`scale_groups`).
SCALE_DISTRIBUTIONS = ("scale_uniform", "scale_normal")
#: Moments of each body in the paper's ``gimbal.inertia`` (I_Rx, I_Ry, I_Rz, I_Px, ...).
_PAPER_MOMENTS_PER_BODY = 3
_SWEEP_KEYS = ("controllers", "motion", "duration", "runs", "seed", "config", "skip", "gimbal")
_PER_JOINT_METRICS = ("mae", "rmse", "max_abs", "torque_rms")


def metric_columns(joints: tuple[str, ...]) -> tuple[str, ...]:
    """The metrics' columns of runs.csv for these joints (state order)."""
    return tuple([f"{m}_{joint}" for m in _PER_JOINT_METRICS for joint in joints]
                 + ["pointing_mean", "pointing_rms", "pointing_max"])


#: The metrics' columns on the paper's gimbal.
METRIC_COLUMNS = metric_columns(AXES)
STATUS_COLUMNS = ("status", "message")
#: How long to wait for the scheduler of --scheduler to answer [s].
SCHEDULER_TIMEOUT_S = 20.0


@dataclass(frozen=True)
class Sweep:
    """A sweep file, read and checked (see the module docstring)."""

    controllers: tuple[str, ...]
    motion: str
    duration: float
    runs: int
    seed: int
    skip: float
    base: dict[str, Any]                     # the starting config, as plain TOML tables
    vary: dict[str, tuple[str, Any]]         # key -> (distribution, its argument)
    grid: dict[str, list[Any]]               # key -> values
    source: str = ""
    shapes: dict[str, tuple[int, ...]] = field(default_factory=dict)  # key -> value shape
    #: The gimbal flown: a preset's name or a file's absolute path; None: the paper preset
    #: (its bodies the config's [gimbal]). Its file's sha256, and its bodies as the joint
    #: keys reach them.
    gimbal: str | None = None
    gimbal_hash: str = ""
    joint_tables: dict[str, Any] = field(default_factory=dict)
    #: The body components the joint keys vary (sweep_bodies.free_components).
    free: dict[str, list[bool]] = field(default_factory=dict)

    @property
    def model(self):
        """The flown ``GimbalModel`` (its varied body components freed); the paper preset
        when the sweep names no gimbal."""
        if self.gimbal is None:
            from ..gimbal.gimbal_model import paper_model
            return paper_model()
        return bodies.flown_model(self.gimbal, self.free, self.gimbal_hash)

    @property
    def joints(self) -> tuple[str, ...]:
        """Joint names in state order: what the metrics' columns and panels are named by."""
        return self.model.joints

    @property
    def tree(self) -> dict[str, Any]:
        """What the keys reach: the starting config's tables and the gimbal's joints."""
        return {**self.base, **self.joint_tables}

    @property
    def grid_points(self) -> list[dict[str, Any]]:
        keys = list(self.grid)
        return [dict(zip(keys, values)) for values in itertools.product(*self.grid.values())]

    @property
    def n_runs(self) -> int:
        return len(self.grid_points) * self.runs * len(self.controllers)

    def parameter_columns(self) -> list[str]:
        """The varied keys' columns of runs.csv: every component, grid keys first."""
        return [column for key in [*self.grid, *self.vary]
                for column in _component_columns(key, self.shapes[key])]

    def columns(self) -> list[str]:
        return ["run", "controller", "grid_point", "draw", *self.parameter_columns(),
                *metric_columns(self.joints), *STATUS_COLUMNS]

    def describe(self) -> dict[str, Any]:
        """The sweep as JSON (what ``--resume`` compares)."""
        described = {"controllers": list(self.controllers), "motion": self.motion,
                     "duration": self.duration, "runs": self.runs, "seed": self.seed,
                     "skip": self.skip, "vary": {k: list(v) for k, v in self.vary.items()},
                     "grid": self.grid, "base": self.base}
        if self.gimbal is not None:  # the paper's functions' sweeps describe as they did
            described.update(gimbal=self.gimbal, gimbal_sha256=self.gimbal_hash)
        return json_safe(described)


# --- reading ---------------------------------------------------------------------------

def load_sweep(path: Path, gimbal: str | None = None) -> Sweep:
    """Read and check a sweep file; UserError naming the file and the key otherwise.

    ``gimbal``: a preset's name or a gimbal file (a path from the current folder, as
    every command's ``--gimbal``) flown in place of the file's ``sweep.gimbal``.
    """
    path = Path(path)
    data, _ = read_toml(path, "sweep file")
    if gimbal is not None and isinstance(data.get("sweep"), dict):
        from ..gimbal.gimbal_file import is_preset

        data["sweep"]["gimbal"] = gimbal if is_preset(gimbal) else str(Path(gimbal).resolve())
    return sweep_from_dict(data, path.parent, source=str(path))


def sweep_from_dict(data: dict[str, Any], folder: Path = Path("."), source: str = "<sweep>"
                    ) -> Sweep:
    """A :class:`Sweep` from the parsed TOML; relative paths are taken from ``folder``."""
    def fail(problem: str):
        raise UserError(f"{source}: {problem}")

    if set(data) != {"sweep"}:
        fail("a sweep file has one table, [sweep] (with [sweep.vary] and [sweep.grid])")
    table = dict(data["sweep"])
    vary_table = table.pop("vary", {})
    grid_table = table.pop("grid", {})
    for key in table:
        if key not in _SWEEP_KEYS:
            fail(f"unknown key sweep.{key} (known: {', '.join(_SWEEP_KEYS + ('vary', 'grid'))})")
    controllers = table.get("controllers", list(CONTROLLERS))
    if not (isinstance(controllers, list) and controllers
            and all(c in CONTROLLERS for c in controllers)) or len(set(controllers)) != len(controllers):
        fail(f"sweep.controllers must be a list of distinct names among {', '.join(CONTROLLERS)}")
    motion = table.get("motion", "boat")
    if not isinstance(motion, str):
        fail("sweep.motion must be a string: sine, boat or csv:PATH")
    if motion.startswith("csv:"):
        motion = "csv:" + str((folder / motion[4:]).resolve())
        from ..reading import require_regular_file

        require_regular_file(Path(motion[4:]), f"IMU log (sweep.motion of {source})")
    duration = _positive(table.get("duration", 10.0), "sweep.duration", fail)
    runs = table.get("runs", 1)
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        fail(f"sweep.runs must be a positive integer, got {runs!r}")
    if runs > MAX_RUNS:
        fail(f"sweep.runs = {runs} is more than a sweep holds ({MAX_RUNS}; each run is a row "
             f"and a task in memory)")
    seed = table.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        fail(f"sweep.seed must be a non-negative integer, got {seed!r}")
    gimbal = model = None
    if "gimbal" in table:
        from ..gimbal.gimbal_model import gimbal_model

        gimbal = bodies.resolve_gimbal(table["gimbal"], folder, fail)
        model = gimbal_model(gimbal)
    if "config" in table:
        base_config = load_config(folder / table["config"], gimbal=model)
    else:
        base_config = Config() if model is None else default_config(model)
    # The starting config's [metrics] skip unless the sweep sets its own.
    skip = table.get("skip", base_config.metrics.skip)
    if isinstance(skip, bool) or not isinstance(skip, (int, float)) or not 0 <= skip < duration:
        fail(f"sweep.skip must be in [0, duration), got {skip!r}")
    base = base_config.to_dict()
    if model is not None and not model.is_paper:
        base.pop("gimbal")   # its bodies are its file's (config_from_dict refuses [gimbal])
    joint_tables = {} if model is None or model.is_paper else \
        bodies.joint_tables(model.description)
    tree = {**base, **joint_tables}
    if not isinstance(vary_table, dict) or not isinstance(grid_table, dict):
        fail("sweep.vary and sweep.grid must be tables")
    bodies.check_keys_for(model, [*grid_table, *vary_table], fail)

    shapes: dict[str, tuple[int, ...]] = {}
    for key in [*grid_table, *vary_table]:
        shapes[key] = np.shape(_get(tree, key, source))
    for key, spec in vary_table.items():
        leaf = np.ravel(np.asarray(_get(tree, key, source), dtype=object))[0]
        kind = next(iter(spec)) if isinstance(spec, dict) and len(spec) == 1 else None
        if isinstance(leaf, (bool, str)) and kind != "choice":
            fail(f"sweep.vary.{key} holds {type(leaf).__name__} values: use choice = [...]")
        if isinstance(leaf, int) and not isinstance(leaf, bool) \
                and kind not in ("integers", "choice"):
            fail(f"sweep.vary.{key} is an integer key: use integers = [lo, hi] or choice")
    keys = [*grid_table, *vary_table]   # a key in both is one key twice
    for a, b in itertools.combinations(keys, 2):
        if a == b or a.startswith(b + ".") or b.startswith(a + "."):
            fail(f"{a} and {b} set the same value: a key is varied once")
    vary = {key: _distribution(key, spec, shapes[key], fail) for key, spec in vary_table.items()}
    grid = {}
    for key, values in grid_table.items():
        if not isinstance(values, list) or not values:
            fail(f"sweep.grid.{key} must be a non-empty list of values")
        for value in values:
            if np.shape(value) != shapes[key]:
                fail(f"sweep.grid.{key}: {value!r} is not shaped like the key's value "
                     f"{_shape_words(shapes[key])}")
        grid[key] = values
    free = {} if model is None or model.is_paper else \
        bodies.free_components(model.description, keys)
    sweep = Sweep(tuple(controllers), motion, float(duration), runs, seed, float(skip), base,
                  vary, grid, source, shapes, gimbal=gimbal,
                  gimbal_hash="" if model is None else model.description.content_hash,
                  joint_tables=joint_tables, free=free)
    check_memory(sweep, fail)
    # Every grid point must make a config that loads and a gimbal that is one (a grid
    # value of the wrong type or without physical sense stops here); a draw that makes
    # no sense is a run of status "invalid" instead, so one unlucky draw does not stop
    # a sweep.
    for g, point in enumerate(sweep.grid_points):
        config, joints = _with_values(sweep, point)
        where = f"{source} (grid point {g}: {point})"
        config_from_dict(config, source=where, gimbal=sweep.model)
        if joints:
            bodies.drawn_gimbal(model.description, joints, source=where)
    return sweep


#: Most draws a sweep file may ask for (sweep.runs), before the memory check below.
MAX_RUNS = 10_000_000
#: Memory one run takes while a sweep is under way [bytes], measured with tracemalloc
#: and Dask's scheduler: its plan and task (the drawn values, about 2 kB), its future
#: and the scheduler's task state (about 8 kB), its row of runs.csv held for the
#: summary (about 3 kB), rounded up.
BYTES_PER_RUN = 16 * 1024
#: Share of the machine's available memory a sweep's runs may take.
MEMORY_SHARE = 0.5


def available_memory() -> int | None:
    """Bytes of memory available to this process now (Linux's MemAvailable, else the
    physical memory), or None when unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return None


def check_memory(sweep: Sweep, fail, available: int | None = None) -> None:
    """Refuse, before anything is drawn or flown, a sweep whose runs would take more than
    MEMORY_SHARE of the available memory (``available`` bytes; default: now's)."""
    available = available_memory() if available is None else available
    needed = sweep.n_runs * BYTES_PER_RUN
    if available is not None and needed > MEMORY_SHARE * available:
        fail(f"{sweep.n_runs} runs ({len(sweep.controllers)} controllers x "
             f"{len(sweep.grid_points)} grid points x {sweep.runs} draws) need about "
             f"{needed / 2**30:.3g} GiB while under way, more than half of the "
             f"{available / 2**30:.3g} GiB available: split the sweep")


def _positive(value, key, fail) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 \
            or not math.isfinite(value):
        fail(f"{key} must be a positive number, got {value!r}")
    return float(value)


def _shape_words(shape: tuple[int, ...]) -> str:
    return "(a number)" if not shape else f"(shape {shape})"


def _split_key(key: str, source: str) -> tuple[list[str], list[int]]:
    parts = key.split(".")
    names, indices = [], []
    for part in parts:
        if part.isdigit() and names:
            indices.append(int(part))
        elif indices:
            raise UserError(f"{source}: {key}: an index must come last")
        else:
            names.append(part)
    return names, indices


def _get(base: dict[str, Any], key: str, source: str) -> Any:
    """The starting value of a config key (a number, a string or nested lists)."""
    names, indices = _split_key(key, source)
    node: Any = base
    for depth, name in enumerate(names):
        if not isinstance(node, dict) or name not in node:
            where = ".".join(names[:depth]) or "the configuration"
            known = ", ".join(node) if isinstance(node, dict) else "none"
            raise UserError(f"{source}: {key}: no key {name!r} in {where} (known: {known})")
        node = node[name]
    if isinstance(node, dict):
        raise UserError(f"{source}: {key} is a section, not a value (name one of its keys)")
    for index in indices:
        if not isinstance(node, list) or not 0 <= index < len(node):
            raise UserError(f"{source}: {key}: index {index} is out of range")
        node = node[index]
    return node


def _set(config: dict[str, Any], key: str, value: Any) -> None:
    names, indices = _split_key(key, key)
    node = config
    for name in names[:-1]:
        node = node[name]
    if not indices:
        node[names[-1]] = value
        return
    node = node[names[-1]]
    for index in indices[:-1]:
        node = node[index]
    node[indices[-1]] = value


def _distribution(key: str, spec: Any, shape: tuple[int, ...], fail) -> tuple[str, Any]:
    if not isinstance(spec, dict) or len(spec) != 1:
        fail(f"sweep.vary.{key} must be one distribution, e.g. {{ uniform = [0.0, 1.0] }}")
    (name, arg), = spec.items()
    if name not in DISTRIBUTIONS:
        fail(f"sweep.vary.{key}: unknown distribution {name!r} (known: {', '.join(DISTRIBUTIONS)})")
    is_number = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)
    if name in ("relative_uniform", "relative_normal"):
        if not is_number(arg) or arg < 0:
            fail(f"sweep.vary.{key}: {name} takes one non-negative number, got {arg!r}")
    elif name in SCALE_DISTRIBUTIONS:
        # A factor 1 + r U(-1, 1) must stay positive: a body scaled by zero or less is none.
        if not is_number(arg) or not 0 <= arg < 1:
            fail(f"sweep.vary.{key}: {name} takes one number in [0, 1), got {arg!r}")
    elif name == "choice":
        if not isinstance(arg, list) or not arg:
            fail(f"sweep.vary.{key}: choice takes a non-empty list of values")
    else:
        if not (isinstance(arg, list) and len(arg) == 2 and all(map(is_number, arg))):
            fail(f"sweep.vary.{key}: {name} takes two numbers, got {arg!r}")
        lo, hi = arg
        if name == "normal" and hi < 0:
            fail(f"sweep.vary.{key}: normal's standard deviation must not be negative")
        if name in ("uniform", "log_uniform", "integers") and hi < lo:
            fail(f"sweep.vary.{key}: {name} needs lo <= hi, got {arg!r}")
        if name == "log_uniform" and lo <= 0:
            fail(f"sweep.vary.{key}: log_uniform needs lo > 0")
        if name == "integers" and not all(isinstance(v, int) for v in arg):
            fail(f"sweep.vary.{key}: integers takes two integers, got {arg!r}")
    return name, arg


# --- the runs -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Run:
    """One run of the sweep: its number, controller, grid point and draw."""

    run: int
    controller: str
    grid_point: int
    draw: int


def plan(sweep: Sweep) -> list[Run]:
    """Every run, in run order (see the module docstring)."""
    runs = []
    for g in range(len(sweep.grid_points)):
        for d in range(sweep.runs):
            for controller in sweep.controllers:
                runs.append(Run(len(runs), controller, g, d))
    return runs


def draw_values(sweep: Sweep, draw: int) -> dict[str, Any]:
    """The varied keys' values of draw ``draw``: the same for every controller and grid point."""
    rng = np.random.default_rng([sweep.seed, draw])
    out = {}
    for key, (name, arg) in sweep.vary.items():
        shape = sweep.shapes[key]
        base = np.asarray(_get(sweep.tree, key, sweep.source))
        if name == "uniform":
            value = rng.uniform(arg[0], arg[1], shape)
        elif name == "normal":
            value = rng.normal(arg[0], arg[1], shape)
        elif name == "log_uniform":
            value = np.exp(rng.uniform(math.log(arg[0]), math.log(arg[1]), shape))
        elif name == "integers":
            value = rng.integers(arg[0], arg[1], shape, endpoint=True)
        elif name == "choice":
            value = np.asarray(arg, dtype=object)[rng.integers(0, len(arg), shape)]
        elif name == "relative_uniform":
            value = base * (1 + rng.uniform(-arg, arg, shape))
        elif name == "relative_normal":
            value = base * (1 + rng.normal(0, arg, shape))
        else:  # scale_uniform, scale_normal: one factor per body
            groups = scale_groups(key, shape)
            factor = 1 + (rng.uniform(-arg, arg, groups) if name == "scale_uniform"
                          else _positive_normal(rng, arg, groups))
            value = (base.reshape(groups, -1) * factor[:, None]).reshape(shape)
        out[key] = _plain(value)
    return out


#: A scale_normal factor 1 + N(0, r) is drawn again while it is below this: a body
#: scaled by zero or less is none (at r = 0.2 that is a 5-sigma draw, about 3e-7).
_SMALLEST_SCALE = 1e-3


def _positive_normal(rng: np.random.Generator, r: float, n: int) -> np.ndarray:
    """n draws of N(0, r), each drawn again while 1 + it < _SMALLEST_SCALE."""
    out = rng.normal(0.0, r, n)
    while np.any(low := 1 + out < _SMALLEST_SCALE):
        out[low] = rng.normal(0.0, r, int(np.sum(low)))
    return out


def scale_groups(key: str, shape: tuple[int, ...]) -> int:
    """How many bodies a whole-body distribution (``scale_uniform``, ``scale_normal``) on
    ``key`` scales, each by its own factor: the paper's ``gimbal.inertia`` holds three
    bodies' moments (one factor per body: I_R*, I_P*, I_Y*), a matrix key one body a
    row, any other key one body (``joint.tilt.inertia``: its six components, products
    of inertia too, by one factor).

    A positive factor times an inertia tensor is positive definite and keeps the
    triangle inequality when the tensor does, which scaling each moment on its own
    (``relative_uniform``) does not.
    """
    if key == "gimbal.inertia" and shape == (3 * _PAPER_MOMENTS_PER_BODY,):
        return 3
    if len(shape) == 2:
        return shape[0]
    return 1


def _plain(value: Any) -> Any:
    """numpy scalars and arrays as TOML-able Python values."""
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value] if value.ndim else _plain(value[()])
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def run_values(sweep: Sweep, grid_point: int, draw: int) -> dict[str, Any]:
    """Every varied key's value in one run: its grid point's, then its draw's."""
    return {**sweep.grid_points[grid_point], **draw_values(sweep, draw)}


def _with_values(sweep: Sweep, values: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(config tables, joint tables) of the sweep's start with ``values`` set; the joint
    tables are {} when no joint key is among them (the gimbal's file as it is)."""
    config = json.loads(json.dumps(sweep.base))   # deep copies of plain data
    joints = json.loads(json.dumps(sweep.joint_tables))
    for key, value in values.items():
        _set(joints if bodies.is_joint_key(key) else config, key, value)
    return config, joints if any(map(bodies.is_joint_key, values)) else {}


def run_overrides_config(sweep: Sweep, grid_point: int, draw: int) -> dict[str, Any]:
    """The plain config tables of one run: the starting config with its values set."""
    config = _with_values(sweep, run_values(sweep, grid_point, draw))[0]
    # The run's figures leave out the sweep's skip: so does `isp simulate` with this config.
    config.setdefault("metrics", {})["skip"] = sweep.skip
    return config


def run_joint_tables(sweep: Sweep, grid_point: int, draw: int) -> dict[str, Any]:
    """The gimbal's bodies in one run (``sweep_bodies.joint_tables``' form); {} when the
    sweep varies none (the gimbal's file as it is)."""
    return _with_values(sweep, run_values(sweep, grid_point, draw))[1]


def run_config(sweep: Sweep, run: int) -> Config:
    """The configuration that reproduces run ``run`` with ``isp simulate`` (with
    ``--gimbal`` the sweep's gimbal, or the file of :func:`run_gimbal_toml`)."""
    r = plan(sweep)[run]
    return config_from_dict(run_overrides_config(sweep, r.grid_point, r.draw),
                            source=f"{sweep.source} (run {run})", gimbal=sweep.model)


def run_gimbal_toml(sweep: Sweep, run: int) -> str | None:
    """The gimbal file of run ``run``'s drawn bodies (``isp simulate --gimbal`` flies it);
    None when the sweep varies no body. UserError for a body no body can be."""
    r = plan(sweep)[run]
    joints = run_joint_tables(sweep, r.grid_point, r.draw)
    if not joints:
        return None
    return bodies.drawn_gimbal_toml(sweep.model.description, joints,
                                    source=f"{sweep.source} (run {run})")


@dataclass(frozen=True)
class Task:
    """What a worker needs for one run (plain data: cheap to send)."""

    run: Run
    config: dict[str, Any]
    values: dict[str, Any]
    motion: str
    duration: float
    skip: float
    #: The gimbal (Sweep.gimbal, .free, .gimbal_hash) and the run's bodies ({}: its file's).
    gimbal: str | None = None
    free: dict[str, list[bool]] = field(default_factory=dict)
    gimbal_hash: str = ""
    joints: dict[str, Any] = field(default_factory=dict)


def task_spec(task: Task):
    """(RunSpec, motion, Config, GimbalModel) of one task's run."""
    from ..gimbal.gimbal_model import gimbal_model
    from ..loop.plant_elements import plant_parameters
    from ..loop.run_spec import RunSpec
    from ..motion import motion_from_spec

    model = gimbal_model(None) if task.gimbal is None else \
        bodies.flown_model(task.gimbal, task.free, task.gimbal_hash)
    config = config_from_dict(task.config, source=f"run {task.run.run}", gimbal=model)
    drawn = None
    if task.joints:
        description = bodies.drawn_gimbal(model.description, task.joints,
                                          source=f"run {task.run.run}")
        drawn = {**description.parameters(), **plant_parameters(description)}
    motion = motion_from_spec(task.motion, config)
    spec = RunSpec.build(task.run.controller, config, duration=task.duration, motion=motion,
                         gimbal=model, bodies=drawn)
    return spec, motion, config, model


def step_convergence(sweep: Sweep) -> dict[str, Any]:
    """Each controller's first run (its first grid point and draw) flown at its step and
    at half of it (``studies.convergence.step_convergence``, over ``[health]
    convergence_window``): {controller: convergence} ({} when ``[health]
    step_convergence`` is off). One run per controller stands for the sweep: its runs
    share the step, and checking every one would double the sweep's cost."""
    from ..errors import SimulationDiverged
    from ..loop.simulate import fly
    from .convergence import step_convergence as run_convergence

    out: dict[str, Any] = {}
    first = {}
    for task in tasks(sweep):
        first.setdefault(task.run.controller, task)
    for controller, task in first.items():
        try:
            spec, motion, config, model = task_spec(task)
            if not config.health.step_convergence:
                continue
            result = fly(spec, motion)
        except (SimulationDiverged, UserError) as exc:
            out[controller] = {"run": task.run.run, "status": "not_flown", "message": str(exc)}
            continue
        out[controller] = {"run": task.run.run, **run_convergence(
            spec, motion, result, config.health, skip=task.skip,
            hf_cutoff=config.metrics.hf_cutoff, gimbal=model)}
    return out


def fly_task(task: Task) -> tuple[dict[str, Any], float, float]:
    """Fly one run (on a worker): its row of runs.csv, and the wall and CPU seconds it
    took there (the two differ when the worker shares its core).

    The compiled loop comes from this process's backends (compiled or loaded from
    the disk cache once per worker and controller, then reused).
    """
    from ..loop.simulate import fly

    start, cpu_start = time.perf_counter(), time.thread_time()
    row, prepared = _prepare_task(task)
    if prepared is not None:
        try:
            outcome = fly(prepared[2], prepared[3])
        except UserError as exc:   # SimulationDiverged too
            outcome = exc
        _finish_row(row, task, prepared, outcome)
    return row, time.perf_counter() - start, time.thread_time() - cpu_start


def fly_tasks(batch: list[Task], lanes: int | None = None, exact: bool = False
              ) -> list[tuple[dict[str, Any], float, float]]:
    """Fly several runs (on a worker), those that share a step and a loop's structure
    batched across SIMD lanes (``loop.batch.fly_many``): each run's row, and the batch's
    wall and CPU seconds shared equally among its runs. Each row is :func:`fly_task`'s
    to ``loop.batch.BATCH_RTOL`` (the lanes' own sin, cos and tanh), to the last bit
    with ``exact``."""
    from ..loop.batch import LANES, fly_many

    start, cpu_start = time.perf_counter(), time.thread_time()
    rows, ready = [], []
    for task in batch:
        row, prepared = _prepare_task(task)
        rows.append(row)
        if prepared is not None:
            ready.append((row, task, prepared))
    outcomes = fly_many([p[2] for _, _, p in ready], [p[3] for _, _, p in ready],
                        LANES if lanes is None else lanes, exact)
    for (row, task, prepared), outcome in zip(ready, outcomes):
        _finish_row(row, task, prepared, outcome)
    share = 1 / max(len(batch), 1)
    seconds, cpu = time.perf_counter() - start, time.thread_time() - cpu_start
    return [(row, seconds * share, cpu * share) for row in rows]


#: Simulated seconds of a controller's runs from which a sweep batches them: the batched
#: loop is a compile of its own (some 20 s, once, then cached), which batching repays
#: (about 0.4 s of CPU a minute of simulated time, on the pan-tilt) from about here.
BATCH_MIN_SECONDS = 1000.0


def batched_controllers(sweep: Sweep, runs: list[Run], lanes: int) -> set[str]:
    """The controllers whose runs a sweep flies in batches (lanes > 1 and
    BATCH_MIN_SECONDS of simulated time among ``runs``)."""
    if lanes <= 1:
        return set()
    count: dict[str, int] = {}
    for r in runs:
        count[r.controller] = count.get(r.controller, 0) + 1
    return {c for c, n in count.items() if n > 1 and n * sweep.duration >= BATCH_MIN_SECONDS}


def batches(work: list[Task], lanes: int, workers: int,
            batched: set[str] | None = None) -> list[list[Task]]:
    """The runs grouped for :func:`fly_tasks`: runs of one controller, in run order, at
    most ``lanes`` a group and few enough that every worker has groups to fly; a
    controller not in ``batched`` (None: every one) one run a group."""
    by_controller: dict[str, list[Task]] = {}
    for task in work:
        by_controller.setdefault(task.run.controller, []).append(task)
    out = []
    for controller, tasks_of in by_controller.items():
        size = max(1, min(lanes, -(-len(tasks_of) // max(workers, 1))))
        if batched is not None and controller not in batched:
            size = 1
        out.extend(tasks_of[k:k + size] for k in range(0, len(tasks_of), size))
    return out


def _prepare_task(task: Task):
    """A run's row so far, and (gimbal model, config, RunSpec, motion) to fly it; None in
    their place when the draw is invalid (the row then says so)."""
    row: dict[str, Any] = {"run": task.run.run, "controller": task.run.controller,
                           "grid_point": task.run.grid_point, "draw": task.run.draw}
    for key, value in task.values.items():
        row.update(_components(key, value))
    try:
        spec, motion, config, model = task_spec(task)
    except UserError as exc:
        row.update(status="invalid", message=str(exc))
        return row, None
    return row, (model, config, spec, motion)


def _finish_row(row: dict[str, Any], task: Task, prepared, outcome) -> None:
    """The run's metrics (or why it has none) into its row; ``outcome`` is its Result or
    the error its flight raised."""
    from ..results.metrics import compute_metrics

    model, config = prepared[0], prepared[1]
    if isinstance(outcome, SimulationDiverged):
        row.update(status="diverged", message=str(outcome))
        return
    if isinstance(outcome, UserError):
        row.update(status="invalid", message=str(outcome))
        return
    try:
        metrics = compute_metrics(outcome, skip=task.skip, hf_cutoff=config.metrics.hf_cutoff,
                                  gimbal=model)
    except UserError as exc:
        row.update(status="invalid", message=str(exc))
        return
    for name in _PER_JOINT_METRICS:
        for joint in outcome.joints:
            row[f"{name}_{joint}"] = metrics[name][joint]
    row.update(pointing_mean=metrics["pointing_error_mean"],
               pointing_rms=metrics["pointing_error_rms"],
               pointing_max=metrics["pointing_error_max"], status="ok", message="")


def _components(key: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, list):
        return {key: value}
    out = {}
    for index, item in enumerate(value):
        out.update(_components(f"{key}.{index}", item))
    return out


def _component_columns(key: str, shape: tuple[int, ...]) -> list[str]:
    if not shape:
        return [key]
    return [f"{key}." + ".".join(map(str, index)) for index in np.ndindex(*shape)]


def tasks(sweep: Sweep, runs: list[Run] | None = None) -> list[Task]:
    out = []
    for r in plan(sweep) if runs is None else runs:
        values = run_values(sweep, r.grid_point, r.draw)
        config, joints = _with_values(sweep, values)
        out.append(Task(r, config, values, sweep.motion, sweep.duration, sweep.skip,
                        sweep.gimbal, sweep.free, sweep.gimbal_hash, joints))
    return out


# --- the table --------------------------------------------------------------------------

def format_cell(value: Any) -> str:
    """A value as runs.csv writes it: floats to the last bit, missing as empty."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def _csv_line(cells: list[str]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(cells)
    return buffer.getvalue()


#: Largest runs.csv read back on --resume [bytes]: MAX_RUNS rows of some 300 bytes.
MAX_RUNS_CSV_BYTES = 4 * 2**30


class RunsTable:
    """runs.csv: rows appended as they arrive, read back on --resume."""

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns = path, columns
        self.rows: dict[int, list[str]] = {}

    def read(self, total: int | None = None) -> None:
        """The rows already there; a last line cut short by an interruption is dropped.

        A row whose run number is not one of the sweep's (0 to ``total`` - 1), or that
        repeats one, is a damaged table: UserError naming the file and the line.
        """
        from ..reading import decode_utf8, read_bytes

        if not self.path.exists():
            return
        text = decode_utf8(read_bytes(self.path, "sweep's runs.csv", MAX_RUNS_CSV_BYTES),
                           str(self.path))
        if text and not text.endswith("\n"):
            text = text[:text.rfind("\n") + 1]
            atomic_write(self.path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
        try:
            lines = list(csv.reader(io.StringIO(text)))
        except csv.Error as exc:
            raise UserError(f"{self.path}: not a CSV table: {exc}") from None
        if not lines:
            return
        if lines[0] != self.columns:
            raise UserError(f"{self.path}: its columns are not this sweep's (another sweep "
                            f"wrote it); use another --out")
        for number, cells in enumerate(lines[1:], start=2):
            if len(cells) != len(self.columns):
                continue
            run = cells[0]
            if not (run.isascii() and run.isdigit()) or (total is not None and int(run) >= total):
                raise UserError(f"{self.path}: line {number}: run {run!r} is not a run of this "
                                f"sweep (0 to {(total or 1) - 1}); the table is damaged: use "
                                f"another --out")
            if int(run) in self.rows:
                raise UserError(f"{self.path}: line {number}: run {run} appears twice; the "
                                f"table is damaged: use another --out")
            self.rows[int(run)] = cells

    def append(self, row: dict[str, Any]) -> None:
        cells = [format_cell(row.get(column)) for column in self.columns]
        new = not self.path.exists() or self.path.stat().st_size == 0
        try:
            with self.path.open("a", encoding="utf-8", newline="") as handle:
                if new:
                    handle.write(_csv_line(self.columns))
                handle.write(_csv_line(cells))
                handle.flush()
        except OSError as exc:
            raise UserError(f"{self.path}: cannot write: {exc.strerror or exc} (the rows "
                            f"before run {row['run']} are kept; --resume goes on)") from None
        self.rows[int(row["run"])] = cells

    def rewrite_in_order(self) -> None:
        text = _csv_line(self.columns) + "".join(_csv_line(self.rows[k]) for k in sorted(self.rows))
        write_text_atomic(self.path, text)

    def records(self) -> list[dict[str, Any]]:
        """The rows in run order, numbers as numbers (empty cells as None)."""
        return [{c: _parse_cell(v) for c, v in zip(self.columns, self.rows[k])}
                for k in sorted(self.rows)]


def _parse_cell(text: str) -> Any:
    if text == "":
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


# --- summaries ------------------------------------------------------------------------------

QUANTILES = {"p05": 5, "p25": 25, "median": 50, "p75": 75, "p95": 95}


def distribution(values: list[float]) -> dict[str, Any]:
    """n, mean, std, min, the quantiles of QUANTILES and max of the finite values."""
    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if x.size == 0:
        return {"n": 0}
    out = {"n": int(x.size), "mean": float(np.mean(x)), "std": float(np.std(x)),
           "min": float(np.min(x))}
    out.update({name: float(np.percentile(x, q)) for name, q in QUANTILES.items()})
    out["max"] = float(np.max(x))
    return out


def summarize(sweep: Sweep, records: list[dict[str, Any]]) -> dict[str, Any]:
    """summary.json: each metric's distribution per controller (and per grid point)."""
    def group(rows):
        out = {}
        for controller in sweep.controllers:
            mine = [r for r in rows if r["controller"] == controller]
            counts = {s: sum(r["status"] == s for r in mine) for s in ("ok", "diverged", "invalid")}
            ok = [r for r in mine if r["status"] == "ok"]
            out[controller] = {"runs": len(mine), **counts,
                               "metrics": {m: distribution([r[m] for r in ok])
                                           for m in metric_columns(sweep.joints)}}
        return out

    summary: dict[str, Any] = {"runs": len(records), "controllers": group(records)}
    # Which varied parameter drives each metric (sweep_sensitivity's module docstring).
    summary["sensitivity"] = sensitivity.sensitivity(
        records, sweep.controllers, sweep.parameter_columns(), metric_columns(sweep.joints))
    if sweep.gimbal is not None:
        summary["gimbal"] = sweep.model.describe()
    if sweep.grid:
        summary["grid"] = [{"grid_point": g, "values": point,
                            "controllers": group([r for r in records if r["grid_point"] == g])}
                           for g, point in enumerate(sweep.grid_points)]
    summary["sweep"] = sweep.describe()
    summary["step_convergence"] = step_convergence(sweep)
    return summary


#: Below this ratio of the largest to the smallest value an axis is linear: a log axis
#: over less than a decade has one labelled tick or none.
LOG_AXIS_MIN_RATIO = 10.0
#: Up to this many decades a log axis is labelled at 1, 2 and 5 of each (about ten labels).
LOG_AXIS_125_DECADES = 3.0


def readable_value_axis(ax, values: list[float]) -> None:
    """A y axis every panel can read: logarithmic with labelled ticks at 1, 2 and 5 of each
    decade (each decade only, beyond LOG_AXIS_125_DECADES) when the positive values span a
    decade or more, linear otherwise."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    x = np.array([v for v in values if v is not None and math.isfinite(v) and v > 0])
    if x.size == 0 or np.max(x) / np.min(x) < LOG_AXIS_MIN_RATIO:
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4))
        return
    ax.set_yscale("log")
    # 1, 2 and 5 of each decade up to LOG_AXIS_125_DECADES decades; beyond, each decade.
    decades = math.log10(np.max(x) / np.min(x))
    subs = (1.0, 2.0, 5.0) if decades <= LOG_AXIS_125_DECADES else (1.0,)
    ax.yaxis.set_major_locator(LogLocator(base=10, subs=subs))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


def _ok_values(sweep: Sweep, records: list[dict[str, Any]], column: str) -> list[list[float]]:
    """One list per controller: the column over its finished runs."""
    return [[r[column] for r in records if r["controller"] == c and r["status"] == "ok"
             and r[column] is not None and math.isfinite(r[column])]
            for c in sweep.controllers]


def _boxes(ax, sweep: Sweep, data: list[list[float]], title: str, ylabel: str) -> None:
    ax.boxplot([d if d else [np.nan] for d in data], showfliers=True)
    ax.set_xticks(range(1, len(sweep.controllers) + 1), sweep.controllers)
    readable_value_axis(ax, [v for d in data for v in d])
    ax.set_title(title)
    ax.set_ylabel(ylabel)
    ax.grid(True, which="major", alpha=0.3)


def _flown(sweep: Sweep) -> str:
    return ("" if sweep.gimbal is None else f"gimbal {sweep.model.name}, ") + \
        f"{sweep.motion}, {sweep.duration:g} s runs"


def plot_mae(sweep: Sweep, records: list[dict[str, Any]], path: Path) -> Path:
    """Box plots of each joint's MAE per controller, runs that finished (a log axis when
    they span a decade, see :func:`readable_value_axis`)."""
    from ..results.plots import _pyplot, _save

    plt = _pyplot()
    joints = sweep.joints
    fig, axes = plt.subplots(1, len(joints), figsize=(4 * len(joints), 3.6), squeeze=False)
    for ax, axis in zip(axes[0], joints):
        data = _ok_values(sweep, records, f"mae_{axis}")
        _boxes(ax, sweep, data, f"{axis}: MAE over {max(len(d) for d in data)} runs",
               "MAE [rad]")
    fig.suptitle(f"{_flown(sweep)}: distribution of the mean absolute error")
    fig.tight_layout()
    return _save(fig, path)


def plot_pointing(sweep: Sweep, records: list[dict[str, Any]], path: Path) -> Path:
    """pointing.png: box plots of the line of sight's pointing error per controller, its
    mean and its maximum over each finished run [mrad]."""
    from ..results.plots import _pyplot, _save

    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.6), squeeze=False)
    for ax, column, what in zip(axes[0], ("pointing_mean", "pointing_max"), ("mean", "max")):
        data = [[1e3 * v for v in d] for d in _ok_values(sweep, records, column)]
        _boxes(ax, sweep, data, f"pointing error, {what} of a run "
               f"({max(len(d) for d in data)} runs)", f"{what} pointing error [mrad]")
    fig.suptitle(f"{_flown(sweep)}: line-of-sight pointing error")
    fig.tight_layout()
    return _save(fig, path)


def write_parquet(records: list[dict[str, Any]], columns: list[str], path: Path) -> Path | None:
    """runs.parquet from the table, where pyarrow is installed (None otherwise)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    table = pa.table({c: [r[c] for r in records] for c in columns})
    return atomic_write(path, lambda tmp: pq.write_table(table, tmp))


# --- running -------------------------------------------------------------------------------

@dataclass
class Outcome:
    """What one call of :func:`run_sweep` did."""

    ran: int                 # runs flown by this call
    done: int                # rows in runs.csv now
    total: int
    failed: int              # rows whose status is not ok
    written: list[Path]
    timing: dict[str, Any]
    #: summary.json's "sensitivity" (None until every run is in).
    sensitivity: dict[str, Any] | None = None
    #: summary.json's "step_convergence" (None until every run is in).
    convergence: dict[str, Any] | None = None


def default_workers() -> int:
    """Every core this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def run_sweep(sweep: Sweep, out_dir: Path, *, scheduler: str | None = None,
              workers: int | None = None, resume: bool = False, client=None,
              progress: Callable[[float, float], None] | None = None,
              lanes: int | None = None) -> Outcome:
    """Fly the sweep's runs on Dask and write the folder (see the module docstring).

    Parameters
    ----------
    scheduler : address of an existing Dask scheduler (``tcp://host:8786``); None
        starts a local cluster of ``workers`` processes (default: every core).
    client : an existing ``distributed.Client`` to use instead (then neither of
        the above is used, and it is left open).
    resume : run only the runs runs.csv does not hold yet.
    progress : called as ``progress(done, total)`` in runs after each one.
    lanes : runs flown together in one batch across SIMD lanes (:func:`fly_tasks`);
        None: ``loop.batch.LANES``; 1 flies each run alone. The rows agree to
        ``loop.batch.BATCH_RTOL`` (the lanes' own sin, cos and tanh).
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"{out_dir}: --out must be a folder, and this is a file")
    ensure_folder(out_dir)
    table = RunsTable(out_dir / "runs.csv", sweep.columns())
    described = json.dumps(sweep.describe(), indent=2, sort_keys=True) + "\n"
    sweep_json = out_dir / "sweep.json"
    with folder_lock(out_dir):
        if table.path.exists() and not resume:
            raise UserError(f"{table.path} exists: add --resume to run only what it lacks, "
                            f"or choose another --out")
        if resume and table.path.exists() and not sweep_json.exists():
            raise UserError(f"{table.path} has no sweep.json beside it: which sweep wrote it "
                            f"is not known; use another --out")
        if resume and sweep_json.exists() and _read_text(sweep_json) != described:
            raise UserError(f"{out_dir} holds another sweep (its sweep.json differs from "
                            f"{sweep.source}); use another --out")
        write_text_atomic(sweep_json, described)
        if resume:
            table.read(sweep.n_runs)
        return _run_in_folder(sweep, out_dir, table, sweep_json, scheduler, workers, client,
                              progress, lanes)


def _read_text(path: Path) -> str:
    from ..reading import MAX_TOML_BYTES, decode_utf8, read_bytes

    return decode_utf8(read_bytes(path, "sweep.json", MAX_TOML_BYTES), str(path))


@contextmanager
def folder_lock(out_dir: Path):
    """Hold a lock on the folder ``out_dir`` itself (flock on its descriptor, so no lock
    file is left behind) while a sweep writes into it: a second sweep into the same
    folder stops at once with a UserError instead of mixing its rows in."""
    import fcntl

    try:
        fd = os.open(out_dir, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError as exc:
        raise UserError(f"{out_dir}: cannot open the folder: {exc.strerror or exc}") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UserError(f"{out_dir}: another sweep is writing into this folder now; wait "
                            f"for it or use another --out") from None
        yield
    finally:
        os.close(fd)   # closing releases the lock


def _run_in_folder(sweep, out_dir, table, sweep_json, scheduler, workers, client, progress,
                   lanes=None) -> Outcome:
    todo = [r for r in plan(sweep) if r.run not in table.rows]
    total = sweep.n_runs
    start = time.perf_counter()
    run_seconds: list[float] = []
    run_cpu_seconds: list[float] = []
    clock: dict[str, float] = {}
    n_workers = 0
    if todo:
        n_workers = _fly_on_dask(sweep, todo, table, run_seconds, run_cpu_seconds, clock,
                                 total, scheduler, workers, client, progress, lanes)
    wall = time.perf_counter() - start
    written = [table.path, sweep_json]
    records = table.records()
    ranked = convergence = None
    if len(table.rows) == total:
        table.rewrite_in_order()
        summary = summarize(sweep, records)
        ranked, convergence = summary["sensitivity"], summary["step_convergence"]
        written.append(write_text_atomic(out_dir / "summary.json", json.dumps(
            json_safe(summary), indent=2) + "\n"))
        written.append(plot_mae(sweep, records, out_dir / "mae_distributions.png"))
        written.append(plot_pointing(sweep, records, out_dir / "pointing.png"))
        if sweep.parameter_columns():
            written.append(sensitivity.plot_sensitivity(
                ranked, sweep.joints, f"{_flown(sweep)}: which varied parameter drives "
                f"each metric", out_dir / "sensitivity.png"))
        parquet = write_parquet(records, table.columns, out_dir / "runs.parquet")
        if parquet is not None:
            written.append(parquet)
    timing: dict[str, Any] = {"runs": len(todo), "workers": n_workers, "wall_s": wall}
    if run_seconds:
        # From the runs' submission to the last result: the cluster's start-up apart.
        flying = clock["last"] - clock["submitted"]
        timing.update(startup_s=clock["submitted"] - start, flying_s=flying,
                      runs_per_s=len(todo) / flying,
                      run_s_mean=float(np.mean(run_seconds)),
                      run_cpu_s_mean=float(np.mean(run_cpu_seconds)),
                      # Worker-seconds per run beyond the run itself (scheduling, sending
                      # the task and the row, the first run's compile or cache load).
                      overhead_s_per_run=flying * n_workers / len(todo)
                      - float(np.mean(run_seconds)))
    if todo:
        written.append(write_text_atomic(out_dir / "timing.json",
                                         json.dumps(json_safe(timing), indent=2) + "\n"))
    failed = sum(r["status"] != "ok" for r in records)
    return Outcome(len(todo), len(table.rows), total, failed, written, timing, ranked,
                   convergence)


def _fly_on_dask(*args) -> int:
    """:func:`_fly_on_dask_here` with Dask's scratch space in a temporary folder removed
    after the run (not a ``dask-scratch-space`` left in TMPDIR) and Dask's own warnings
    and log lines (ports, sockets, a slow scratch folder) kept inside the run: they say
    nothing about the sweep, and the sweep's own problems are its rows'."""
    import logging
    import tempfile
    import warnings

    import dask

    logger = logging.getLogger("distributed")
    level = logger.level
    with tempfile.TemporaryDirectory(prefix="isp-sweep-dask-") as scratch, \
            warnings.catch_warnings(), \
            dask.config.set({"temporary-directory": scratch}):
        warnings.filterwarnings("ignore", module=r"distributed(\.|$)")
        warnings.filterwarnings("ignore", module=r"dask(\.|$)")
        logger.setLevel(logging.ERROR)
        try:
            return _fly_on_dask_here(*args, scratch=scratch)
        finally:
            logger.setLevel(level)


def _fly_on_dask_here(sweep, todo, table, run_seconds, run_cpu_seconds, clock, total,
                      scheduler, workers, client, progress, lanes, scratch: str) -> int:
    from distributed import Client, LocalCluster, as_completed

    from ..loop.batch import LANES

    cluster = own_client = None
    try:
        if client is None:
            if scheduler is not None:
                probe_scheduler(scheduler)
                try:
                    own_client = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S}s")
                except (OSError, TimeoutError, ValueError) as exc:
                    raise UserError(f"--scheduler {scheduler}: cannot reach a Dask scheduler "
                                    f"there ({exc})") from None
            else:
                # the local workers then load the compiled loops
                _warm_cache(sweep, batched_controllers(sweep, todo, LANES if lanes is None
                                                       else lanes), lanes)
                cluster = LocalCluster(n_workers=workers or default_workers(),
                                       threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40,
                                       local_directory=scratch)
                own_client = Client(cluster)
            client = own_client
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        lanes = LANES if lanes is None else max(1, int(lanes))
        work = batches(tasks(sweep, todo), lanes, n_workers,
                       batched_controllers(sweep, todo, lanes))
        clock["submitted"] = time.perf_counter()
        futures = client.map(fly_tasks, work, [lanes] * len(work), pure=False)
        done = len(table.rows)
        try:
            for future in as_completed(futures):
                for row, seconds, cpu_seconds in future.result():
                    table.append(row)
                    run_seconds.append(seconds)
                    run_cpu_seconds.append(cpu_seconds)
                    clock["last"] = time.perf_counter()
                    done += 1
                    if progress is not None:
                        progress(done, total)
        finally:
            client.cancel(futures)
        return n_workers
    finally:
        if own_client is not None:
            own_client.close()
        if cluster is not None:
            cluster.close()


def probe_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT_S) -> None:
    """Refuse ``address`` unless a Dask scheduler answers there within ``timeout`` [s].

    A Dask scheduler sends its handshake as soon as a connection opens; something else
    listening there (a web server) sends nothing and waits, and so would Dask's own
    handshake, for ever. Only plain TCP addresses (``tcp://host:port``, ``host:port``)
    are probed; for other schemes Dask's own time limit applies.
    """
    import socket

    scheme, _, rest = address.rpartition("://")
    if scheme not in ("", "tcp"):
        return
    host, _, port = rest.rpartition(":")
    host = host.strip("[]") or "127.0.0.1"
    if not port.isdigit():
        raise UserError(f"--scheduler {address}: not an address (tcp://HOST:PORT)")
    deadline = time.monotonic() + timeout
    try:
        with socket.create_connection((host, int(port)), timeout=timeout) as conn:
            conn.settimeout(max(deadline - time.monotonic(), 0.1))
            answer = conn.recv(16)
    except TimeoutError:
        raise UserError(f"--scheduler {address}: no Dask scheduler's handshake there within "
                        f"{timeout:g} s (another kind of server?)") from None
    except OSError as exc:
        raise UserError(f"--scheduler {address}: cannot reach a Dask scheduler there "
                        f"({exc.strerror or exc})") from None
    if not answer:
        raise UserError(f"--scheduler {address}: the server there closed the connection "
                        f"without a Dask scheduler's handshake")


def _warm_cache(sweep: Sweep, batched: set[str] = frozenset(), lanes: int | None = None
                ) -> None:
    """Compile each controller's loop here once, into the disk cache the workers share
    (a worker whose run needs another loop, a varied plant, compiles that one), and the
    batched loop of each controller in ``batched``."""
    from ..loop.batch import LANES, BatchUnsupported, batch_backend
    from ..loop.compiled import CompileError
    from ..loop.loops import backend_for
    from ..loop.run_spec import RunSpec

    lanes = LANES if lanes is None else lanes
    config = config_from_dict(json.loads(json.dumps(sweep.base)), gimbal=sweep.model)
    for controller in sweep.controllers:
        spec = RunSpec.build(controller, config, duration=sweep.duration, gimbal=sweep.model)
        backend_for(controller, spec.plant, sampled=spec.sampled, gimbal=spec.gimbal_model)
        if controller in batched:
            try:
                batch_backend(spec, lanes)
            except (BatchUnsupported, CompileError):
                pass   # its runs fly one at a time (fly_many falls back)
