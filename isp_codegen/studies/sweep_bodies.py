"""The gimbal a sweep flies, and its bodies' parameters as sweep keys (``isp sweep``).

``gimbal = "NAME|PATH"`` in a sweep file's [sweep] table names a preset (``isp
gimbals``) or a gimbal file (a path relative to the sweep file); without it the
runs fly the paper's functions, as ``sweep`` always did. Every run flies that
gimbal with the config's gains, which default to the gimbal's own
(``GimbalModel.law_defaults``, from the file's bodies: the controller a designer
would ship, flown against every drawn body).

The bodies of a gimbal other than the ``paper`` preset are in its file, not in
the config: a sweep varies them under keys that name a joint and a field of its
[[joint]] table, optionally one component::

    joint.<joint>.inertia[.i]   # i = 0..5: Ixx, Iyy, Izz, Ixy, Ixz, Iyz [kg m^2]
    joint.<joint>.mass          # [kg]
    joint.<joint>.com[.i]       # i = 0..2: x, y, z of the body's frame [m]
    joint.<joint>.viscous       # [N m s]
    joint.<joint>.coulomb       # [N m]
    joint.<joint>.<plant key>   # shaft_stiffness, torque_constant, cable_stiffness, ...:
                                # those of the elements the joint has in its file

(``joint.tilt.mass``, ``joint.tilt.com.0``, ``joint.pan.inertia.2``). A relative
distribution is relative to the file's value. The ``paper`` preset takes its
bodies from the config's [gimbal] (``gimbal.inertia`` ...), as the paper's
functions do, so it has no joint keys; any other gimbal has no [gimbal].

A drawn body or plant value changes the run's physics through the loop's parameter vector p
(``ClosedLoop.parameter_vector``), never through a new derivation or compile:
the generated functions take every body parameter as an input, and a component
the file sets to zero, a structural zero of its loop, is freed for the sweep
(``GimbalModel.with_free_bodies``) when a key varies it, so one compiled loop a
controller flies every draw. A draw that no body can have (an inertia tensor not
positive definite or beyond the triangle inequality, a negative mass or
friction) fails the gimbal file's own checks, and its run is ``invalid`` with
their message. A plant key varies only an element the joint has in its file (the
loop's structure: its states and their equations): a key of one it lacks is refused
when the sweep is read, and a draw at zero, which would remove the element, is an
``invalid`` run.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import UserError
from ..gimbal.gimbal_file import GimbalDescription, gimbal_from_tables, gimbal_toml, is_preset
from ..gimbal.gimbal_model import GimbalModel, gimbal_model
from ..loop.plant_elements import element_of, elements_present, parameter_keys

#: The first part of a key that varies a joint's body.
JOINT_KEY = "joint"
#: Where each field of a [[joint]] table sits among the body parameters of the loop,
#: and its size per joint; viscous and coulomb are always in p (never structural zeros).
_BODY_BLOCKS = {"inertia": ("body_inertia", 6), "mass": ("mass", 1), "com": ("com", 3)}
_FIELDS = ("inertia", "mass", "com", "viscous", "coulomb")


def is_joint_key(key: str) -> bool:
    """Whether a sweep key varies a gimbal's body (``joint.<name>...``)."""
    return key.split(".")[0] == JOINT_KEY


def resolve_gimbal(value: Any, folder: Path, fail) -> str:
    """A preset's name as it is; a file's path made absolute from the sweep file's folder."""
    if not isinstance(value, str) or not value:
        fail(f"sweep.gimbal must be a preset's name (isp gimbals) or a gimbal file, got {value!r}")
    return value if is_preset(value) else str((folder / value).resolve())


def joint_tables(gimbal: GimbalDescription) -> dict[str, Any]:
    """The gimbal's bodies as the sweep keys reach them: ``{"joint": {name: {field: value}}}``,
    plain lists and floats, the joints in the file's order (from the base outward): the
    body fields and the plant keys of the elements the joint has."""
    tables = {}
    for j in gimbal.joints:
        table = {field: value for field, value in j.to_dict().items() if field in _FIELDS}
        set_in_file = j.plant.to_dict()
        # back_emf_constant left to its default follows torque_constant (a drawn k_t too)
        table.update({key: float(getattr(j.plant, key)) for key in parameter_keys(j.plant)
                      if key != "back_emf_constant" or key in set_in_file})
        tables[j.name] = table
    return {JOINT_KEY: tables}


def drawn_gimbal(gimbal: GimbalDescription, tables: dict[str, Any], source: str
                 ) -> GimbalDescription:
    """``gimbal`` with the bodies of ``tables`` (:func:`joint_tables`' form), checked as a
    gimbal file is; UserError naming the joint and the problem for a body no body can be."""
    data = {"name": gimbal.name, "description": gimbal.description,
            "stabilize": gimbal.stabilize, "los_axis": gimbal.los_axis,
            "gravity": gimbal.gravity,
            "joint": [{"name": j.name, "axis": j.axis, **j.plant.to_dict(),
                       **tables[JOINT_KEY][j.name]} for j in gimbal.joints]}
    drawn = gimbal_from_tables(json.loads(json.dumps(data)), source=source)
    for j, was, now in zip(gimbal.state_names, elements_present(gimbal),
                           elements_present(drawn)):
        if was != now:   # a drawn key at zero turns its element off: another loop
            raise UserError(f"{source}: joint {j}: a drawn plant key at zero would remove an "
                            f"element of the joint (its loop is the file's; keep the draws "
                            f"above zero)")
    return drawn


def drawn_gimbal_toml(gimbal: GimbalDescription, tables: dict[str, Any], source: str) -> str:
    """The gimbal file of :func:`drawn_gimbal` (what ``isp simulate --gimbal`` reads)."""
    return gimbal_toml(drawn_gimbal(gimbal, tables, source))


def free_components(gimbal: GimbalDescription, keys: list[str]) -> dict[str, list[bool]]:
    """The body components the joint keys among ``keys`` vary, as masks in the layout of
    ``GimbalDescription.parameters`` (state order): what the sweep's loop frees.

    The keys have been checked against :func:`joint_tables` (a joint and a field that
    exist, an index in range).
    """
    names, n = gimbal.state_names, gimbal.n_joints
    free = {block: [False] * (size * n) for block, size in _BODY_BLOCKS.values()}
    for key in keys:
        if not is_joint_key(key):
            continue
        _, joint, field, *index = key.split(".")
        if field not in _BODY_BLOCKS:
            continue
        block, size = _BODY_BLOCKS[field]
        k = names.index(joint)
        for i in ([int(index[0])] if index else range(size)):
            free[block][k * size + i] = True
    return free


def check_keys_for(model: GimbalModel | None, keys: list[str], fail) -> None:
    """Refuse keys that set bodies the flown gimbal does not take from there."""
    joint_keys = [k for k in keys if is_joint_key(k)]
    body_keys = [k for k in keys if k.split(".")[0] == "gimbal"]
    if model is None and joint_keys:
        fail(f"{joint_keys[0]}: joint keys vary a gimbal file's bodies: name the gimbal in "
             f"sweep.gimbal (the paper's bodies are gimbal.inertia, gimbal.viscous, "
             f"gimbal.coulomb)")
    if model is not None and model.is_paper and joint_keys:
        fail(f"{joint_keys[0]}: the paper's gimbal takes its bodies from the config's [gimbal]: "
             f"vary gimbal.inertia, gimbal.viscous or gimbal.coulomb")
    if model is not None and not model.is_paper:
        for key in joint_keys:
            parts = key.split(".")
            joint = next((j for j in model.description.joints
                          if len(parts) > 2 and j.name == parts[1]), None)
            element = element_of(parts[2]) if joint is not None else None
            if element is None:
                continue   # not a plant key (the body fields; a bad key fails later)
            if parts[2] == "back_emf_constant" and \
                    parts[2] not in joint.plant.to_dict() and joint.plant.electrics:
                fail(f"{key}: the joint {joint.name} leaves back_emf_constant to its default "
                     f"(torque_constant, which it follows when that is drawn): set it in the "
                     f"file to vary it on its own")
            if parts[2] not in parameter_keys(joint.plant):
                fail(f"{key}: the joint {joint.name} of {model.name} has no "
                     f"{element[0].replace('_on', '').replace('_', '-')} element in its "
                     f"file ({element[1]} = 0): a sweep varies the plant elements the "
                     f"file has (set {element[1]} there first)")
    if model is not None and not model.is_paper and body_keys:
        fail(f"{body_keys[0]}: the gimbal {model.name} takes its bodies from its file, not "
             f"from [gimbal]: vary joint.<joint>.<field> (joints: "
             f"{', '.join(j.name for j in model.description.joints)}; fields: "
             f"{', '.join(_FIELDS)})")


#: The models this process has flown, by (spec, freed components): a worker builds
#: one per sweep, not one per run (a file's model reads and hashes the file).
_FLOWN: dict[tuple[str, str], GimbalModel] = {}


def flown_model(spec: str, free: dict[str, list[bool]], content_hash: str = "") -> GimbalModel:
    """The gimbal ``spec`` with the components ``free`` marks freed (built once per process).

    ``content_hash``: the file's when the sweep was read; a file changed since is a
    UserError (its runs would not be the sweep's).
    """
    key = (spec, json.dumps(free, sort_keys=True))
    if key not in _FLOWN:
        _FLOWN[key] = gimbal_model(spec).with_free_bodies(
            {name: np.array(mask, dtype=bool) for name, mask in free.items()})
    model = _FLOWN[key]
    if content_hash and model.description.content_hash != content_hash:
        raise UserError(f"{spec}: the gimbal file changed since the sweep was read")
    return model
