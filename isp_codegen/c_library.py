"""Compile one C translation unit into a shared library, cached on disk, and load it.

``build_library`` compiles with gcc (``$CC``) into a shared library, cached under a
hash of the C source, the files it includes, the compiler and its flags, and loads it
with ctypes. The cache folder is ``$ISP_CODEGEN_CACHE``, else
``$XDG_CACHE_HOME/isp_codegen``, else ``~/.cache/isp_codegen``. A library is written
under a temporary name and renamed into place, its digest first, so that concurrent
processes (a sweep's workers, parallel tests) see a whole library or none.
``$ISP_CODEGEN_CFLAGS`` adds flags of your own after CFLAGS (part of the cache key):
``-march=native`` lets gcc use the machine's FMA and AVX (the results then differ from
the default build's by rounding; measure with ``isp bench``). The closed loop's driver
(``loop.compiled``), the hardware loop's (``board.hardware``) and the gravity
integrator of a motion of rates only (``motion.gravity``) are compiled through it.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from .errors import UserError
from .folders import usable_cache_dir

#: No -ffast-math (the driver's isfinite() checks must survive it) and no
#: -march=native (a cache folder may be shared by machines of different CPUs);
#: -fno-math-errno lets gcc pair sin and cos of one angle into one sincos call;
#: -fno-semantic-interposition lets it inline CasADi's small helpers (casadi_sq,
#: casadi_sign), which are global functions: in a shared library each would
#: otherwise be a call through the PLT (about a fifth of the loop's time).
CFLAGS = ("-std=c99", "-O3", "-fno-math-errno", "-fno-semantic-interposition", "-fPIC",
          "-shared")

def cflags() -> tuple[str, ...]:
    """CFLAGS, then the flags of ``$ISP_CODEGEN_CFLAGS`` (split as a shell splits words)."""
    import shlex

    return CFLAGS + tuple(shlex.split(os.environ.get("ISP_CODEGEN_CFLAGS", "")))


def compiler() -> str | None:
    """The C compiler to use ($CC, else gcc), or None when there is none."""
    return shutil.which(os.environ.get("CC", "gcc"))


@dataclass
class CompiledLibrary:
    path: Path
    compiled: bool          # False when it came from the cache
    seconds: float          # time spent compiling (or finding it in the cache)
    handle: ctypes.CDLL


class CompileError(UserError):
    """No C compiler, or it failed: ``simulate`` falls back to CasADi, other commands stop."""


def build_library(source: str, name: str, *, includes: Sequence[Path] = (),
                  flags: Sequence[str] = (), cc: str | None = None,
                  notify: Callable[[str], None] | None = None,
                  message: str = "compiling C") -> CompiledLibrary:
    """Compile one C translation unit into a shared library (or take it from the cache), load it.

    The library is ``<name>_<key>.so`` in the cache folder (``folders.usable_cache_dir``:
    a temporary folder, with a warning, when the configured one cannot be written). The
    key is a hash of everything that changes the library: the source, the text of the
    files it includes, the compiler and its version, and the flags (so the precision,
    ``-DISP_REAL_FLOAT``). A cached library is loaded only when its SHA-256 matches the
    one recorded when it was built; a damaged one (truncated, emptied, overwritten) is
    rebuilt.

    Parameters
    ----------
    source : the translation unit, C99.
    name : the library's name before its key; characters other than letters, digits,
        ``-`` and ``_`` become ``_``.
    includes : every file the source includes by name (``#include "isp_pid.c"``),
        directly or not: their text is part of the key and their folders are on the
        include path.
    flags : compiler flags after ``cflags()`` (part of the key).
    cc : the C compiler; None: ``compiler()``.
    notify : hears ``"<message>; cached in <folder>"`` once, before a compile that
        is not in the cache.

    Returns
    -------
    CompiledLibrary
        ``compiled`` is False when the library came from the cache.

    Raises
    ------
    CompileError
        No compiler, the compiler failed (with its message), or the library just built
        does not load.
    """
    start = time.perf_counter()
    cc = cc or compiler()
    if cc is None:
        raise CompileError("no C compiler found (set CC or install gcc)")
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout
    includes = [Path(path) for path in includes]
    flags = (*cflags(), *flags)
    key = hashlib.sha256("\0".join([source, *(path.read_text() for path in includes), cc, version,
                                    *flags]).encode()).hexdigest()[:20]
    # The folders are not in the key: the same files elsewhere build the same library.
    search = [arg for folder in dict.fromkeys(str(path.parent) for path in includes)
              for arg in ("-I", folder)]
    folder = usable_cache_dir()
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in name)
    library = folder / f"{safe}_{key}.so"
    compiled = False
    handle = _load_verified(library)
    if handle is None:
        with _building(library):
            handle = _load_verified(library)   # another process may have built it meanwhile
            if handle is None:
                if notify is not None:
                    notify(f"{message}; cached in {folder}")
                _compile(cc, source, library, (*flags, *search), f"{safe}.c")
                compiled = True
                handle = _load_verified(library)
                if handle is None:
                    raise CompileError(f"{library}: the library just built does not load")
    return CompiledLibrary(library, compiled, time.perf_counter() - start, handle)


@contextmanager
def _building(library: Path):
    """Hold the library's lock file (``<library>.lock``, left in place) while building it:
    processes that want one library at once (a sweep's workers, parallel tests on an
    empty cache) compile it once, the others waiting for it. Where there is no
    ``fcntl`` (not POSIX) they compile it each, which the atomic renames keep safe."""
    try:
        import fcntl
    except ImportError:
        yield
        return
    with library.with_name(library.name + ".lock").open("a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _digest_path(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def _compile(cc: str, source: str, library: Path, flags: tuple[str, ...] = CFLAGS,
             source_name: str = "isp_cl.c") -> None:
    """Build ``library`` from ``source``, written as ``source_name`` (the name the
    compiler's messages give); its digest is in place before the library appears."""
    with tempfile.TemporaryDirectory(dir=library.parent) as tmp:
        src = Path(tmp) / source_name
        src.write_text(source)
        out = Path(tmp) / library.name
        proc = subprocess.run([cc, *flags, str(src), "-o", str(out), "-lm"],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise CompileError(f"{cc} failed: {proc.stderr.strip()[:2000]}")
        digest = Path(tmp) / "digest"
        digest.write_text(hashlib.sha256(out.read_bytes()).hexdigest() + "\n")
        os.replace(digest, _digest_path(library))
        if library.is_dir() and not library.is_symlink():  # not ours: a folder in its place
            shutil.rmtree(library)
        os.replace(out, library)  # atomic: a concurrent run sees all or nothing


def _load_verified(library: Path) -> ctypes.CDLL | None:
    """The cached library, loaded, when it is whole; None when missing or damaged."""
    try:
        recorded = _digest_path(library).read_text().strip()
        actual = hashlib.sha256(library.read_bytes()).hexdigest()
    except OSError:
        return None
    if recorded != actual:
        return None
    try:
        return ctypes.CDLL(str(library))
    except OSError:
        return None
