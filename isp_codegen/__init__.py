"""isp_codegen: derivation, generated code and closed-loop simulation of gimbals (ISPs).

Run time only: nothing here imports SymPy (except to derive a user's gimbal file on
first use). The generated functions are loaded by ``isp_codegen.model.load``.

The library's faces, imported on first use (so that ``import isp_codegen`` and
``isp --help`` stay quick):

- ``isp_codegen.compare(motion, duration, gimbal=..., ...)``: every controller on
  one motion, a ``studies.comparison.Comparison`` with ``to_json()`` and ``to_table()``;
- ``isp_codegen.analyze(controllers, gimbal=..., ...)``: the loop linearized, an
  ``analysis.report.Analysis`` with ``to_json()`` and ``to_table()``;
- ``isp_codegen.isolation(controllers, gimbal=..., ...)``: disturbance rejection
  against frequency, an ``analysis.isolation.Isolation`` (``to_json()``, ``to_table()``);
- ``isp_codegen.loop.simulate.simulate(controller, motion, duration, gimbal=...)``: one
  run's log (``simulate.Result``), and ``isp_codegen.gimbal.gimbal_model.gimbal_model`` for
  a gimbal's functions, bodies and kinematics.
"""
from __future__ import annotations

__version__ = "0.1.0"

#: Library functions exported at the top, by the module that defines them.
_EXPORTS = {"compare": "studies.comparison", "analyze": "analysis.report", "law": "laws",
            "isolation": "analysis.isolation"}


def __getattr__(name: str):
    if name in _EXPORTS:
        from importlib import import_module

        return getattr(import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
