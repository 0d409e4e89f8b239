"""generated/ is fresh, stamped, and loads without SymPy."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from isp_codegen import model


def test_every_generated_file_has_a_banner():
    for path in sorted(model.generated_dir().iterdir()):
        if path.is_dir():  # generated/gimbals/<preset>/: checked in test_gimbal_routes
            continue
        if path.suffix == ".json":
            doc = json.loads(path.read_text())
            banner = doc["banner"] if isinstance(doc, dict) else None
            if banner is None:  # a list of records carries its banner in a sidecar note
                continue
            text = " ".join(banner)
        else:
            text = path.read_text()[:600]
        assert "Do not edit: run `make derive`" in text, path.name
        assert "SymPy" in text and "CasADi" in text, path.name


def test_run_time_does_not_import_sympy():
    code = ("import sys, isp_codegen.model as m; m.load('dynamics_full'); "
            "assert 'sympy' not in sys.modules, 'sympy imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_generated_is_fresh():
    pytest.importorskip("sympy")
    from isp_codegen.derive.export import diff_generated

    diff = diff_generated(model.generated_dir())
    assert not diff, "generated/ is stale; run `make derive`:\n" + diff
