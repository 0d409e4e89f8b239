"""--require's verdicts on hand-made figures: each name reads its own figure and joint, a
bound holds at equality, a prefix picks one row, and a diverged row fails."""
from __future__ import annotations

import itertools

import pytest

from isp_codegen.results.requirements import PER_JOINT, check, names, parse, parse_all

JOINTS = ("roll", "pitch", "yaw")


def _figures(offset: float = 0.0) -> dict:
    """Figures with a distinct value for every (figure, joint): value = 10^-k (joint + 2)
    plus ``offset``, so that a name reading another figure or joint gets another value."""
    out = {"pointing_error_max": 7e-3 + offset, "pointing_error_mean": 3e-3 + offset,
           "pointing_error_rms": 5e-3 + offset}
    for k, figure in enumerate(PER_JOINT):
        out[figure] = {joint: 10.0 ** -k * (j + 2) + offset for j, joint in enumerate(JOINTS)}
    return out


def test_every_name_reads_its_own_figure_and_joint():
    """Each per-joint name is that joint's figure, ``_max`` the largest over the joints
    (pitch's or yaw's here, never roll's), the pointing names their own scalar. Catches
    a figure or joint mixed up, ``_max`` taken as the minimum or the first joint, and the
    three pointing figures exchanged."""
    figures = _figures()
    results = check([parse(f"{name}=1e9") for name in names(JOINTS)], {"afsmc": figures})
    value = {r["name"]: r["value"] for r in results}
    assert value["pointing_max"] == figures["pointing_error_max"]
    assert value["pointing_mean"] == figures["pointing_error_mean"]
    assert value["pointing_rms"] == figures["pointing_error_rms"]
    for figure, joint in itertools.product(PER_JOINT, JOINTS):
        assert value[f"{figure}_{joint}"] == figures[figure][joint]
    for figure in PER_JOINT:
        assert value[f"{figure}_max"] == figures[figure]["yaw"] == max(figures[figure].values())
    assert all(r["met"] for r in results)


@pytest.mark.parametrize("name, figure, joint", [("mae_pitch", "mae", "pitch"),
                                                 ("torque_peak_max", "torque_peak", "yaw"),
                                                 ("pointing_mean", "pointing_error_mean", None),
                                                 ("pointing_rms", "pointing_error_rms", None)])
def test_a_bound_holds_at_equality_and_fails_just_above(name, figure, joint):
    """An upper bound: value <= limit is met, the next float above the limit is not, with
    the value and the bound in the reason. Catches < for <= and the comparison reversed."""
    import math

    figures = _figures()
    limit = figures[figure] if joint is None else figures[figure][joint]
    (at,) = check([parse(f"{name}={limit!r}")], {"pid": figures})
    assert at["met"] and at["value"] == limit and "why" not in at
    below = math.nextafter(limit, 0.0)
    (over,) = check([parse(f"{name}={below!r}")], {"pid": figures})
    assert not over["met"] and over["value"] == limit and ">" in over["why"]
    (far,) = check([parse(f"{name}={2 * limit!r}")], {"pid": figures})
    assert far["met"]


def test_a_prefix_applies_to_its_row_alone_and_a_diverged_row_fails():
    """``pid:`` checks pid's row only, ``afsmc@hardware:`` that row only; without a prefix
    a bound applies to every row; a row that diverged fails it with no value. Catches a
    prefix ignored, applied to the wrong row, and a diverged row counted as met."""
    rows = {"afsmc": _figures(), "pid": _figures(offset=1.0), "afsmc@hardware": _figures(2.0),
            "smc": None}
    requirements = parse_all(["pid:mae_roll=1.5", "afsmc@hardware:mae_roll=2.5",
                              "pointing_max=1.5"],
                             controllers=("afsmc", "pid", "afsmc@hardware", "smc"))
    results = check(requirements, rows, diverged={"smc": "at t = 0.1 s"})
    verdicts = [(r["requirement"], r["controller"], r["met"]) for r in results]
    assert verdicts == [
        ("pid:mae_roll=1.5", "pid", False),                       # 1 + 2 = 3 > 1.5
        ("afsmc@hardware:mae_roll=2.5", "afsmc@hardware", False),  # 2 + 2 = 4 > 2.5
        ("pointing_max=1.5", "afsmc", True), ("pointing_max=1.5", "pid", True),
        ("pointing_max=1.5", "afsmc@hardware", False), ("pointing_max=1.5", "smc", False)]
    diverged = results[-1]
    assert diverged["value"] is None and "at t = 0.1 s" in diverged["why"]


def test_pointing_rms_is_a_name_in_rad_and_parses_with_a_prefix():
    """``pointing_rms`` is read, in rad, alone or for one controller; a near miss
    (``pointing_rmse``) is refused with every scalar name in the message."""
    from isp_codegen.errors import UserError

    r = parse("afsmc:pointing_rms=2.5e-4")
    assert (r.name, r.limit, r.controller, r.unit) == ("pointing_rms", 2.5e-4, "afsmc", "rad")
    assert "pointing_rms" in names(("tilt", "pan"))
    with pytest.raises(UserError) as error:
        parse("pointing_rmse=1e-3")
    assert all(n in str(error.value) for n in ("pointing_max", "pointing_mean", "pointing_rms"))
