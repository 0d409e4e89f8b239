"""Draw the run-time package's structure: its sub-packages and which imports which.

    python docs/tools/package_structure.py [docs/figures/package_structure.png]

Reads the imports of every module of isp_codegen/ (the syntax tree, nothing imported) and
draws each sub-package as a box in its stage's column (input, model, loop, results,
studies, faces), an arrow from A to B where a module of A imports one of B. The figure is
committed (docs/figures/package_structure.png) and drawn in "How it works".
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "isp_codegen"

#: Columns, left to right, in the order a run goes through them.
STAGES = [("input", ["gimbal", "motion"]),
          ("model", ["(top)"]),
          ("loop", ["loop", "board", "verify"]),
          ("results", ["results", "analysis"]),
          ("studies", ["studies"]),
          ("faces", ["commands"])]


def group_of(module: str) -> str:
    """The sub-package of ``isp_codegen.X.Y`` ("X"), or "(top)" for a top-level module."""
    parts = module.split(".")
    if len(parts) >= 3 or (len(parts) == 2 and (PACKAGE / parts[1]).is_dir()):
        return parts[1]
    return "(top)"


def edges() -> set[tuple[str, str]]:
    """(importer, imported) sub-package pairs, between different ones."""
    found = set()
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("")
        name = ".".join(rel.parts if rel.name != "__init__" else rel.parts[:-1])
        package = name if rel.name == "__init__" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            for target in targets:
                if target.startswith("isp_codegen.") and (
                        (PACKAGE / Path(*target.split(".")[1:])).with_suffix(".py").exists()
                        or (PACKAGE / Path(*target.split(".")[1:])).is_dir()):
                    a, b = group_of(name), group_of(target)
                    if a != b:
                        found.add((a, b))
    return found


def draw(out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    position = {}
    for col, (_stage, groups) in enumerate(STAGES):
        for row, group in enumerate(groups):
            position[group] = (col * 2.2, -row * 1.3 - 0.65 * (3 - len(groups)))
    fig, ax = plt.subplots(figsize=(11, 4.6))
    for a, b in sorted(edges()):
        if a in position and b in position:
            ax.annotate("", xy=position[b], xytext=position[a],
                        arrowprops=dict(arrowstyle="-|>", color="0.55", lw=0.8,
                                        shrinkA=22, shrinkB=22, connectionstyle="arc3,rad=0.12"))
    for group, (x, y) in position.items():
        label = "isp_codegen/*.py" if group == "(top)" else f"{group}/"
        ax.text(x, y, label, ha="center", va="center", fontsize=10,
                bbox=dict(boxstyle="round,pad=0.5", fc="#e8f0fa", ec="#35608f"))
    for col, (stage, _groups) in enumerate(STAGES):
        ax.text(col * 2.2, 0.9, stage, ha="center", fontsize=11, weight="bold")
    ax.set_xlim(-1.2, 2.2 * (len(STAGES) - 1) + 1.2)
    ax.set_ylim(-3.3, 1.3)
    ax.axis("off")
    ax.set_title("isp_codegen: sub-packages, an arrow from importer to imported", fontsize=11)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    draw(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "figures" / "package_structure.png")
