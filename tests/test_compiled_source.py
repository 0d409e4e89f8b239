"""The C that runs is held to the standard of the C that is generated.

The closed loop's translation unit (CasADi's step, output and sample functions,
then the driver loop of isp_codegen/loop/c/driver.c) compiles under the strict flags,
for every controller and both the continuous and the sampled loop.
"""
from __future__ import annotations

import subprocess

import pytest

from isp_codegen.loop.closed_loop import ClosedLoop
from isp_codegen.loop.compiled import c_source, compiler
from isp_codegen.params import CONTROLLERS

STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
@pytest.mark.parametrize("sampled", [False, True], ids=["continuous", "sampled"])
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_closed_loop_source_compiles_under_strict_flags(controller, sampled, tmp_path):
    source = tmp_path / "isp_cl.c"
    source.write_text(c_source(ClosedLoop(controller, "full", sampled)))
    proc = subprocess.run([compiler(), *STRICT_FLAGS, "-fPIC", "-c", str(source),
                           "-o", str(tmp_path / "isp_cl.o")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[:3000]
