# %% [markdown]
# # Your own gimbal in ten minutes
#
# A two-axis pan-tilt head of your own, from its file to the C for its board: describe it,
# check the assumptions the controllers rest on, fly every controller on a boat, see why
# one wins, write its firmware, and sweep its uncertain inertia. Each step is one `isp`
# command, run here from Python as you would type it in a shell (`isp(...)` below prints
# the command and what it prints). Durations are short so that the page builds in
# seconds; on your gimbal use the defaults (60 s) and read [the main
# comparison](../../guide/compare.md) for what each figure means.

# %%
import json
import shlex
import subprocess
import sys
from pathlib import Path


def isp(command: str, show: int = 40, expect: tuple[int, ...] = (0,)) -> int:
    """Run `isp COMMAND` as in a shell; print it and the first `show` lines it prints.
    An exit status other than `expect` stops the tutorial (0: done, 1: a check failed,
    a run diverged or a requirement was not met, 2: bad input)."""
    done = subprocess.run([sys.executable, "-m", "isp_codegen.cli", *shlex.split(command)],
                          capture_output=True, text=True)
    lines = (done.stdout + done.stderr).splitlines()
    print(f"$ isp {command}")
    print("\n".join(lines[:show] + (["..."] if len(lines) > show else [])))
    if done.returncode not in expect:
        raise RuntimeError(f"isp {command}: exit status {done.returncode}: {lines[-1:]}")
    return done.returncode

# %% [markdown]
# ## 1. The file
#
# The joints from the base outward, each with its axis (in its parent's frame), the
# inertia of the body it turns (about that body's centre of mass, in its frame), its mass
# and centre of mass (here the camera sits 2 mm ahead of the tilt axis: a little
# nose-heavy) and its friction. [The gimbal-file format](../../reference/gimbal-files.md)
# has every key.

# %%
Path("my_gimbal.toml").write_text('''\
name = "my-pan-tilt"
description = "a pan-tilt head, the camera 2 mm ahead of the tilt axis"
stabilize = "direction"       # hold the line of sight (two joints)
los_axis = "x"

[[joint]]
name = "pan"
axis = "z"
inertia = [6e-4, 4e-4, 5e-4, 0.0, 0.0, 0.0]   # [kg m^2]
viscous = 0.01                                 # [N m s]
coulomb = 0.01                                 # [N m]

[[joint]]
name = "tilt"
axis = "y"
inertia = [2e-3, 3e-3, 3e-3, 0.0, 0.0, 0.0]
mass = 0.5                                     # [kg]
com = [0.002, 0.0, 0.0]                        # [m] from the axes' centre
viscous = 0.01
coulomb = 0.01
''')

# %% [markdown]
# ## 2. Verify: do the paper's assumptions hold for it?
#
# The controllers are designed on a simplified model; `isp verify` checks the
# simplifications numerically over the joints' range (exit status 1 when one fails).
# The first command on a new file derives its dynamics with SymPy (tens of seconds,
# once: the result is cached).

# %%
status = isp("verify --gimbal my_gimbal.toml", show=25)

# %% [markdown]
# ## 3. Compare every controller on a boat
#
# Two seconds of synthetic boat motion; `--out` writes the table, the JSON and (with
# `--plots`) the figures, `--report` one self-contained HTML file to send to a colleague.

# %%
status = isp("compare --gimbal my_gimbal.toml --motion boat --duration 2 --out out --plots "
             "--report out/report.html", show=14)
result = json.loads(Path("out/compare.json").read_text())
for name, run in result["controllers"].items():
    print(f"{name:6s} MAE pan {run['mae']['pan']:.2e} rad, tilt {run['mae']['tilt']:.2e} rad")

# %% [markdown]
# The tracking error of each joint, each controller:
#
# ![tracking error](out/tracking_error.png)
#
# and the torques they ask of the motors:
#
# ![torques](out/torques.png)
#
# ## 4. Analyze: why a controller wins
#
# The loop linearized about its reference: poles, the largest stable step, margins and
# the equivalent gains ([Analysis](../../guide/analysis.md)).

# %%
status = isp("analyze --gimbal my_gimbal.toml --controller afsmc", show=24)

# %% [markdown]
# ## 5. Embed: the controller's C for the board
#
# Standalone C99 for this gimbal's two joints, with its default gains
# ([On your board](../../guide/board.md)).

# %%
status = isp("embed --controller afsmc --gimbal my_gimbal.toml --out embedded")
header = Path("embedded/isp_afsmc.h").read_text()
print("\n".join(line for line in header.splitlines() if "N_JOINTS" in line or "JOINT_" in line))

# %% [markdown]
# ## 6. Sweep: the same head, its inertia uncertain
#
# Four draws of each body's inertia within +-20 %, on one worker: how much the pan
# joint's error moves ([Sweeps and clusters](../../guide/sweeps.md)).

# %%
Path("sweep.toml").write_text('''\
[sweep]
controllers = ["afsmc"]
motion = "boat"
duration = 0.5
runs = 4
seed = 1
gimbal = "my_gimbal.toml"

[sweep.vary]
"joint.pan.inertia" = { scale_uniform = 0.2 }
''')
status = isp("sweep sweep.toml --out sweep --workers 1", show=0)
summary = json.loads(Path("sweep/summary.json").read_text())
mae_pan = summary["controllers"]["afsmc"]["metrics"]["mae_pan"]
print(f"{summary['runs']} runs; afsmc MAE pan [rad]: min {mae_pan['min']:.4e}, "
      f"median {mae_pan['median']:.4e}, max {mae_pan['max']:.4e}")
