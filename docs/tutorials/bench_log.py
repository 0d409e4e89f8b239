# %% [markdown]
# # From a bench log to firmware
#
# CAD knows a gimbal's masses and tensors, not its bearing friction, its cable drag or its
# loop's latency. Here a pan-tilt head's CAD file (its axis moments 12 % off, no friction)
# meets a log of the head itself: plan the excitation, record the log (rehearsed here on
# the `pan-tilt` preset, whose parameters are known, with 16-bit encoders, angle noise and
# a 2 ms delay), fit the derived model to it, and fly, check and embed the fitted file.
# Each step is one `isp` command, as in a shell. [Identification](../../guide/identification.md)
# says what each flag does and how the fit works.

# %%
import json
import shlex
import subprocess
import sys
from pathlib import Path

from isp_codegen.config import tomllib  # tomli on Python 3.10


def isp(command: str, show: int = 30, expect: tuple[int, ...] = (0,)) -> int:
    """Run `isp COMMAND` as in a shell; print it and the first `show` lines it prints."""
    done = subprocess.run([sys.executable, "-m", "isp_codegen.cli", *shlex.split(command)],
                          capture_output=True, text=True)
    lines = (done.stdout + done.stderr).splitlines()
    print(f"$ isp {command}")
    print("\n".join(lines[:show] + (["..."] if len(lines) > show else [])))
    if done.returncode not in expect:
        raise RuntimeError(f"isp {command}: exit status {done.returncode}: {lines[-1:]}")
    return done.returncode

# %% [markdown]
# ## 1. What CAD says
#
# The head as its CAD model knows it: the pan yoke and the tilt body with their masses,
# centres of mass and tensors, and no friction at all.

# %%
Path("cad.toml").write_text('''\
name = "pan-tilt-cad"
description = "the pan-tilt head as its CAD model knows it: axis moments off, no friction"
stabilize = "direction"
los_axis = "x"
gravity = 9.81

[[joint]]
name = "pan"
axis = "z"
inertia = [6e-4, 4e-4, 5.6e-4, 0.0, 0.0, 0.0]
mass = 0.3
com = [0.0, 0.0, -0.015]

[[joint]]
name = "tilt"
axis = "y"
inertia = [2.1e-4, 3.5e-4, 3.97e-4, 0.0, -4e-6, 0.0]
mass = 0.35
com = [5e-4, 0.0, 2e-4]
''')

# %% [markdown]
# ## 2. The plan, and the log
#
# A multisine per joint on top of a weak holding PD, within the motor's torque and the
# joint's range. On a rig you play `tau_<joint>` and log `t`, `tau_<joint>` and
# `q_<joint>`; `--rehearse` flies the plan on the preset instead and writes that log.

# %%
isp("experiment --gimbal cad.toml --torque-limit 0.1 --range 0.3 --duration 20 "
    "--out plan.csv --rehearse pan-tilt --log bench.csv --angle-noise 2e-5 --seed 1")
print(Path("bench.csv").read_text().splitlines()[0][:120])

# %% [markdown]
# ## 3. Identify
#
# The fit of each joint's axis inertia, viscous and Coulomb friction and the torque's
# delay, each with its 95 % interval; `--out` writes the CAD file with the fitted values.

# %%
done = subprocess.run([sys.executable, "-m", "isp_codegen.cli", "identify", "bench.csv",
                       "--gimbal", "cad.toml", "--json", "--out", "fitted.toml"],
                      capture_output=True, text=True, check=True)
fit = json.loads(done.stdout)
for joint, params in fit["joints"].items():
    value, (lo, hi) = params["axis_inertia"]["value"], params["axis_inertia"]["ci95"]
    print(f"{joint}: axis inertia {value:.4e} kg m^2 (95 % {lo:.3e} .. {hi:.3e}), "
          f"viscous {params['viscous']['value']:.3g} N m s, "
          f"coulomb {params['coulomb']['value']:.3g} N m")
print(f"delay {1e3 * fit['delay_s']['value']:.3f} ms")

# %% [markdown]
# ## 4. Fly, check and embed the fitted head
#
# The fitted file is a gimbal file like any other.

# %%
fitted = tomllib.loads(Path("fitted.toml").read_text())
print([(j["name"], j["viscous"], j["coulomb"]) for j in fitted["joint"]])
isp("verify --gimbal fitted.toml", show=12, expect=(0, 1))
isp("simulate --gimbal fitted.toml --controller pid --motion boat --duration 2", show=8)
isp("embed --controller pid --gimbal fitted.toml --out firmware", show=4)
print(sorted(p.name for p in Path("firmware").iterdir()))
