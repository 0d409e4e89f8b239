"""The project installs as a package: a wheel, in a fresh environment, away from the checkout.

The wheel carries the run time, the derivation as ``isp_codegen.derive`` (nothing
named ``derive`` at the top of site-packages) and the generated functions as
package data. Its dependencies are taken from the test environment (a path file
pointing at its site-packages) so that the test needs no network; the project
itself comes only from the wheel.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet",
                           "-w", str(out), str(ROOT)], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot build a wheel here (no network for the build backend?): "
                    f"{proc.stderr.strip()[-500:]}")
    (path,) = out.glob("isp_codegen-*.whl")
    path.with_suffix(".log").write_text(proc.stdout + proc.stderr)
    return path


def test_the_build_prints_no_packaging_warnings(wheel):
    """Every data folder is declared (pyproject.toml): setuptools has nothing to warn of
    (it warned of seven data folders, each several times, before they were declared)."""
    log = wheel.with_suffix(".log").read_text()
    assert "Warning" not in log and "absent from the `packages`" not in log, log[-2000:]


@pytest.fixture(scope="module")
def fresh_env(wheel, tmp_path_factory) -> Path:
    env = tmp_path_factory.mktemp("env") / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(env)], check=True)
    python = env / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "--quiet", "--no-deps", "--no-index",
                    str(wheel)], check=True)
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                          capture_output=True, text=True, check=True).stdout.strip()
    # Dependencies (casadi, numpy, sympy, matplotlib) from this environment; a path
    # file does not run the .pth files of the folder it adds, so this environment's
    # editable install of the project stays out.
    Path(site, "test_dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    return env


def test_wheel_holds_the_package_data_and_no_top_level_derive(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {name.split("/")[0] for name in names}
    assert "derive" not in tops
    assert {"isp_codegen/generated/functions.json", "isp_codegen/generated/crosscheck.json",
            "isp_codegen/derive/functions.py", "isp_codegen/loop/c/driver.c",
            "isp_codegen/loop/c/interval_stats.c", "isp_codegen/board/c/hardware.c",
            "isp_codegen/gimbals/paper.toml"} <= set(names)


def _run(env: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    clean = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "ISP_CODEGEN_GENERATED")}
    return subprocess.run([str(env / "bin" / args[0]), *args[1:]], cwd=cwd, env=clean,
                          capture_output=True, text=True, timeout=600)


def test_installed_package_runs_away_from_the_checkout(fresh_env, tmp_path):
    where = _run(fresh_env, tmp_path, "python", "-c",
                 "import isp_codegen, isp_codegen.model as m; print(isp_codegen.__file__); "
                 "print(m.generated_dir())")
    assert where.returncode == 0, where.stderr
    package_file, generated = where.stdout.split()
    assert Path(package_file).is_relative_to(fresh_env) and Path(generated).is_relative_to(fresh_env)
    no_derive = _run(fresh_env, tmp_path, "python", "-c", "import derive")
    assert no_derive.returncode != 0 and "ModuleNotFoundError" in no_derive.stderr

    verify = _run(fresh_env, tmp_path, "isp", "verify", "--json")
    assert verify.returncode == 0, verify.stderr  # the paper's gimbal meets its assumptions
    report = json.loads(verify.stdout)
    assert report["all_hold"] is True and report["checks"]

    compare = _run(fresh_env, tmp_path, "isp", "compare", "--motion", "sine", "--duration", "0.5",
                   "--json")
    assert compare.returncode == 0, compare.stderr
    payload = json.loads(compare.stdout)
    assert set(payload["controllers"]) == {"afsmc", "pid", "smc"}
    assert all(v > 0 for v in payload["controllers"]["afsmc"]["mae"].values())


def test_wheel_holds_the_gimbal_presets_and_their_derivation(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for preset in ("paper", "paper-imbalanced", "pan-tilt", "yaw-roll-pitch"):
        assert f"isp_codegen/gimbals/{preset}.toml" in names
        assert f"isp_codegen/generated/gimbals/{preset}/functions.json" in names
        assert f"isp_codegen/generated/gimbals/{preset}/embedded/isp_afsmc.c" in names
    assert "isp_codegen/derive/gimbal/dynamics.py" in names


def test_installed_package_derives_a_gimbal_file(fresh_env, tmp_path):
    """A plain install is enough for a user's gimbal: the presets ship generated, and a
    file is derived on first use (SymPy is a dependency) into the cache."""
    listing = _run(fresh_env, tmp_path, "isp", "gimbals")
    assert listing.returncode == 0 and listing.stdout.split()[0] == "paper", listing.stderr
    (tmp_path / "head.toml").write_text(
        '[[joint]]\nname = "pan"\naxis = "z"\ninertia = [6e-4, 4e-4, 5e-4, 0, 0, 0]\n'
        'mass = 0.2\ncom = [0.0, 0.001, -0.01]\n'
        '[[joint]]\nname = "tilt"\naxis = "y"\ninertia = [2e-4, 4e-4, 4e-4, 0, 0, 0]\n')
    code = ("import os; os.environ['ISP_CODEGEN_CACHE'] = 'cache'; "
            "from isp_codegen import model; "
            "print(model.load('dynamics', gimbal='head.toml').size1_in(0), "
            "model.load('dynamics', gimbal='yaw-roll-pitch').size1_in(0))")
    proc = _run(fresh_env, tmp_path, "python", "-c", code)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["2", "3"]
    assert "deriving the gimbal 'head'" in proc.stderr
