"""The closed loops and their backends built in this process, one per kind.

Building a :class:`~isp_codegen.loop.closed_loop.ClosedLoop` composes CasADi graphs
(tenths of a second to seconds) and building its compiled backend runs the C compiler
(or takes the library from the cache): :func:`closed_loop` and :func:`backend_for`
build each once per process, keyed by controller (a law file's with its content's
hash: ``ControllerInfo.identity``), plant, sampling and the gimbal's ``loop_key``.
``simulate`` flies them and ``analysis.linearize`` linearizes them, so that this
module, not ``simulate``, is what both import (no import circle through
``analysis.stability``, which ``simulate`` uses).
"""
from __future__ import annotations

import warnings
from collections.abc import Callable

from ..controllers import controller_info
from ..gimbal.gimbal_model import GimbalModel, gimbal_model
from .closed_loop import ClosedLoop
from .compiled import CasadiBackend, CompiledBackend, CompileError, build

_LOOPS: dict[tuple, ClosedLoop] = {}
_BACKENDS: dict[tuple, object] = {}


def closed_loop(controller: str, plant: str, sampled: bool = False,
                gimbal: GimbalModel | None = None) -> ClosedLoop:
    """The loop of ``controller`` on ``gimbal`` (None: the paper preset), built once per
    process."""
    gimbal = gimbal_model(gimbal)
    key = (controller_info(controller).identity, plant, sampled, gimbal.loop_key)
    if key not in _LOOPS:
        _LOOPS[key] = ClosedLoop(controller, plant, sampled, gimbal)
    return _LOOPS[key]


def backend_for(controller: str, plant: str, backend: str = "auto",
                notify: Callable[[str], None] | None = None, sampled: bool = False,
                gimbal: GimbalModel | None = None):
    """The compiled backend (built or taken from the cache), else CasADi's."""
    if backend not in ("auto", "compiled", "casadi"):
        raise ValueError(f"unknown backend {backend!r}")
    gimbal = gimbal_model(gimbal)
    key = (controller_info(controller).identity, plant, sampled, backend, gimbal.loop_key)
    if key in _BACKENDS:
        return _BACKENDS[key]
    loop = closed_loop(controller, plant, sampled, gimbal)
    if backend == "casadi":
        chosen = CasadiBackend(loop)
    else:
        try:
            chosen = CompiledBackend(loop, build(loop, notify=notify))
        except CompileError as exc:
            if backend == "compiled":
                raise
            warnings.warn(f"{exc}; falling back to CasADi's evaluation, which is much slower",
                          RuntimeWarning, stacklevel=2)
            chosen = CasadiBackend(loop)
    _BACKENDS[key] = chosen
    return chosen
