"""The step the driver runs (rewrite.split_step) against the step as composed."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from isp_codegen.config import Config
from isp_codegen.loop.closed_loop import MOTION_SIZE, ClosedLoop
from isp_codegen.loop.rewrite import split_step
from isp_codegen.loop.run_spec import LoopOptions
from isp_codegen.params import CONTROLLERS

#: The rewrite keeps every operation but turns x / d into x * (1 / d) and tan into
#: sin / cos: an ulp or two per rewritten node, a few hundred of them per step.
SPLIT_RTOL = 1e-12
STEP = 1e-4  # [s]


def _count(f: ca.Function, op: int) -> int:
    return sum(f.instruction_id(k) == op for k in range(f.n_instructions()))


def _inputs(loop: ClosedLoop, rng, controller: str):
    config = Config()
    law = getattr(config, controller)
    options = LoopOptions(torque_limit=(0.5, np.inf, 0.8))   # one limit active, one not
    p = loop.parameter_vector(config.gimbal, law, options, STEP if loop.sampled else None)
    x = loop.initial_state(rng.uniform(-0.5, 0.5, 3), law)
    # Errors of a few milliradians keep s inside the fuzzy sets (not all clamped).
    x = x + np.concatenate([rng.normal(0, 3e-3, 3), rng.normal(0, 0.05, 3), rng.normal(0, 3e-3, 3),
                            rng.normal(0, 1e-3, x.size - 9)])
    motions = [rng.normal(0, 0.3, MOTION_SIZE) for _ in range(3)]
    return x, motions, p


@pytest.mark.parametrize("sampled", [False, True], ids=["continuous", "sampled"])
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_split_step_agrees_with_the_step_as_composed(controller, sampled, rng):
    loop = ClosedLoop(controller, "full", sampled)
    for _ in range(20):
        x, motions, p = _inputs(loop, rng, controller)
        reference = [np.array(v).ravel() for v in loop.step(x, *motions, STEP, p)]
        pp = loop.prepare(STEP, p)
        got = [np.array(v).ravel() for v in loop.step_hoisted(x, *motions, pp)]
        for ref, value in zip(reference, got):
            np.testing.assert_allclose(value, ref, rtol=SPLIT_RTOL,
                                       atol=SPLIT_RTOL * np.max(np.abs(ref)))


def test_the_rewrite_takes_the_fixed_work_out_of_the_step():
    loop = ClosedLoop("afsmc", "full")
    original, split = loop.step, loop.step_hoisted
    assert loop.prepare.numel_out(0) > 50      # h/2, h/6, the fuzzy sets' reciprocals, ...
    assert _count(split, ca.OP_DIV) < _count(original, ca.OP_DIV) / 2
    for op in (ca.OP_FMIN, ca.OP_FMAX):     # the torque limit's clamp: a select
        assert _count(original, op) > 0 and _count(split, op) == 0
    # The gimbal's own functions print no tan (the paper's own did; a tan left in the
    # step is rewritten as sin / cos: see the test below).
    assert _count(split, ca.OP_TAN) == 0
    unsplit = ClosedLoop("afsmc", "full", hoist=False)
    assert unsplit.prepare.numel_out(0) == 1 + loop.params.size   # pp = [h, p]


def test_fmin_and_fmax_as_selects_keep_their_values_on_infinities_and_ties():
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    f = ca.Function("f", [a, b], [ca.fmin(ca.fmax(a, -b), b), ca.fmax(a, b) * ca.fmin(a, 2 * b)],
                    ["a", "b"], ["clamped", "product"])
    split = split_step(f, ("b",), "t")
    pp = split.prepare(np.inf)
    for value in (-3.0, 0.0, 2.5, -np.inf, np.inf):
        for limit in (np.inf, 1.0, 0.0):
            expected = [float(v) for v in f(value, limit)]
            got = [float(v) for v in split.step(value, split.prepare(limit))]
            np.testing.assert_array_equal(got, expected, err_msg=f"{value}, {limit}")
    assert float(split.step(7.0, pp)[0]) == 7.0


def test_a_function_of_the_fixed_inputs_alone_is_computed_in_prepare():
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    f = ca.Function("f", [x, p], [x / (p[0] - p[1]) + ca.sin(p[0]), ca.tan(x[0]) + ca.cos(x[0])],
                    ["x", "p"], ["y", "z"])
    split = split_step(f, ("p",), "t")
    assert _count(split.step, ca.OP_DIV) == 1     # tan = sin / cos; the 1/(p0 - p1) is hoisted
    assert _count(split.step, ca.OP_SIN) == 1 and _count(split.step, ca.OP_COS) == 1
    pv, xv = np.array([0.7, 0.2]), np.array([0.3, -1.1])
    for ref, got in zip(f(xv, pv), split.step(xv, split.prepare(pv))):
        np.testing.assert_allclose(np.array(got), np.array(ref), rtol=1e-15)


def test_an_unknown_fixed_input_is_refused():
    x = ca.SX.sym("x")
    with pytest.raises(ValueError, match="no input"):
        split_step(ca.Function("f", [x], [2 * x], ["x"], ["y"]), ("p",), "t")


def test_only_divisions_by_hoisted_values_become_multiplications():
    """x / p (p fixed) becomes x * (1 / p) with 1 / p hoisted; x / 3 keeps its division, bit
    for bit the original's (a literal is not hoisted, and 1/3 would round); a tan whose
    cos is not computed anyway stays a tan (the original's: the rewrite gains nothing)."""
    x, p = ca.SX.sym("x"), ca.SX.sym("p")
    f = ca.Function("f", [x, p], [x / 3.0, x / p, ca.tan(x)], ["x", "p"], ["third", "ratio", "tan"])
    split = split_step(f, ("p",), "t")
    assert _count(f, ca.OP_DIV) == 2 and _count(split.step, ca.OP_DIV) == 1
    assert _count(split.step, ca.OP_TAN) == 1 and _count(split.step, ca.OP_COS) == 0
    assert split.n_hoisted == 1
    for xv in (0.1, 1.7, -2.9e5):
        third, ratio, tan = (float(v) for v in split.step(xv, split.prepare(0.7)))
        assert third == xv / 3.0 and tan == float(np.tan(xv))
        assert ratio == pytest.approx(xv / 0.7, rel=2 * np.finfo(float).eps)
