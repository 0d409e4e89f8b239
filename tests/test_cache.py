"""The compile cache verifies what it loads and survives a bad cache setting."""
from __future__ import annotations

import numpy as np
import pytest

from isp_codegen import folders
from isp_codegen.board import hardware
from isp_codegen.loop.closed_loop import ClosedLoop
from isp_codegen.loop.compiled import build, compiler
from isp_codegen.motion import BoatMotion

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler")


@pytest.fixture
def loop():
    return ClosedLoop("pid", "full", sampled=False)


@pytest.mark.parametrize("damage", ["truncated", "emptied", "overwritten"])
def test_a_damaged_cached_library_is_rebuilt(damage, loop, tmp_path, monkeypatch):
    monkeypatch.setenv("ISP_CODEGEN_CACHE", str(tmp_path))
    first = build(loop)
    assert first.compiled
    data = first.path.read_bytes()
    # Damage a copy and move it in: writing into the file this process has mapped
    # would fault here (another process damaging it is the case being tested).
    damaged = tmp_path / "damaged"
    damaged.write_bytes({"truncated": data[: len(data) // 3], "emptied": b"",
                         "overwritten": data[::-1]}[damage])
    damaged.replace(first.path)
    again = build(loop)
    assert again.compiled, "the damaged library was loaded instead of rebuilt"
    assert again.path.read_bytes() == data  # gcc is deterministic for one source and flags
    assert not build(loop).compiled  # and the rebuilt one is trusted next time


@pytest.mark.parametrize("setting", ["a_file", "read_only"])
def test_an_unusable_cache_falls_back_to_a_temporary_folder(setting, loop, tmp_path, monkeypatch):
    if setting == "a_file":
        target = tmp_path / "not-a-folder"
        target.write_text("x")
    else:
        target = tmp_path / "ro"
        target.mkdir()
        target.chmod(0o500)
        probe = target / "probe"
        try:  # root ignores permissions: then the case cannot be made here
            probe.write_text("x")
            probe.unlink()
            pytest.skip("running as a user that can write a read-only folder")
        except OSError:
            pass
    monkeypatch.setenv("ISP_CODEGEN_CACHE", str(target))
    monkeypatch.setattr(folders, "_FALLBACK_CACHE", [])
    with pytest.warns(RuntimeWarning, match="not usable"):
        library = build(loop)
    assert not library.path.is_relative_to(target)
    # The library built in the fallback folder flies: its steps are CasADi's own.
    fast, slow, x0 = _fifty_steps(loop, library)
    assert fast.diverged_at is None
    assert np.max(np.abs(fast.x - x0)) > MOVED  # the loop moved: something was computed
    np.testing.assert_allclose(fast.x, slow.x, rtol=BACKENDS_RTOL, atol=BACKENDS_ATOL)


#: The compiled driver and CasADi's virtual machine evaluate the same expressions in
#: another order: their states agree to rounding over a few dozen steps.
BACKENDS_RTOL, BACKENDS_ATOL = 1e-10, 1e-13
#: Fifty steps of 0.1 ms on the boat from a 0.1 rad error move the state by far more.
MOVED = 1e-6


def _fifty_steps(loop, library):
    """Fifty steps of the paper's PID loop on the boat through ``library`` and through
    CasADi, from the same state: (compiled chunk, CasADi chunk, start state)."""
    from isp_codegen.loop.closed_loop import DW_SLICE, MOTION_SIZE, W_SLICE
    from isp_codegen.loop.compiled import CasadiBackend, CompiledBackend
    from isp_codegen.loop.run_spec import LoopOptions
    from isp_codegen.params import Gimbal, PidGains

    h, n = 1e-4, 50
    p = loop.parameter_vector(Gimbal(), PidGains(), LoopOptions())
    x0 = loop.initial_state(np.array([0.1, -0.05, 0.2]), PidGains())
    grid = np.zeros((2 * n + 1, MOTION_SIZE))
    grid[:, W_SLICE], grid[:, DW_SLICE] = BoatMotion().rates(0.5 * h * np.arange(2 * n + 1))
    fast = CompiledBackend(loop, library).run(x0, grid, h, p, n, 10, 0)
    slow = CasadiBackend(loop).run(x0, grid, h, p, n, 10, 0)
    return fast, slow, x0


@pytest.mark.parametrize("damage", ["truncated", "overwritten"])
def test_a_damaged_hardware_library_is_rebuilt(damage, tmp_path, monkeypatch):
    """The hardware-in-the-loop driver goes through the same cache as the closed loop."""
    monkeypatch.setenv("ISP_CODEGEN_CACHE", str(tmp_path))

    def build():  # a new process's build: the per-process memo is left out
        monkeypatch.setattr(hardware, "_LIBRARIES", {})
        return hardware.build("pid")

    first = build()
    assert first.compiled and first.path.parent == tmp_path
    data = first.path.read_bytes()
    damaged = tmp_path / "damaged"   # moved in, as for the closed loop above
    damaged.write_bytes({"truncated": data[: len(data) // 3], "overwritten": data[::-1]}[damage])
    damaged.replace(first.path)
    again = build()
    assert again.compiled, "the damaged library was loaded instead of rebuilt"
    assert again.path == first.path and again.path.read_bytes() == data
    assert not build().compiled
    run = hardware.simulate_hardware("pid", BoatMotion(), 0.01, log_every=1)   # it flies
    assert np.all(np.isfinite(run.q)) and len(run.t) == 100


def test_a_build_reports_the_seconds_it_took(loop, tmp_path, monkeypatch):
    """`isp bench` reports the compile and the cache hit from these seconds: each lies
    within the wall time around its own call (a measurement, not a speed, is checked)."""
    import time
    monkeypatch.setenv("ISP_CODEGEN_CACHE", str(tmp_path))
    for expect_compiled in (True, False):
        before = time.perf_counter()
        built = build(loop)
        elapsed = time.perf_counter() - before
        assert built.compiled is expect_compiled
        assert 0 < built.seconds <= elapsed
    # The same for any translation unit (the hardware loop's goes this way).
    from isp_codegen.loop.compiled import build_library
    before = time.perf_counter()
    unit = build_library("double isp_twice(double x) { return 2 * x; }\n", "isp_test_twice")
    assert 0 < unit.seconds <= time.perf_counter() - before


_CONCURRENT_BUILD = """
import json, sys
from isp_codegen.c_library import build_library
built = build_library("double isp_thrice(double x) {{ return 3 * x; }}\\n", "isp_test_thrice")
built.handle.isp_thrice.restype = __import__("ctypes").c_double
built.handle.isp_thrice.argtypes = [__import__("ctypes").c_double]
print(json.dumps({{"compiled": built.compiled, "value": built.handle.isp_thrice(2.5)}}))
"""


def test_processes_that_build_one_library_at_once_compile_it_once(tmp_path):
    """Four processes (a sweep's workers, parallel tests on CI's empty cache) ask for one
    library at the same time: one compiles it, the others wait and load it; every one
    gets a working library, and the cache holds it whole, with no temporary left."""
    import json
    import os
    import subprocess
    import sys

    env = {**os.environ, "ISP_CODEGEN_CACHE": str(tmp_path)}
    procs = [subprocess.Popen([sys.executable, "-c", _CONCURRENT_BUILD.format()], env=env,
                              stdout=subprocess.PIPE, text=True) for _ in range(4)]
    outcomes = [json.loads(proc.communicate(timeout=300)[0].strip().splitlines()[-1])
                for proc in procs]
    assert all(proc.returncode == 0 for proc in procs)
    assert [o["value"] for o in outcomes] == [7.5] * 4
    assert sum(o["compiled"] for o in outcomes) == 1
    names = sorted(path.name for path in tmp_path.iterdir())
    assert len(names) == 3 and names[0].startswith("isp_test_thrice_")
    assert [name.rsplit(".so", 1)[1] for name in names] == ["", ".lock", ".sha256"]
