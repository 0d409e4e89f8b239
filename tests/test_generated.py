"""generated/ is fresh, stamped, and loads without SymPy."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from isp_codegen import model


def _header(text: str) -> str:
    """A generated text file's banner: its first comment, ``/* ... */`` or ``<!-- ... -->``."""
    ends = [i for i in (text.find("*/"), text.find("-->")) if i >= 0]
    return text[:min(ends)] if ends else ""


def test_every_generated_file_has_a_banner():
    """Each file opens with the banner of functions.json: same sources, versions and stamp."""
    stamped = model.banner()
    for path in sorted(model.generated_dir().rglob("*")):
        # generated/gimbals/<preset>/ carry their own stamps: checked in test_gimbal_routes.
        relative = path.relative_to(model.generated_dir()).parts
        if path.is_dir() or "__pycache__" in relative or relative[0] == "gimbals":
            continue
        if path.suffix == ".json":
            doc = json.loads(path.read_text())
            if isinstance(doc, list):
                # The contract makes crosscheck.json a list of records: the Markdown
                # written beside it in the same run carries its banner.
                assert path.with_suffix(".md").exists(), path.name
                continue
            text = " ".join(doc["banner"])
        else:
            text = _header(path.read_text())
        assert "Do not edit: run `make derive`" in text, path.name
        assert "SymPy" in text and "CasADi" in text, path.name
        assert all(line in text for line in stamped), path.name


def test_run_time_does_not_import_sympy():
    code = ("import sys, isp_codegen.model as m; m.load('dynamics_full'); "
            "assert 'sympy' not in sys.modules, 'sympy imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_generated_is_fresh():
    pytest.importorskip("sympy")
    from isp_codegen.derive.export import diff_generated

    diff = diff_generated(model.generated_dir())
    assert not diff, "generated/ is stale; run `make derive`:\n" + diff


def test_source_stamp_covers_subpackages(tmp_path, monkeypatch):
    """A change to a module in a subfolder of derive/ makes generated/ stale, and the
    banner names it by its path relative to derive/."""
    pytest.importorskip("sympy")
    from isp_codegen.derive import stamp

    (tmp_path / "sub").mkdir()
    (tmp_path / "top.py").write_text("A = 1\n")
    (tmp_path / "sub" / "inner.py").write_text("B = 1\n")
    monkeypatch.setattr(stamp, "DERIVE_DIR", tmp_path)
    assert [stamp.source_name(p) for p in stamp.source_files()] == ["sub/inner.py", "top.py"]
    assert "derive/sub/inner.py" in stamp.banner_lines()[1]
    before = stamp.source_stamp()
    (tmp_path / "sub" / "inner.py").write_text("B = 2\n")
    assert stamp.source_stamp() != before


def test_the_real_sources_include_the_crosscheck_package():
    pytest.importorskip("sympy")
    from isp_codegen.derive import stamp

    names = [stamp.source_name(p) for p in stamp.source_files()]
    assert "crosscheck/__init__.py" in names and "stamp.py" in names
    assert names == sorted(names)
