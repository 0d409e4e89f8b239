"""Batched runs across SIMD lanes: each run the same, to the last bit, as flown alone."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from isp_codegen.config import tomllib
from isp_codegen.errors import SimulationDiverged
from isp_codegen.loop.batch import (
    BATCH_RTOL,
    LANES,
    BatchUnsupported,
    batch_key,
    fly_batch,
    fly_many,
    vector_step_source,
)
from isp_codegen.loop.simulate import fly
from isp_codegen.studies.sweep import (
    BATCH_MIN_SECONDS,
    _prepare_task,
    batched_controllers,
    batches,
    fly_task,
    fly_tasks,
    sweep_from_dict,
    tasks,
)

#: Nine runs on the pan-tilt (a loop that uses the specific force): their own seas, tilt
#: bodies and gains, some gains high enough that the run diverges. 2.1 s is 21000
#: steps, two of simulate's chunks; nine runs are two full batches of LANES and one more.
SWEEP = """
[sweep]
controllers = ["afsmc"]
motion = "boat"
duration = 2.1
runs = 9
seed = 3
gimbal = "pan-tilt"
[sweep.vary]
"motion.boat.seed" = { integers = [0, 1000] }
"afsmc.a" = { log_uniform = [0.3, 100.0] }
"joint.tilt.mass" = { scale_uniform = 0.2 }
"""


@pytest.fixture(scope="module")
def runs():
    sweep = sweep_from_dict(tomllib.loads(SWEEP))
    work = tasks(sweep)
    prepared = [_prepare_task(task)[1] for task in work]
    return work, [p[2] for p in prepared], [p[3] for p in prepared]


def _alone(spec, motion):
    try:
        return fly(spec, motion)
    except SimulationDiverged as exc:
        return exc


@pytest.fixture(scope="module")
def flown(runs):
    _, specs, motions = runs
    assert len({batch_key(spec) for spec in specs}) == 1
    assert len(specs) == 2 * LANES + 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the step warnings of the diverging draws
        alone = [_alone(spec, motion) for spec, motion in zip(specs, motions)]
        exact = fly_batch(specs, motions, exact=True)
        fast = fly_batch(specs, motions)
    kinds = [type(r).__name__ for r in alone]
    assert "SimulationDiverged" in kinds and "Result" in kinds   # both kinds are tested
    return alone, exact, fast


def test_an_exact_batched_run_is_bit_for_bit_the_run_flown_alone(flown):
    """Every logged array of each run (states, outputs, motion, torque statistics) is
    equal to the last bit, and a run that diverges diverges at the same step with the
    same message, whatever the other lanes do (the lane step does the scalar step's
    operations in its order without contraction; libm's calls are the same calls)."""
    alone, exact, _ = flown
    for k, (got, want) in enumerate(zip(exact, alone)):
        assert type(got) is type(want), k
        if isinstance(want, SimulationDiverged):
            assert str(got) == str(want)
            assert got.step == want.step
            continue
        a, b = got.arrays(), want.arrays()
        assert a.keys() == b.keys()
        for name in b:
            assert np.array_equal(a[name], b[name], equal_nan=True), (k, name)
        assert got.metadata["batch_lanes"] == LANES and got.metadata["batch_exact"]


#: A diverging run blows up exponentially: the step it goes non-finite at may move by
#: a step or two with the rounding of sin, cos and tanh.
DIVERGED_STEPS = 2


def test_a_fast_batched_run_agrees_with_the_run_flown_alone_to_rounding(flown):
    """The fast lanes' sin, cos and tanh round within 1-2 ulp of libm's: each logged
    array agrees to BATCH_RTOL of its largest value, and the diverging runs diverge
    within DIVERGED_STEPS of the same step."""
    alone, _, fast = flown
    worst = 0.0
    for k, (got, want) in enumerate(zip(fast, alone)):
        assert type(got) is type(want), k
        if isinstance(want, SimulationDiverged):
            assert abs(got.step - want.step) <= DIVERGED_STEPS
            continue
        a, b = got.arrays(), want.arrays()
        assert a.keys() == b.keys()
        for name in b:
            scale = np.max(np.abs(b[name][np.isfinite(b[name])]), initial=0.0) or 1.0
            diff = np.nanmax(np.abs(a[name] - b[name]), initial=0.0) / scale
            assert diff < BATCH_RTOL, (k, name, diff)
            worst = max(worst, diff)
            assert np.array_equal(np.isnan(a[name]), np.isnan(b[name])), (k, name)
        assert not got.metadata["batch_exact"]
    assert worst > 0.0   # the fast functions are in use: not libm's bits


#: The sweep's metrics (means, RMS and peaks of the logged error and torque) of a fast
#: batched run against the run alone: the states' BATCH_RTOL, relative to each metric.
METRIC_RTOL = BATCH_RTOL


def test_a_sweeps_rows_agree_batched_or_alone(runs):
    work, _, _ = runs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        batched = [row for row, _, _ in fly_tasks(work[:4])]
        alone = [fly_task(task)[0] for task in work[:4]]
        exact = [row for row, _, _ in fly_tasks(work[:4], exact=True)]
    assert exact == alone
    for got, want in zip(batched, alone):
        assert got.keys() == want.keys() and got["status"] == want["status"]
        for key, value in want.items():
            if isinstance(value, float):
                assert got[key] == pytest.approx(value, rel=METRIC_RTOL, abs=0.0), key
            elif key != "message":
                assert got[key] == value, key


def test_runs_of_other_schedules_fly_in_their_own_groups(runs):
    """fly_many groups by batch_key: a run of another duration flies alone (through
    fly), the rest batched, each result the same as alone."""
    _, specs, motions = runs
    from dataclasses import replace

    short = replace(specs[1], duration=0.1, n_steps=1000)
    chosen = [specs[1], short, specs[4]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = fly_many(chosen, [motions[1], motions[1], motions[4]], exact=True)
        want = [_alone(s, m) for s, m in zip(chosen, [motions[1], motions[1], motions[4]])]
    for g, w in zip(got, want):
        assert type(g) is type(w)
        if not isinstance(w, Exception):
            assert np.array_equal(g.q, w.q) and np.array_equal(g.tau, w.tau)
    assert len(got[1].t) == len(want[1].t) == 101


def test_batches_group_one_controllers_runs_and_feed_every_worker():
    sweep = sweep_from_dict(tomllib.loads(SWEEP.replace('["afsmc"]', '["afsmc", "pid"]')
                                          .replace("runs = 9", "runs = 20")))
    work = tasks(sweep)
    groups = batches(work, 4, workers=2)
    assert sorted(t.run.run for g in groups for t in g) == list(range(40))
    assert all(len({t.run.controller for t in g}) == 1 for g in groups)
    assert max(len(g) for g in groups) == 4
    few = batches(work[:6], 4, workers=2)   # 3 runs each: one group per worker
    assert [len(g) for g in few] == [2, 1, 2, 1]
    alone = batches(work, 4, workers=2, batched={"pid"})
    assert all(len(g) == 1 for g in alone if g[0].run.controller == "afsmc")
    assert max(len(g) for g in alone if g[0].run.controller == "pid") == 4


def test_a_sweep_batches_a_controller_whose_runs_repay_the_compile():
    """20 runs of 2.1 s are 42 s of simulated time, below BATCH_MIN_SECONDS: flown
    alone; as many runs of the duration that reaches it, batched; lanes=1: none."""
    small = sweep_from_dict(tomllib.loads(SWEEP.replace("runs = 9", "runs = 20")))
    from isp_codegen.studies.sweep import plan

    assert batched_controllers(small, plan(small), 4) == set()
    long = sweep_from_dict(tomllib.loads(SWEEP.replace("runs = 9", "runs = 20").replace(
        "duration = 2.1", f"duration = {BATCH_MIN_SECONDS / 20}")))
    assert batched_controllers(long, plan(long), 4) == {"afsmc"}
    assert batched_controllers(long, plan(long), 1) == set()


def test_a_statement_the_translation_does_not_know_is_refused():
    source = ("int isp_cl_hoisted(const casadi_real** arg, casadi_real** res, casadi_int* iw,"
              " casadi_real* w, int mem){\n  return casadi_f1(arg, res, iw, w, mem);\n}\n"
              "static int casadi_f1(const casadi_real** arg) {\n  casadi_real a0;\n"
              "  a0=arg[0]? arg[0][0] : 0;\n  casadi_copy(a0, 3, w);\n  return 0;\n}\n")
    with pytest.raises(BatchUnsupported, match="casadi_copy"):
        vector_step_source(source, 5, 2)


def test_a_sampled_controllers_batched_runs_are_its_runs_alone():
    """smc is sampled at every step (the batched driver's sample call, lane by lane):
    exact lanes give each run to the last bit."""
    text = (SWEEP.replace('["afsmc"]', '["smc"]').replace("runs = 9", "runs = 3")
            .replace("duration = 2.1", "duration = 0.3")
            .replace('"afsmc.a" = { log_uniform = [0.3, 100.0] }\n', ""))
    prepared = [_prepare_task(task)[1] for task in tasks(sweep_from_dict(tomllib.loads(text)))]
    specs, motions = [p[2] for p in prepared], [p[3] for p in prepared]
    assert specs[0].sampled and specs[0].sample_every == 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        batched = fly_batch(specs, motions, exact=True)
        alone = [fly(spec, motion) for spec, motion in zip(specs, motions)]
    for got, want in zip(batched, alone):
        a, b = got.arrays(), want.arrays()
        assert all(np.array_equal(a[name], b[name], equal_nan=True) for name in b)


def test_lanes_interpolated_together_or_each_on_its_own_are_the_same_bits(runs, monkeypatch):
    """Runs whose knots share their times have their motion interpolated for all lanes at
    once (motion_at_lanes); runs whose knots do not, lane by lane (motion_at). The two
    give every logged array to the last bit, a diverging lane included."""
    import isp_codegen.loop.batch as batch

    _, specs, motions = runs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        together = fly_batch(specs[:LANES], motions[:LANES])
        monkeypatch.setattr(batch, "shared_knot_lanes", lambda *args: None)
        apart = fly_batch(specs[:LANES], motions[:LANES])
    kinds = [type(r).__name__ for r in together]
    assert kinds == [type(r).__name__ for r in apart]
    for got, want in zip(apart, together):
        if isinstance(want, SimulationDiverged):
            assert got.step == want.step
            continue
        a, b = got.arrays(), want.arrays()
        assert all(np.array_equal(a[name], b[name], equal_nan=True) for name in b)


def test_the_lanes_share_knots_only_when_their_times_are_equal():
    from isp_codegen.loop.batch import shared_knot_lanes

    t = np.linspace(0.0, 1.0, 5)
    values = [np.full((5, 21), float(k)) for k in range(3)]
    lanes = shared_knot_lanes([t, t.copy(), t.copy()], values, 4)
    assert lanes.shape == (5, 21, 4)
    assert np.array_equal(lanes[:, :, 2], values[2]) and np.array_equal(lanes[:, :, 3], values[0])
    assert shared_knot_lanes([t, t + np.r_[0, 0, 1e-12, 0, 0]], values[:2], 4) is None
    assert shared_knot_lanes([t, t[:4]], [values[0], values[1][:4]], 4) is None


#: The rewrite's select (a comparison and two masked halves added), scalar C as CasADi
#: prints it, on operands that include signed zeros, infinities and NaN.
_SELECT_SOURCE = """
int isp_cl_hoisted(const casadi_real** arg, casadi_real** res, casadi_int* iw,
 casadi_real* w, int mem){
  return casadi_f1(arg, res, iw, w, mem);
}
static int casadi_f1(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) {
  casadi_real a0, a1, a2, a3;
  a0=arg[0]? arg[0][0] : 0;
  a1=arg[0]? arg[0][1] : 0;
  a2=(a1<a0);
  a3=(a2?a0:0);
  a2=(!a2);
  a2=(a2?a1:0);
  a3=(a3+a2);
  a2=(a3<a1);
  a3=(a2?a3:0);
  a2=(!a2);
  a2=(a2?a1:0);
  a3=(a3+a2);
  if (res[0]!=0) res[0][0]=a3;
  a2=(a0<=a1);
  a3=(a2?a1:0);
  a2=(!a2);
  a1=(a2?a0:0);
  a1=(a3+a1);
  if (res[1]!=0) res[1][0]=a1;
  return 0;
}
"""


def test_the_fused_selects_are_the_scalar_selects_to_the_bit(tmp_path):
    """The vector step fuses each select of the rewrite into (p < q ? a : b) + 0.0; on
    every pair of operands from signed zeros, infinities, NaN and ordinary values, its
    lanes equal the scalar statements' results to the bit (max(max(x, y), y) and
    x <= y ? y : x here, both fused: the second overwrites its own operand)."""
    import ctypes
    import itertools
    import subprocess

    from isp_codegen.c_library import cflags

    vector = vector_step_source(_SELECT_SOURCE, 2, 2)
    assert vector.count("=(isp_select(") == 2   # both selects fused
    scalar_body = _SELECT_SOURCE.split("casadi_real a0, a1, a2, a3;")[1].rsplit("return 0;", 1)[0]
    c = (f"#define BL {LANES}\n" + vector + "\n#include <math.h>\n"
         "typedef double casadi_real;\n"
         "void scalar(const double* x, double* y0, double* y1) {\n"
         "  const casadi_real* arg[1]; casadi_real* res[2]; casadi_real a0, a1, a2, a3;\n"
         "  arg[0] = x; res[0] = y0; res[1] = y1;\n" + scalar_body + "}\n"
         "void lanes(const double* x, double* y0, double* y1) {\n"
         "  const double* in[1]; double* out[2]; in[0] = x; out[0] = y0; out[1] = y1;\n"
         "  isp_cl_lanes(in, out);\n}\n")
    source = tmp_path / "select.c"
    source.write_text(c)
    library = tmp_path / "select.so"
    subprocess.run(["gcc", *cflags(), "-ffp-contract=off", "-fno-trapping-math", "-shared",
                    "-o", str(library), str(source)], check=True)
    handle = ctypes.CDLL(str(library))
    special = [0.0, -0.0, 1.0, -1.0, 2.5, np.inf, -np.inf, np.nan, 1e-310]
    pairs = list(itertools.product(special, repeat=2))
    pairs += [pairs[0]] * (-len(pairs) % LANES)
    for first in range(0, len(pairs), LANES):
        chunk = np.array(pairs[first:first + LANES])          # (LANES, 2)
        block = np.ascontiguousarray(chunk.T)                 # lane-major: [i * BL + l]
        got0, got1 = np.empty(LANES), np.empty(LANES)
        handle.lanes(block.ctypes.data_as(ctypes.c_void_p), got0.ctypes.data_as(
            ctypes.c_void_p), got1.ctypes.data_as(ctypes.c_void_p))
        for lane, (x, y) in enumerate(chunk):
            want0, want1 = np.empty(1), np.empty(1)
            pair = np.array([x, y])
            handle.scalar(pair.ctypes.data_as(ctypes.c_void_p), want0.ctypes.data_as(
                ctypes.c_void_p), want1.ctypes.data_as(ctypes.c_void_p))
            assert got0[lane:lane + 1].tobytes() == want0.tobytes(), (x, y)
            assert got1[lane:lane + 1].tobytes() == want1.tobytes(), (x, y)


#: Arguments of each kind: below ISP_NO_REDUCTION and 0.625 (the short paths), on the
#: other branches (reduced by pi/2; tanh's exponential and its +-1), and the odd ones.
_NEAR = [0.0, -0.0, 1e-300, -3e-9, 0.1, -0.5, 0.61, 0.779]
_FAR = [0.8, -2.0, 3.0, 100.0, 1e6, 30.0, -25.0, np.inf, np.nan]


def test_the_vector_functions_short_paths_give_the_full_paths_bits(tmp_path):
    """isp_vsincos skips the reduction where every lane is below ISP_NO_REDUCTION, and
    isp_vtanh computes one branch where every lane is on it: each lane's sin, cos and
    tanh are then the bits the full computation gives it beside lanes that take the
    other branches."""
    import ctypes
    import subprocess

    from isp_codegen.c_library import cflags
    from isp_codegen.loop.batch import _VECTOR_HELPERS

    c = (f"#define BL {LANES}\n#include <math.h>\n" + _VECTOR_HELPERS +
         "void f(const double* x, double* s, double* c, double* t) {\n"
         "  isp_v sv, cv; const isp_v xv = *(const isp_vu*)x;\n"
         "  isp_vsincos(xv, &sv, &cv);\n"
         "  *(isp_vu*)s = sv; *(isp_vu*)c = cv; *(isp_vu*)t = isp_vtanh(xv);\n}\n")
    source = tmp_path / "vector.c"
    source.write_text(c)
    library = tmp_path / "vector.so"
    subprocess.run(["gcc", *cflags(), "-ffp-contract=off", "-fno-trapping-math",
                    *(["-march=x86-64-v3"] if _x86() else []), "-shared", "-o", str(library),
                    str(source)], check=True)
    handle = ctypes.CDLL(str(library))

    def lanes(values):
        x = np.ascontiguousarray(values, dtype=float)
        out = [np.empty(LANES) for _ in range(3)]
        handle.f(*(a.ctypes.data_as(ctypes.c_void_p) for a in [x, *out]))
        return out

    for k in range(0, len(_NEAR), LANES):
        near = (_NEAR[k:k + LANES] + _NEAR[:LANES])[:LANES]
        short = lanes(near)                           # every lane on the short paths
        for far in _FAR:
            mixed = lanes([far] + near[1:])           # lane 0 forces the full paths
            for got, want in zip(short, mixed):
                assert got[1:].tobytes() == want[1:].tobytes(), (near, far)
    beyond = [25.0, -30.0, 22.0, -1e300]              # tanh's +-1 branch in every lane
    short_t = lanes(beyond)[2]
    for lane in range(LANES):
        mixed = list(beyond)
        mixed[(lane + 1) % LANES] = 0.3               # one lane on the rational: full path
        assert short_t[lane].tobytes() == lanes(mixed)[2][lane].tobytes(), beyond[lane]


def _x86() -> bool:
    import platform

    return platform.machine() in ("x86_64", "AMD64")
