"""The library faces: what the commands print comes from objects a Python caller gets."""
from __future__ import annotations

import json

import numpy as np
import pytest

import isp_codegen
from isp_codegen import cli
from isp_codegen.errors import UserError

#: The same runs flown twice in one process (the same compiled loop, inputs and
#: order of operations) give the same bits.
SAME_RUN_RTOL = 0.0


def test_compare_from_python_is_what_isp_compare_prints(capsys):
    comparison = isp_codegen.compare("sine", 0.05, gimbal="pan-tilt", controllers=["pid"])
    payload = comparison.to_json()
    assert list(payload["controllers"]) == ["pid"]
    assert set(payload["controllers"]["pid"]["mae"]) == {"tilt", "pan"}
    assert comparison.status == 0 and "Mean absolute error" in comparison.to_table()
    assert cli.main(["compare", "--gimbal", "pan-tilt", "--motion", "sine", "--duration", "0.05",
                     "--controllers", "pid", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    for joint in ("tilt", "pan"):
        assert printed["controllers"]["pid"]["mae"][joint] == pytest.approx(
            payload["controllers"]["pid"]["mae"][joint], rel=SAME_RUN_RTOL)


def test_compare_refuses_what_it_cannot_fly_before_any_run():
    with pytest.raises(UserError, match="controllers"):
        isp_codegen.compare("sine", 0.05, controllers=["lqr"])
    with pytest.raises(UserError, match="metrics.skip"):
        isp_codegen.compare("sine", 0.05, skip=1.0)


def test_analyze_from_python_keys_its_figures_by_the_gimbals_joints():
    analysis = isp_codegen.analyze(["pid"], gimbal="pan-tilt")
    assert set(analysis.to_json()["controllers"]["pid"]["margins"]) == {"tilt", "pan"}
    text = analysis.to_table()
    assert "tilt" in text and "pan" in text
    assert np.isfinite(analysis["controllers"]["pid"]["max_stable_rk4_step_s"])


def test_unknown_names_are_not_library_faces():
    with pytest.raises(AttributeError):
        isp_codegen.no_such_face  # noqa: B018
