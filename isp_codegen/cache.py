"""The on-disk cache: compiled closed loops and the functions derived from gimbal files.

The folder is ``$ISP_CODEGEN_CACHE``, else ``$XDG_CACHE_HOME/isp_codegen``, else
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


def cache_dir() -> Path:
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
