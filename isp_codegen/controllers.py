"""The controllers, each listed once: what every part of the toolchain needs to know of them.

A dependency-free leaf, like ``crosscheck_contract``: the derivation (``derive/``,
build time) and the run time both import it, so the paper's Table 3 and the
facts about each law live here and nowhere else.

Each :class:`ControllerInfo` says

- its name (what ``--controller`` and every table call it) and a title;
- the generated law it flies (``derive.controllers``: ``<name>_law``);
- its state blocks, in the closed loop's order, and their shapes per joint count
  (``"n"``: one per joint; ``"n x n"``: a joint-by-joint matrix);
- its parameter class (in ``isp_codegen.params``) and the parameter blocks its
  law takes from the loop's p;
- whether it is sampled by default (a discontinuous law is: see ``run_spec``);
- whether it has a sliding variable, a fuzzy part, adaptive gains;
- its Table 3 defaults (the paper's three joints, [roll, pitch, yaw]).

Beside the generated laws (:data:`REGISTRY`, whose C and SymPy the derivation
writes), laws written in Python with ``isp_codegen.law`` (``laws.py``) are
controllers too: the built-in ``none`` (no torque: the passive gimbal), registered
when ``laws`` is imported (the run time's configuration imports it), and a user's,
registered when its file is loaded (:func:`register_law`). Their entry
holds the law itself (``user_law``) and their parameter class is ``LawParams``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

#: The paper's Table 3, per joint [roll, pitch, yaw], with the project's own defaults
#: where the paper gives none (said beside each). Units: c [1/s], a [N m s/rad],
#: gamma [-], eta [-], breakpoints on s [rad/s], outputs [N m]; PID kp [N m/rad],
#: ki [N m/(rad s)], kd [N m s/rad].
TABLE3_SLIDING = {
    "c": (10.0, 30.0, 10.0),
    "a": (1.0, 3.0, 1.0),
    "gamma": ((10.0, 0.0, 1.0), (0.0, 10.0, 0.0), (1.0, 0.0, 10.0)),
    "eta": (16.0, 16.0, 16.0),
    #: Not in the paper: no leakage (sigma only grows, as the paper's law).
    "leak": (0.0, 0.0, 0.0),
    "breakpoints": ((-0.5, -0.2, -0.1, 0.0, 0.1, 0.2, 0.5),
                    (-1.0, -0.6, -0.5, 0.0, 0.5, 0.6, 1.0),
                    (-7.0, -3.0, -1.0, 0.0, 1.0, 3.0, 7.0)),
    "outputs": ((-1.0, -0.5, 0.0, 0.5, 1.0),
                (-3.0, -1.5, 0.0, 1.5, 3.0),
                (-1.0, -0.5, 0.0, 0.5, 1.0)),
    #: Not in the paper: identity lets each joint's fuzzy output act on its own joint.
    "f0": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    #: Not in the paper: sigma starts at zero.
    "sigma0": (0.0, 0.0, 0.0),
    #: Not in the paper: the robust modifications of the adaptation, all off (0).
    "f_leak": (0.0, 0.0, 0.0),
    "e_mod": (0.0, 0.0, 0.0),
    "f_bound": (0.0, 0.0, 0.0),
    "sigma_max": (0.0, 0.0, 0.0),
}
#: The smc baseline: the sliding-mode law with its adaptation off (``params.SmcParams``).
SMC_DEFAULTS = dict(TABLE3_SLIDING, gamma=((0.0,) * 3,) * 3, eta=(0.0, 0.0, 0.0))
TABLE3_PID = {"kp": (6.0, 6.0, 8.0), "ki": (20.0, 6.0, 20.0), "kd": (2.0, 2.0, 2.0)}


@dataclass(frozen=True)
class ControllerInfo:
    """One controller: see the module docstring."""

    name: str
    title: str
    #: The generated law's name (``model.load(law)``).
    law: str
    #: (block, shape) of its states in the closed loop, shape "n" or "n x n".
    states: tuple[tuple[str, str], ...]
    #: The class of its parameters in ``isp_codegen.params``.
    params_class: str
    #: The parameter blocks its law takes from the loop's p.
    law_parameters: tuple[str, ...]
    sampled_by_default: bool
    sliding: bool
    fuzzy: bool
    adaptive: bool
    #: Its Table 3 defaults (see :data:`TABLE3_SLIDING`, :data:`TABLE3_PID`).
    defaults: dict
    #: A law written in Python (``laws.Law``): the built-in ``none`` and a user's.
    user_law: Any = None

    @property
    def written(self) -> bool:
        """Whether it is a law written in Python (``laws.py``), not a generated one."""
        return self.user_law is not None

    @property
    def identity(self) -> str:
        """What tells two laws of one name apart: the name, and a law file's SHA-256."""
        sha = getattr(self.user_law, "sha256", None)
        return f"{self.name}@{sha[:16]}" if sha else self.name


_SLIDING_PARAMETERS = ("c", "a", "gamma", "eta", "leak", "breakpoints", "outputs", "f0",
                       "f_leak", "e_mod", "f_bound", "sigma_max")

#: Every controller, in the order of every table and JSON object.
REGISTRY: dict[str, ControllerInfo] = {
    info.name: info for info in (
        ControllerInfo(
            "afsmc", "adaptive fuzzy sliding mode (Eq. 16-29, 42)", "afsmc_law",
            (("sigma", "n"), ("f", "n x n")), "AfsmcParams", _SLIDING_PARAMETERS,
            sampled_by_default=False, sliding=True, fuzzy=True, adaptive=True,
            defaults=TABLE3_SLIDING),
        ControllerInfo(
            "pid", "PID baseline", "pid_law", (("integral", "n"),), "PidGains",
            ("kp", "ki", "kd"), sampled_by_default=False, sliding=False, fuzzy=False,
            adaptive=False, defaults=TABLE3_PID),
        # sign(s) is discontinuous: a digital switching law holds its torque over a
        # sample, so smc is flown sampled (at 1/step unless a rate is given).
        ControllerInfo(
            "smc", "sliding mode with a sign term", "smc_law",
            (("sigma", "n"), ("f", "n x n")), "SmcParams", _SLIDING_PARAMETERS,
            sampled_by_default=True, sliding=True, fuzzy=False, adaptive=False,
            defaults=SMC_DEFAULTS),
    )
}
#: The controllers' names, in the registry's order.
CONTROLLERS = tuple(REGISTRY)


#: Laws written in Python, by name: ``none`` and the user's laws loaded in this process.
WRITTEN: dict[str, ControllerInfo] = {}
#: Names that are not a law file's to take.
BUILTIN_NAMES = (*CONTROLLERS, "none")


def _written_info(law) -> ControllerInfo:
    return ControllerInfo(
        law.name, law.title, "", tuple((name, "n") for name in law.states), "LawParams",
        tuple(law.params), sampled_by_default=law.sampled, sliding=False, fuzzy=False,
        adaptive=False, defaults=dict(law.params), user_law=law)


def register_law(law) -> ControllerInfo:
    """Make a law written in Python (``laws.Law``) a controller under its name.

    The last law loaded under a name is the one that name flies (a law file edited and
    loaded again, or another file's law of the same name: the caches of the loops are
    keyed by :attr:`ControllerInfo.identity`, so nothing of the earlier one is flown).
    ValueError for a built-in controller's name.
    """
    if law.name in BUILTIN_NAMES and not law.builtin:
        raise ValueError(f"{law.where}: the law's name {law.name!r} is a built-in "
                         f"controller's; rename the function")
    WRITTEN[law.name] = _written_info(law)
    return WRITTEN[law.name]


def controller_info(name: str) -> ControllerInfo:
    """The entry for ``name`` (a generated law's or a written one's); ValueError naming
    the known ones otherwise."""
    if name in REGISTRY:
        return REGISTRY[name]
    if name in WRITTEN:
        return WRITTEN[name]
    raise ValueError(f"unknown controller {name!r}; choose from "
                     f"{', '.join(BUILTIN_NAMES)} or a law file PATH.py:FUNCTION")


def is_controller(name: str) -> bool:
    """Whether ``name`` is a controller (built-in, or a law loaded in this process)."""
    try:
        controller_info(name)
    except ValueError:
        return False
    return True
