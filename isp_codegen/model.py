"""Load the generated CasADi functions of the contract.

``load("dynamics_full")`` returns a ``casadi.Function`` with named inputs and
outputs; call it as ``f(q=..., dq=..., ...)["ddq"]``. The functions come from
``generated/functions.json``, written by ``make derive``; this module never
imports SymPy.

The folder is the one the environment variable ``ISP_CODEGEN_GENERATED`` names,
else ``isp_codegen/generated`` inside an installed wheel (package data), else
``generated/`` at the top of a checkout (editable installs).

``load(NAME, gimbal=PRESET_OR_PATH)`` returns the functions of any gimbal
(``mass_matrix``, ``generalized_forces``, ``dynamics``, ``los_rates``,
``kinetic_energy``, ``potential_energy``, ``kinematics``): a preset's from
``generated/gimbals/<preset>/``, a gimbal file's from the cache, where it is
derived on first use (see :mod:`isp_codegen.gimbal.gimbal_functions`).
"""
from __future__ import annotations

import json
import os
from functools import cache, lru_cache
from pathlib import Path

import casadi as ca

from .folders import generated_dir

#: The contract's functions (others may be generated beside them).
CONTRACT_FUNCTIONS = ("kinematics", "a_terms", "mass_matrix", "generalized_torques",
                      "dynamics_full", "dynamics_simplified", "los_rates")


@lru_cache(maxsize=4)
def _catalog(folder: Path) -> dict:
    path = folder / "functions.json"
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: run `make derive` to generate it")
    return json.loads(path.read_text())["functions"]


def names() -> list[str]:
    """Names of every generated function."""
    return sorted(_catalog(generated_dir()))


@cache
def _load(folder: Path, name: str) -> ca.Function:
    catalog = _catalog(folder)
    if name not in catalog:
        raise KeyError(f"no generated function {name!r}; known: {', '.join(sorted(catalog))}")
    return ca.Function.deserialize(catalog[name]["serialized"])


def load(name: str, gimbal: str | os.PathLike[str] | None = None) -> ca.Function:
    """The generated ``casadi.Function`` called ``name`` (see the contract's tables).

    Parameters
    ----------
    name : str
        A function name; without ``gimbal``, one of the paper's functions.
    gimbal : str or path, optional
        A preset's name (``isp gimbals``) or a gimbal file (derived on first use).

    Raises
    ------
    KeyError
        No such function.
    UserError
        A gimbal file that cannot be read or is not valid.
    """
    if gimbal is None:
        return _load(generated_dir(), name)
    from .gimbal.gimbal_functions import gimbal_folder
    return _load(gimbal_folder(gimbal), name)


def banner() -> list[str]:
    """The banner of the generated files: sources and SymPy/CasADi versions."""
    path = generated_dir() / "functions.json"
    return json.loads(path.read_text())["banner"]
