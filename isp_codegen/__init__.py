"""isp_codegen: derivation, generated code and closed-loop simulation of a three-axis ISP.

Run time only: nothing here imports SymPy. The generated functions are loaded by
``isp_codegen.model.load``.
"""
from __future__ import annotations

__version__ = "0.1.0"
