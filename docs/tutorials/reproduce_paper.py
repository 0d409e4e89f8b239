# %% [markdown]
# # Reproduce the paper
#
# The paper's gimbal (Table 2), its equations checked one by one against our derivation,
# its simplifying assumptions checked numerically, and its comparison (Table 1: the
# adaptive fuzzy sliding-mode controller against a PID) flown again, here from the Python
# library rather than the command line. The runs are short (2 s) so that the page builds
# in seconds; `make run` flies the full 60 s. [The paper, checked](../../guide/paper.md)
# says what the paper leaves ambiguous and how each point was settled.

# %%
import json

import matplotlib

import isp_codegen
from isp_codegen import model
from isp_codegen.folders import generated_dir  # generated/, in a checkout or a wheel

matplotlib.use("Agg")  # figures to files: no display needed
import matplotlib.pyplot as plt

# %% [markdown]
# ## 1. The equations, checked
#
# `make derive` compares each equation the paper prints with the derivation, numerically
# at random states, and writes the verdicts to `generated/crosscheck.json`.

# %%
checks = json.loads((generated_dir() / "crosscheck.json").read_text())
for entry in checks:
    print(f"{entry['id']:14s} {entry['paper_eq']:18s} {entry['verdict']:9s} "
          f"max |diff| {entry['max_abs_diff']:.1e}")

# %% [markdown]
# ## 2. The dynamics, evaluated
#
# The generated functions are CasADi functions with named inputs; the paper's gimbal at
# a tilted pose, the base rolling at 0.05 rad/s, no torque:

# %%
paper_inertia = [4e-4, 2.53e-4, 2.53e-4, 4.98e-3, 2.02e-3, 3.46e-3, 6.55e-3, 1.46e-3, 5.46e-3]
f = model.load("dynamics_full")
ddq = f(q=[0.1, -0.05, 0.2], dq=[0, 0, 0], w=[0.05, 0, 0], dw=[0, 0, 0], tau=[0, 0, 0],
        inertia=paper_inertia, viscous=[0.01] * 3, coulomb=[0.01] * 3)["ddq"]
print("ddq [roll, pitch, yaw] [rad/s^2]:", [f"{v:.4e}" for v in ddq.full().ravel()])

# %% [markdown]
# ## 3. Table 1, flown again
#
# Every controller on the paper's sine motion; `to_table()` is what `isp compare` prints,
# the paper's Table 1 beside ours.

# %%
comparison = isp_codegen.compare("sine", 2.0)
print("\n".join(comparison.to_table().splitlines()[:16]))

# %%
mae = {name: run["mae"] for name, run in comparison.to_json()["controllers"].items()}
for axis in ("roll", "pitch", "yaw"):
    reduction = 100 * (1 - mae["afsmc"][axis] / mae["pid"][axis])
    print(f"{axis:5s}: AFSMC {mae['afsmc'][axis]:.2e} rad, PID {mae['pid'][axis]:.2e} rad, "
          f"reduction {reduction:.0f} %")

# %%
fig, ax = plt.subplots(figsize=(6, 3))
axes = ["roll", "pitch", "yaw"]
for k, name in enumerate(("afsmc", "pid", "smc")):
    ax.bar([i + 0.27 * (k - 1) for i in range(3)], [mae[name][a] for a in axes], 0.27, label=name)
ax.set_xticks(range(3), axes)
ax.set_yscale("log")
ax.set_ylabel("MAE, Eq. (43) [rad]")
ax.legend()
fig.tight_layout()
fig.savefig("mae_sine.png", dpi=100)

# %% [markdown]
# ![MAE per axis](mae_sine.png)
#
# On this short sine run the adaptive controller beats the PID on roll and pitch, as in
# the paper, and not on yaw, where its fuzzy slope is the smallest and PID's integrator
# helps: [What the numbers say](../../guide/compare.md#what-the-numbers-say) measures it
# on the full 60 s boat run.
