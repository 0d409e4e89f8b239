"""Where the tool reads and writes its files: the generated functions and the cache.

``generated_dir()``: the generated functions (package data, or a checkout's generated/).
``cache_dir()``: compiled closed loops and the functions derived from gimbal files:
``$ISP_CODEGEN_CACHE``, else ``$XDG_CACHE_HOME/isp_codegen``, else
``~/.cache/isp_codegen``. When it cannot be written, a temporary folder stands in
for this process, with a warning, so a bad cache setting never stops a run.
"""
from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import warnings
from pathlib import Path


def generated_dir() -> Path:
    """Folder of the generated files: ``$ISP_CODEGEN_GENERATED``, else the package's
    ``generated/`` (an installed wheel), else the checkout's top-level ``generated/``."""
    override = os.environ.get("ISP_CODEGEN_GENERATED")
    if override:
        return Path(override)
    package = Path(__file__).resolve().parent
    installed = package / "generated"
    return installed if installed.is_dir() else package.parent / "generated"


def cache_dir() -> Path:
    """The cache folder as configured (it may not exist or be writable: see below)."""
    if os.environ.get("ISP_CODEGEN_CACHE"):
        return Path(os.environ["ISP_CODEGEN_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "isp_codegen"


_FALLBACK_CACHE: list[Path] = []


def usable_cache_dir() -> Path:
    """The cache folder, created; or, when it cannot be written, a temporary folder
    for this process (with a warning), so a bad cache setting never stops a run."""
    folder = cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".probe-"):
            pass
        return folder
    except OSError as exc:
        if not _FALLBACK_CACHE:
            warnings.warn(f"the compile cache {folder} is not usable ({exc.strerror or exc}); "
                          f"compiling into a temporary folder for this run (set "
                          f"ISP_CODEGEN_CACHE to a writable folder)", RuntimeWarning, stacklevel=3)
            _FALLBACK_CACHE.append(Path(tempfile.mkdtemp(prefix="isp_codegen-cache-")))
            atexit.register(shutil.rmtree, _FALLBACK_CACHE[0], True)
        return _FALLBACK_CACHE[0]
