"""The fuzzy usage of an afsmc run, keyed and labelled by the gimbal's joint names."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from isp_codegen.analysis.fuzzy_usage import format_usage, fuzzy_usage
from isp_codegen.gimbal.gimbal_model import gimbal_model


def _run(joints, s):
    n = len(joints)
    steps = s.shape[0]
    sigma = np.outer(np.linspace(0.0, 1.0, steps), 1.0 + np.arange(n))
    f = np.repeat(np.eye(n)[None], steps, axis=0)
    f[-1, 0, n - 1] = 0.5
    return SimpleNamespace(extras={"s": s}, states={"sigma": sigma, "f": f}, joints=joints)


def test_two_joints_are_keyed_and_printed_by_their_names():
    """pan-tilt (state order tilt, pan) with its own afsmc defaults: tilt's s sits at 0
    (ZO, the linear region), pan's beyond the last breakpoint (PB, saturated). The dict
    and the table call them tilt and pan, never roll or pitch, and pan's sigma, the
    second column, is pan's. Catches names taken from the paper's axes by position."""
    model = gimbal_model("pan-tilt")
    params = model.law_defaults()["afsmc"]
    s = np.zeros((10, 2))
    s[:, 1] = 2.0 * np.asarray(params.breakpoints)[1, -1]   # beyond a7: saturated, PB
    usage = fuzzy_usage(_run(model.joints, s), params)
    assert list(usage["joints"]) == ["tilt", "pan"]
    tilt, pan = usage["joints"]["tilt"], usage["joints"]["pan"]
    assert tilt["set_share"]["ZO"] == 1.0 and tilt["linear_share"] == 1.0
    assert pan["set_share"]["PB"] == 1.0 and pan["saturated_share"] == 1.0
    assert (tilt["sigma_end"], pan["sigma_end"]) == (1.0, 2.0)
    assert usage["f_max_change"] == 0.5
    text = "\n".join(format_usage("afsmc", usage))
    lines = text.splitlines()
    assert lines[1].split()[0] == "tilt" and lines[2].split()[0] == "pan"
    assert "diagonal at the end: tilt 1, pan 1" in lines[3]
    assert not any(word in text for word in ("roll", "pitch", "yaw"))


def test_three_joints_of_another_order_keep_their_order():
    joints = ("head", "fork", "ring")
    params = gimbal_model("paper").law_defaults()["afsmc"]
    usage = fuzzy_usage(_run(joints, np.zeros((4, 3))), params)
    assert list(usage["joints"]) == list(joints)
    assert [usage["joints"][j]["sigma_end"] for j in joints] == [1.0, 2.0, 3.0]


def test_a_run_whose_joints_do_not_match_its_sliding_variables_is_refused():
    params = gimbal_model("paper").law_defaults()["afsmc"]
    with pytest.raises(ValueError, match="2 sliding variables for the joints roll, pitch, yaw"):
        fuzzy_usage(_run(("roll", "pitch", "yaw"), np.zeros((4, 2))), params)
