"""`python -m isp_codegen.derive [FOLDER]`: regenerate generated/ (what `isp derive` runs)."""
from __future__ import annotations

import sys
from pathlib import Path

from .export import write_generated

if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent.parent / "generated"
    for path in write_generated(target):
        print(path)
