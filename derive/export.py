"""Write generated/: CasADi functions, their C code and the equations for people.

Outputs (all deterministic for pinned SymPy and CasADi versions):

- ``functions.json``: every function serialized by CasADi, with a banner.
- ``isp_model.c`` / ``isp_model.h``: the same functions as C (symbols ``isp_<name>``).
- ``equations.md``: the derived equations in LaTeX.

``write_generated(folder)`` writes them all; ``check_generated`` regenerates into a
temporary folder and diffs.
"""
from __future__ import annotations

import difflib
import json
import os
import tempfile
from pathlib import Path

import casadi as ca
import sympy as sp

from .functions import FunctionSpec, derive_all
from .stamp import C_EPILOGUE, C_PROLOGUE, banner_lines, source_stamp
from .to_casadi import SympyToCasadi

C_BASENAME = "isp_model"
#: Lines of diff shown per stale file (a stamp change alone touches every banner).
DIFF_LINES_SHOWN = 200
def is_fresh(folder: Path) -> bool:
    """True when ``folder`` was generated from the current sources and versions."""
    try:
        doc = json.loads((folder / "functions.json").read_text())
    except (OSError, ValueError):
        return False
    return doc.get("stamp") == source_stamp()


def casadi_function(spec: FunctionSpec, name: str | None = None) -> ca.Function:
    """Translate a spec into a ``casadi.Function`` with named SX inputs and outputs."""
    symbol_map = {}
    sx_inputs = []
    for in_name, symbols in spec.inputs:
        sx = ca.SX.sym(in_name, symbols.shape[0])
        sx_inputs.append(sx)
        symbol_map.update({sym: sx[k] for k, sym in enumerate(symbols)})
    translate = SympyToCasadi(symbol_map)
    for symbol, expr in spec.intermediates:
        translate.bind(symbol, translate(expr))
    sx_outputs = [translate(expr) for _, expr in spec.outputs]
    return ca.Function(name or spec.name, sx_inputs, sx_outputs,
                       [n for n, _ in spec.inputs], [n for n, _ in spec.outputs])


def casadi_functions() -> dict[str, ca.Function]:
    return {name: casadi_function(spec) for name, spec in derive_all().functions.items()}


def _write_functions_json(folder: Path, functions: dict[str, ca.Function]) -> None:
    doc = {
        "banner": banner_lines(),
        "stamp": source_stamp(),
        "functions": {
            name: {
                "doc": derive_all().functions[name].doc,
                "inputs": list(f.name_in()),
                "outputs": list(f.name_out()),
                "serialized": f.serialize(),
            }
            for name, f in functions.items()
        },
    }
    (folder / "functions.json").write_text(json.dumps(doc, indent=1) + "\n")


def _c_banner() -> str:
    return "/*\n" + "".join(f" * {line}\n" for line in banner_lines()) + " */\n"


def _write_c(folder: Path, functions: dict[str, ca.Function]) -> None:
    gen = ca.CodeGenerator(f"{C_BASENAME}.c", {"with_header": True, "verbose": False})
    for name, f in functions.items():
        gen.add(_renamed(f, f"isp_{name}"))
    with tempfile.TemporaryDirectory() as tmp:
        gen.generate(tmp + "/")
        for suffix in (".c", ".h"):
            text = (Path(tmp) / f"{C_BASENAME}{suffix}").read_text()
            if suffix == ".c":
                text = C_PROLOGUE + text + C_EPILOGUE
            (folder / f"{C_BASENAME}{suffix}").write_text(_c_banner() + text)




def _renamed(f: ca.Function, name: str) -> ca.Function:
    args = [f.sx_in(k) for k in range(f.n_in())]
    return ca.Function(name, args, f.call(args), list(f.name_in()), list(f.name_out()))


_LATEX_NAMES = {
    "dp": r"\dot{p}", "dq": r"\dot{q}", "dr": r"\dot{r}",
    "dphi": r"\dot{\phi}", "dtheta": r"\dot{\theta}", "dpsi": r"\dot{\psi}",
    "ddphi": r"\ddot{\phi}", "ddtheta": r"\ddot{\theta}", "ddpsi": r"\ddot{\psi}",
}


def _latex(expr) -> str:
    names = {s: _LATEX_NAMES.get(s.name, sp.latex(s)) for s in expr.free_symbols}
    return sp.latex(expr, symbol_names=names)


def _write_equations(folder: Path) -> None:
    d = derive_all()
    out = ["<!-- " + " | ".join(banner_lines()) + " -->", "",
           "# Derived equations of the three-axis gimbal", "",
           "Frames B -> Y (psi about z) -> P (theta about y) -> R (phi about x); base body "
           "rates $[p, q, r]$ in B. Vectors are in each gimbal's own frame.", ""]
    out += ["## Kinematics (paper Eq. 3-5)", ""]
    for name, w in (("yaw", d.kinematics.w_yaw), ("pitch", d.kinematics.w_pitch),
                    ("roll", d.kinematics.w_roll)):
        out += [f"$$\\omega_{{\\mathrm{{{name}}}}} = {_latex(w)}$$", ""]
    out += ["## Mass matrix and A-terms (App. A1 Eq. 4-10)", "",
            "$M(q)\\,\\ddot q = [MXR, MYP, MZY]^T$, rows and columns "
            "$[\\phi, \\theta, \\psi]$:", "",
            f"$$M = {_latex(d.dynamics.mass_matrix)}$$", ""]
    for name, expr in d.dynamics.a_terms.items():
        gimbal, angle = name[2], name[3:]  # "A_Ypsi" -> Y, psi
        out += [f"$$ A_{{{gimbal}\\{angle}}} = {_latex(expr)} $$", ""]
    out += ["## Generalized torques (App. A1 Eq. 11-13)", "",
            "Joint torque $M_i = \\tau_i - D_i \\dot q_i - F_i\\,\\mathrm{sign}(\\dot q_i)$ minus "
            "the Euler terms that do not multiply $\\ddot q$.", ""]
    for name, expr in zip(("MXR", "MYP", "MZY"), d.dynamics.generalized_torques):
        out += [f"$$ \\mathrm{{{name}}} = {_latex(expr)} $$", ""]
    out += ["## Full dynamics (Eq. 7)", "",
            "$\\ddot q = M(q)^{-1} [MXR, MYP, MZY]^T$, solved by Cramer's rule.", "",
            "## Simplified dynamics (Eq. 12, Assumption 1: $I_{Ry} = I_{Rz}$)", "",
            f"$$M_s = {_latex(d.simplified.mass_matrix)}$$", "",
            f"$$M_s^{{-1}} = {_latex(d.simplified.inverse_mass_matrix)}$$", "",
            "## Line-of-sight rates", "",
            "Joint rates that keep $\\omega_{\\mathrm{roll}} = 0$:", "",
            f"$$\\dot q_{{ref}} = {_latex(d.los.dq)}$$", "",
            "## Controller laws (Eq. 16-29, 42)", "",
            "Generated as `afsmc_law`, `smc_law` and `pid_law` (see derive/controllers.py "
            "for how the paper's ambiguities are read), with $e = q - q_{ref}$:", "",
            "$$s = \\dot e + c\\,e, \\qquad \\tau = -\\left((a + \\sigma)\\,s + f\\,u_f\\right), "
            "\\qquad \\dot f_{ij} = \\gamma_{ij}\\,s_i\\,u_{f,j}, \\qquad "
            "\\dot\\sigma_i = \\eta_i s_i^2 - \\lambda_i \\sigma_i$$", "",
            "$u_{f,i}$ is the weighted mean (Eq. 42) of five triangular sets on $s_i$ "
            "(set $k$: feet $a_k$, $a_{k+2}$, peak $a_{k+1}$; $s_i$ clamped to "
            "$[a_2, a_6]$) for `afsmc_law`, and $\\Phi_{i,PB}\\,\\mathrm{sign}(s_i)$ for "
            "`smc_law`; `pid_law` is $\\tau = -(K_p e + K_i \\int e\\,dt + K_d \\dot e)$.", ""]
    (folder / "equations.md").write_text("\n".join(out))


def _write_all(folder: Path) -> None:
    functions = casadi_functions()
    _write_functions_json(folder, functions)
    _write_c(folder, functions)
    _write_equations(folder)
    from .crosscheck import write_crosscheck  # imports export's banner: keep it out of the module top
    write_crosscheck(folder)
    from .embedded import EMBEDDED_DIR, write_embedded  # likewise
    d = derive_all()
    write_embedded(folder / EMBEDDED_DIR, d.los.dq, d.chain.syms.q, d.chain.syms.w)


def write_generated(folder: Path) -> list[Path]:
    """Regenerate every file of generated/ into ``folder``; returns the files written.

    Everything is written into a temporary folder first and moved into place only
    when all of it succeeded, so a failure leaves ``folder`` as it was.
    """
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder.parent, prefix=".generated-") as tmp:
        _write_all(Path(tmp))
        written = []
        for path in sorted(Path(tmp).rglob("*")):
            if path.is_dir():
                (folder / path.relative_to(tmp)).mkdir(exist_ok=True)
                continue
            target = folder / path.relative_to(tmp)
            os.replace(path, target)
            written.append(target)
    return written


def diff_generated(committed: Path) -> str:
    """Regenerate into a temporary folder; return a unified diff against ``committed``."""
    with tempfile.TemporaryDirectory() as tmp:
        fresh = Path(tmp)
        _write_all(fresh)
        # Relative paths, so that files in subfolders (embedded/) are compared too.
        # gimbals/ holds the presets' folders, written and diffed by derive/gimbal/export.
        names = sorted(name for name in
                       {str(p.relative_to(fresh)) for p in fresh.rglob("*") if p.is_file()} |
                       {str(p.relative_to(committed)) for p in committed.rglob("*") if p.is_file()}
                       if Path(name).parts[0] not in ("gimbals", "__pycache__"))
        chunks = []
        for name in names:
            old = (committed / name).read_text().splitlines(True) if (committed / name).exists() else []
            new = (fresh / name).read_text().splitlines(True) if (fresh / name).exists() else []
            if old != new:
                diff = list(difflib.unified_diff(old, new, f"generated/{name}", f"fresh/{name}", n=1))
                shown = diff[:DIFF_LINES_SHOWN]
                if len(diff) > len(shown):  # say so: a cut diff must not pass for a whole one
                    shown.append(f"... {len(diff) - len(shown)} more lines of diff in generated/{name}\n")
                chunks.append("".join(shown))
        return "".join(chunks)
